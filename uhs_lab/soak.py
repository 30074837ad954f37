"""The soak benchmark: long runs with clutter and unknown association, checking that maps
stay bounded, covariances healthy and memory flat (``python -m uhs_lab bench soak``)."""

from __future__ import annotations

import math
import os
import time

import numpy as np

from uhs_lab.slam_env import make_slam_env


def _rss_mb() -> float:
    """Resident memory of this process [MB] (Linux /proc; peak RSS elsewhere)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:  # pragma: no cover - not Linux
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


#: soak configuration per filter: unknown association, clutter 1 per scan
SOAK_FILTERS = {"ekf": {"association": "nn"}, "ukf": {"association": "nn"},
                "fastslam1": {"association": "ml"}, "fastslam2": {"association": "ml"},
                "hybrid": {"association": "nn"}, "uhs": {"association": "nn"}}


def soak(filter_name: str, steps: int = 100_000, clutter_rate: float = 1.0, seed: int = 0,
         check_every: int = 1000) -> dict:
    """Drive laps of the ``random`` field with clutter and unknown association; every
    ``check_every`` steps record mapped landmarks, the covariance's health and memory.
    Returns the figures (``max_mapped``, ``seen``, ``min_eig_rel``, ``max_asym_rel``,
    ``rss_mb`` after the first 10 % and at the end, steps/s over the first and the
    last 10 % of steps, ``nan``)."""
    from agents import WaypointController

    env = make_slam_env("random", filter=filter_name, clutter_rate=clutter_rate,
                        expose_ids=False, filter_options=SOAK_FILTERS[filter_name],
                        max_steps=10 * steps, info_joint_cov=False)
    ctrl = WaypointController.from_env(env, n_loops=steps // 2000 + 2)  # a lap: ~3000 steps
    obs, info = env.reset(seed=seed)
    filt = env.filter
    out = {"filter": filter_name, "steps": steps, "max_mapped": 0, "nan": False,
           "min_eig_rel": math.inf, "max_asym_rel": 0.0}
    tenth = max(steps // 10, 1)
    t0 = time.perf_counter()
    for k in range(1, steps + 1):
        obs, _, term, trunc, info = env.step(ctrl.predict(obs)[0])
        if term or trunc:
            raise RuntimeError(f"the soak's episode ended at step {k} ({info.get('event')})")
        if k % check_every == 0 or k == steps:
            b = info["belief"]
            out["max_mapped"] = max(out["max_mapped"], b.n_landmarks)
            cov = getattr(getattr(filt, "global_", filt), "P", b.pose_cov)
            scale = max(float(np.trace(cov)), 1e-300)
            out["nan"] |= not (np.all(np.isfinite(cov)) and np.all(np.isfinite(b.pose_mean)))
            out["max_asym_rel"] = max(out["max_asym_rel"],
                                      float(np.max(np.abs(cov - cov.T))) / scale)
            out["min_eig_rel"] = min(out["min_eig_rel"],
                                     float(np.linalg.eigvalsh(0.5 * (cov + cov.T))[0]) / scale)
        if k == tenth:
            out["rss_start_mb"] = _rss_mb()
            out["rate_start"] = tenth / (time.perf_counter() - t0)
        if k == steps - tenth:
            t_last = time.perf_counter()
    out["rate_end"] = tenth / (time.perf_counter() - t_last)
    out["rss_end_mb"] = _rss_mb()
    out["seen"] = int(env.unwrapped.seen.sum())
    out["mapped"] = int(info["belief"].n_landmarks)
    env.close()
    return out


def bench_soak(filters_: list[str], steps: int) -> list[dict]:
    """Soak rows next to their targets (mapped <= 1.5 x seen, min eigenvalue >= -1e-9 of
    the covariance's scale, RSS growth <= 50 MB after the first 10 %, end rate within 2x
    of the start)."""
    rows = []
    for name in filters_:
        r = soak(name, steps)
        rows.append(r)
        print(f"soak  {name:<10} {r['steps']} steps  mapped max {r['max_mapped']} (end "
              f"{r['mapped']}) / seen {r['seen']} = {r['max_mapped'] / max(r['seen'], 1):.2f} "
              f"(target <= 1.5)  min eig {r['min_eig_rel']:.1e} (>= -1e-9)  "
              f"asym {r['max_asym_rel']:.1e}  RSS {r['rss_start_mb']:.0f} -> "
              f"{r['rss_end_mb']:.0f} MB (<= +50)  {r['rate_start']:,.0f} -> "
              f"{r['rate_end']:,.0f} steps/s (end >= start / 2)  NaN {r['nan']}", flush=True)
    return rows
