"""uhs_lab: the study layer on top of ``uhs_gym``, ``filters`` and ``agents``.

It puts env, filter and controller together: :func:`make_slam_env`, the one episode
loop :func:`run_episode` (with its :class:`EpisodeRecord`), the thesis experiments
(:mod:`uhs_lab.experiments`), policy evaluation (:mod:`uhs_lab.evaluate`), benchmarks
(:mod:`uhs_lab.bench`) and the command line (``python -m uhs_lab`` or ``uhs-gym``).

    >>> from uhs_lab import make_slam_env, run_episode
    >>> rec = run_episode(make_slam_env("loop", filter="ekf"), seed=0, max_steps=50)
    >>> rec.summary["steps"], rec.steps["nees"].shape
    (50, (50,))
"""

import agents  # noqa: F401  (registers the active-SLAM tasks)
from uhs_lab.episode import EpisodeRecord, run_episode
from uhs_lab.slam_env import make_slam_env

__version__ = "0.1.0"

__all__ = ["EpisodeRecord", "make_slam_env", "run_episode"]
