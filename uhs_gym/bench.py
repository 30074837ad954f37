"""Benchmarks that print figures: ``python -m uhs_gym.bench env``.

Timings, not assertions: run on an idle machine, one process per benchmark.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def bench_env(scenarios: list[str], steps: int, repeats: int) -> list[tuple[str, float]]:
    """Raw env steps/s through ``gym.make`` (default wrappers on, no rendering) with a
    constant action; the best of ``repeats`` runs is reported."""
    import gymnasium as gym

    import uhs_gym  # noqa: F401

    rows = []
    for name in scenarios:
        env = gym.make("CarLikeSLAM-v0", scenario=name)
        action = np.array([-0.2, 0.05], dtype=np.float32)
        best = 0.0
        for rep in range(repeats):
            env.reset(seed=rep)
            t0 = time.perf_counter()
            for _ in range(steps):
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    env.reset()
            best = max(best, steps / (time.perf_counter() - t0))
        n_lm = env.unwrapped.n_landmarks
        env.close()
        rows.append((name, best))
        print(f"env  {name:<12} L={n_lm:<5d} {best:>10,.0f} steps/s", flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m uhs_gym.bench", description=__doc__)
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("env", help="raw environment steps per second")
    p.add_argument("--scenarios", nargs="+", default=["loop", "corridor"])
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    if args.what == "env":
        bench_env(args.scenarios, args.steps, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
