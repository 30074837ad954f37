"""Root pytest configuration: headless pygame, and what ``--doctest-modules`` skips."""

import importlib.util
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

# ``python -m`` entry points run their CLI on import
collect_ignore_glob = ["*/__main__.py"]
if importlib.util.find_spec("gtsam") is None:
    # the optional iSAM2 reference cannot be imported without gtsam (tests skip it by name)
    collect_ignore = ["filters/smoothing.py"]
