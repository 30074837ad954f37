"""What the tests share: the project root, a subprocess environment, the recorded
datasets (found the library's way), and one cached Monte Carlo helper."""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uhs_gym.geometry import wrap_angle

ROOT = Path(__file__).resolve().parents[1]
#: seconds a test's subprocess may run before it fails (a hang fails in minutes, not ten)
SUBPROCESS_TIMEOUT = 120


def subprocess_env(**extra: str) -> dict[str, str]:
    """The environment of a test's child Python: the project on its path, one BLAS thread,
    headless pygame."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
        "OMP_NUM_THREADS": "1", "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    return {**env, **extra}


def run_module(*args: str, timeout: float = SUBPROCESS_TIMEOUT, cwd: Path | None = None
               ) -> subprocess.CompletedProcess:
    """``python -m ARGS`` in a child process, output captured as text."""
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, timeout=timeout, check=False, env=subprocess_env())


def dataset_or_skip(name: str) -> Path:
    """The folder of recorded dataset ``name`` (:func:`uhs_gym.datasets.data_root`:
    ``$UHS_GYM_DATA`` or the default; a dataset without a replay, such as
    ``utias_mrclam``, by its folder there), or a skip naming what is missing."""
    from uhs_gym import datasets

    if name not in datasets.DATASET_FILES:
        folder = datasets.default_data_dir() / name
        if not folder.is_dir():
            pytest.skip(f"dataset {name} is not here: no folder {folder}")
        return folder
    try:
        return datasets.data_root(name)
    except FileNotFoundError as exc:
        pytest.skip(f"dataset {name} is not here: {exc}")


def _frozen(kw: dict) -> str:
    return json.dumps(kw, sort_keys=True, default=repr)


@functools.lru_cache(maxsize=64)
def _episodes(filter_name: str, seeds: tuple[int, ...], steps: int | None, scenario: str,
              frozen: str):
    from uhs_lab import make_slam_env, run_episode

    kw = json.loads(frozen)
    return tuple(run_episode(make_slam_env(scenario, filter=filter_name, **kw), seed=s,
                             max_steps=steps) for s in seeds)


def monte_carlo(filter_name: str, seeds, steps: int | None = None, scenario: str = "loop",
                **kw) -> tuple:
    """The episode records of ``filter_name`` on ``scenario`` for each seed (waypoint
    route, :func:`uhs_lab.make_slam_env` options ``kw``, JSON-able); cached, so tests
    asking for the same runs share them."""
    return _episodes(filter_name, tuple(seeds), steps, scenario, _frozen(kw))


def mean_nees(records, start: int = 8) -> np.ndarray:
    """The Monte Carlo average pose NEES per step from the first scan on (the covariance
    is singular before), over the common length of the runs."""
    n = min(len(r.steps["nees"]) for r in records)
    return np.array([r.steps["nees"][start:n] for r in records]).mean(axis=0)


#: a test of the optional iSAM2 reference, skipped (naming the extra) without gtsam
needs_gtsam = pytest.mark.skipif(importlib.util.find_spec("gtsam") is None,
                                 reason="gtsam is not installed (the 'gtsam' extra)")


def num_jac(f, x, eps=1e-6, angle_rows=()):
    """Numerical Jacobian of ``f`` at ``x`` by central differences; rows listed in
    ``angle_rows`` are wrapped before dividing."""
    x = np.asarray(x, float)
    f0 = np.asarray(f(x))
    jac = np.zeros(f0.shape + x.shape)
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = eps
        diff = np.asarray(f(x + dx)) - np.asarray(f(x - dx))
        for r in angle_rows:
            diff[r] = wrap_angle(diff[r])
        jac[..., i] = diff / (2 * eps)
    return jac
