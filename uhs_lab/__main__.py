import sys

from uhs_lab.cli import main

sys.exit(main())
