"""#47: the laser of §5.2.2's loop-size field under which the iSAM2 reference passes its own
band. iSAM2 alone (known ids), the loop_size experiment's specifications (each seed its own
field) with the laser's range replaced, 30 seeds; per range and area the share of steps
(scans) on which the 30 runs' average pose NEES lies inside its two-sided 95 % band (3 dof), and
iSAM2's position RMSE. The rule, fixed before any filter runs on it: the shortest range at
which iSAM2 is in band on >= 90 % of the steps at every area.

    python examples/results/thesis_ch5_2nd/loop_size_laser.py 4 6 8 --jobs 2
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from uhs_gym.metrics import chi2_band
from uhs_lab.experiments import experiment_specs
from uhs_lab.experiments.compact import scan_steps
from uhs_lab.experiments.runner import execute


def one(spec):
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        row, arrays = execute(spec)
    scans = scan_steps(arrays["time"])  # the report's NEES-in-band share is over scans
    return (spec.scenario_kwargs["max_range"], spec.scenario_kwargs["area"], row,
            arrays["nees"][scans].astype(np.float32))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("ranges", type=float, nargs="+")
    p.add_argument("--seeds", type=int, default=30)
    p.add_argument("--areas", type=float, nargs="+", default=None)
    p.add_argument("--jobs", type=int, default=os.cpu_count())
    a = p.parse_args()
    specs = [s for s in experiment_specs("loop_size", runs=a.seeds) if s.filter == "isam2"
             and (a.areas is None or s.scenario_kwargs["area"] in a.areas)]
    todo = [dataclasses.replace(s, scenario_kwargs={**s.scenario_kwargs, "max_range": r})
            for r in a.ranges for s in specs]
    need: dict = {}
    for s in todo:
        key = (s.scenario_kwargs["max_range"], s.scenario_kwargs["area"])
        need[key] = need.get(key, 0) + 1
    print(f"{'range [m]':>9} {'area [m²]':>9} {'runs':>4} {'in band':>8} {'mean NEES':>9} "
          f"{'RMSE [m]':>8}", flush=True)
    got: dict = {}
    with ProcessPoolExecutor(a.jobs) as pool:
        # each (range, area) printed as soon as its runs are in: a long sweep cut short
        # keeps what it measured
        for r, area, row, nees in pool.map(one, todo):
            runs = got.setdefault((r, area), [])
            runs.append((row, nees))
            if len(runs) == need[r, area]:
                _print_group(r, area, runs)


def _print_group(r: float, area: float, runs: list) -> None:
    ok = [(row, n) for row, n in runs if row["status"] == "ok"]
    m = min(len(n) for _, n in ok)
    avg = np.mean([n[:m].astype(float) for _, n in ok], axis=0)
    lo, hi = chi2_band(3, len(ok))
    share = float(np.mean((avg >= lo) & (avg <= hi)))
    print(f"{r:9g} {area:9g} {len(ok):4d} {100 * share:7.1f}% "
          f"{np.mean([row['mean_nees'] for row, _ in ok]):9.2f} "
          f"{np.mean([row['position_rmse'] for row, _ in ok]):8.3f}", flush=True)


if __name__ == "__main__":
    main()
