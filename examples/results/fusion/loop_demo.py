"""The ``loop`` demo (known ids, N = 100, full lap) for UHS and HybridSLAM, the fusion of
today and of before #43 side by side: mean position RMSE ± 95 % over the seeds, the
Monte Carlo average pose NEES inside its two-sided 95 % band, and the wall time of a lap
(one core, the env included). From the project root::

    PYTHONPATH=. python examples/results/fusion/loop_demo.py 20
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from uhs_gym.metrics import chi2_band
from uhs_lab import make_slam_env, run_episode

#: name -> filter options: the fusion before #43, and today's defaults
VARIANTS = {"before #43": dict(gate_failure="drop", linearisation="estimate"), "today": {}}


def main(n_seeds: int) -> None:
    lo, hi = chi2_band(3, n_seeds)
    for name in ("uhs", "hybrid"):
        per_seed = {}
        for variant, opts in VARIANTS.items():
            rmse, nees, wall = [], [], []
            for seed in range(n_seeds):
                env = make_slam_env("loop", filter=name, n_particles=100,
                                    filter_options=opts)
                t0 = time.perf_counter()
                with threadpool_limits(1):
                    rec = run_episode(env, seed=seed)
                wall.append(time.perf_counter() - t0)
                env.close()
                rmse.append(rec.summary["position_rmse"])
                nees.append(rec.steps["nees"][8:])
            n = min(len(v) for v in nees)
            avg = np.mean([v[:n] for v in nees], axis=0)
            r = np.array(rmse)
            half = 1.96 * r.std(ddof=1) / math.sqrt(len(r))
            print(f"{name:7s} {variant:11s} RMSE {r.mean():.3f} ± {half:.3f} m, average NEES "
                  f"in its {n_seeds}-run band {np.mean((avg >= lo) & (avg <= hi)) * 100:.1f} % "
                  f"(mean {avg.mean():.2f}), {np.mean(wall):.2f} s a lap", flush=True)
            per_seed[variant] = r
        d = per_seed["today"] - per_seed["before #43"]
        print(f"{name:7s} today - before #43, paired: {d.mean():+.4f} ± "
              f"{1.96 * d.std(ddof=1) / math.sqrt(len(d)):.4f} m", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
