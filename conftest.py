"""Root pytest configuration: headless pygame, and what ``--doctest-modules`` skips."""

import importlib.util
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
# one BLAS/OpenMP thread per test process: the tests' matrices are small, and threads
# slow them down several times (worse with two pytest-xdist workers on two cores)
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

# ``python -m`` entry points run their CLI on import
collect_ignore_glob = ["*/__main__.py"]
collect_ignore = []
if importlib.util.find_spec("gtsam") is None:
    # the optional iSAM2 reference cannot be imported without gtsam (tests skip it by name)
    collect_ignore.append("filters/smoothing.py")
if importlib.util.find_spec("stable_baselines3") is None:
    # the SB3 adapter needs the 'rl' extra
    collect_ignore.append("agents/sb3_vec.py")
