import sys

from uhs_gym.cli import main

sys.exit(main())
