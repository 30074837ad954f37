"""Regenerate the golden files the study layer's regression tests read.

    python tests/golden/make_golden.py keys     # spec_keys.json: every experiment's spec keys
    python tests/golden/make_golden.py runs     # runs.json: one seed of every small-scale spec
    python tests/golden/make_golden.py new-runs # runs.json: the specs it lacks added, the
                                                # pinned ones kept, those no spec has dropped

Run ``keys`` only when an experiment's definition changes on purpose, and ``runs`` only with
a bump of :data:`uhs_lab.experiments.store.RESULTS_VERSION` (the results changed on purpose):
the tests compare today's code with these files, so regenerating them hides a regression.
``new-runs`` after ``keys`` pins new configurations without touching the pinned runs.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: row fields that are results (timings and identity columns excluded)
RESULT_FIELDS = ("position_rmse", "orientation_rmse", "final_position_error", "mean_nees",
                 "mean_nis_per_dof", "map_rmse", "map_in_2sigma", "n_landmarks", "mapped",
                 "dead_reckoning_rmse", "steps", "nees_nonfinite_share")
#: trace arrays summarised (sum over the finite entries) in runs.json
TRACE_FIELDS = ("position_error", "orientation_error", "nees", "nis", "est_pose", "est_xy",
                "map_xy", "pose_std")


def _finite_sum(a) -> float:
    import numpy as np

    a = np.asarray(a, dtype=float)
    return float(a[np.isfinite(a)].sum())


def make_keys() -> dict:
    from uhs_lab.experiments import EXPERIMENTS, experiment_specs

    return {name: {scale: [s.key() for s in experiment_specs(name, scale=scale)]
                   for scale in ("small", "full")} for name in EXPERIMENTS}


def summarise(row: dict, arrays: dict) -> dict:
    out = {k: row[k] for k in RESULT_FIELDS if k in row and row[k] is not None}
    out = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
           for k, v in out.items()}
    out["status"] = row["status"]
    out["traces"] = {k: _finite_sum(arrays[k]) for k in TRACE_FIELDS if k in arrays}
    return out


def make_runs(pinned: dict | None = None) -> dict:
    """One seed of every small-scale spec; with ``pinned``, its runs are kept and only the
    specs it lacks are computed."""
    from threadpoolctl import threadpool_limits

    from uhs_lab.experiments import EXPERIMENTS, execute, experiment_specs

    runs = {}
    with threadpool_limits(limits=1):
        for name in EXPERIMENTS:
            for spec in experiment_specs(name, runs=1, scale="small"):
                if pinned is not None and spec.key() in pinned:
                    runs[spec.key()] = pinned[spec.key()]
                    continue
                row, arrays = execute(spec)
                if row["status"] != "ok":
                    print(f"{name} {spec.label}: {row.get('error')}", file=sys.stderr)
                runs[spec.key()] = {"experiment": name, "label": spec.label,
                                    **summarise(row, arrays)}
                print(name, spec.label, row.get("position_rmse"), file=sys.stderr)
    return runs


if __name__ == "__main__":
    what = sys.argv[1:] or ["keys", "runs"]
    if "keys" in what:
        (HERE / "spec_keys.json").write_text(json.dumps(make_keys(), indent=0) + "\n")
    if "runs" in what or "new-runs" in what:
        pinned = (json.loads((HERE / "runs.json").read_text()) if "new-runs" in what
                  else None)
        (HERE / "runs.json").write_text(json.dumps(make_runs(pinned), indent=1,
                                                   sort_keys=True) + "\n")
