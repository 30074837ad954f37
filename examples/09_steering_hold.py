"""09 — Where the car model holds the steering
===========================================

Measured; the output is in ``examples/results/thesis_ch5/steering_hold_diagnosis.txt``.

1. ``bias``: in each world, the share of steps at full lock and the mean error of the
   steering the filters see there — the reading itself, held at the wheels' limit, held at
   the model's (``VehicleParams.model_steer_limit``). A hold at the wheels' 30° shifts the
   readings at full lock toward a wider turn by about -sigma / sqrt(2 pi).
2. ``reproduce``: recompute stored runs of ``results.csv`` with this code and compare them
   with the stored rows (RMSEs, final error, dead reckoning, map RMSE): those made before
   2026-12-18, when the model had no hold, come back identical in a Gaussian world (the
   hold at the model's limit is never reached there).

    python examples/09_steering_hold.py bias
    python examples/09_steering_hold.py reproduce --per-experiment 2
"""

from __future__ import annotations

import argparse
import csv
import math
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from uhs_gym import simulation  # noqa: E402
from uhs_lab.episode import run_episode  # noqa: E402
from uhs_lab.experiments import EXPERIMENTS, execute  # noqa: E402
from uhs_lab.slam_env import make_slam_env  # noqa: E402

WORLDS = (("loop_area", {"area": 600.0}), ("loop_area", {"area": 1000.0}),
          ("loop_area", {"area": 2000.0}), ("clusters", {}), ("domestic", {}), ("loop", {}))
TABLE = Path(__file__).parent / "results" / "thesis_ch5" / "results.csv"


def steering_log(scenario: str, kwargs: dict, seed: int = 0) -> np.ndarray:
    """``(steps, 4)``: true steering, reading, the wheels' and the model's limit [rad]."""
    world_cls = simulation.World
    original, rows = world_cls.odometry, []

    def logged(self, rng):
        v, a = original(self, rng)
        rows.append((self.steer, a, self.vehicle.max_steer, self.vehicle.model_steer_limit))
        return v, a

    world_cls.odometry = logged
    try:
        env = make_slam_env(scenario, filter="ekf", scenario_kwargs=kwargs, info_joint_cov=False)
        run_episode(env, seed=seed, max_steps=None)
        env.close()
    finally:
        world_cls.odometry = original
    return np.array(rows)


def bias() -> None:
    for scenario, kwargs in WORLDS:
        t, r, wheel, model = steering_log(scenario, kwargs).T
        lock = np.isclose(np.abs(t), wheel, rtol=0, atol=1e-12)
        sign = np.sign(t)
        errs = {"reading": (r - t) * sign,
                "held at the wheels' limit": (np.clip(r, -wheel, wheel) - t) * sign,
                "held at the model's limit": (np.clip(r, -model, model) - t) * sign}
        head = (f"{scenario} {kwargs or ''}: {len(t)} steps, {100 * lock.mean():.1f} % at full "
                f"lock, {100 * (np.abs(r) > wheel).mean():.1f} % of readings past "
                f"{math.degrees(wheel[0]):.0f} deg, steering noise "
                f"{math.degrees(np.std(r - t)):.2f} deg")
        print(head)
        for name, e in errs.items():
            at_lock = f"{math.degrees(e[lock].mean()):+.3f}" if lock.any() else "   n/a"
            print(f"    {name:27s} mean error toward the turn: at full lock {at_lock} deg, "
                  f"over the run {math.degrees(e.mean()):+.4f} deg")


def reproduce(per_experiment: int) -> None:
    stored = {r["key"]: r for r in csv.DictReader(open(TABLE))}
    fields = ("position_rmse", "orientation_rmse", "final_position_error",
              "dead_reckoning_rmse", "map_rmse")
    for name, exp in EXPERIMENTS.items():
        if name == "nearby_landmarks":  # a run takes 20-60 minutes
            continue
        specs = [s for s in exp.specs(exp.runs, "full")
                 if s.key() in stored and s.replay is None]
        labels = list(dict.fromkeys(s.label for s in specs))[:per_experiment]
        for spec in [next(s for s in specs if s.label == lab) for lab in labels]:
            row, _ = execute(spec)
            old = stored[spec.key()]
            rel = max(abs(float(row[k]) - float(old[k])) / max(abs(float(old[k])), 1e-300)
                      for k in fields if old.get(k) not in ("", None) and row.get(k) is not None)
            print(f"{name} {spec.label} seed {spec.seed}: this code "
                  f"{row['position_rmse']:.9f} m, stored ({old['code_version']}) "
                  f"{float(old['position_rmse']):.9f} m: "
                  + ("identical" if rel == 0 else f"largest relative difference {rel:.1e}"),
                  flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("part", choices=("bias", "reproduce"))
    p.add_argument("--per-experiment", type=int, default=2,
                   help="reproduce: configurations per experiment (seed 0 of each)")
    args = p.parse_args()
    bias() if args.part == "bias" else reproduce(args.per_experiment)


if __name__ == "__main__":
    main()
