"""Evaluate policies (trained SB3 models and baselines) on an active-SLAM task.

    python -m agents.evaluate MODEL.zip --task CarLikeSLAM-Explore-v0 --episodes 10
    python -m agents.evaluate --baselines --task CarLikeSLAM-Explore-v0 --episodes 10
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import uhs_gym  # noqa: F401  (registers the tasks)
from uhs_gym.metrics import monte_carlo_summary, pose_nees, position_error

METRICS = ("return", "mapped", "final_position_error", "final_nees", "path_length")


def run_policy(policy, env, seed: int, max_steps: int | None = None) -> dict:
    """One episode; returns the metrics and the summed reward terms."""
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    total, terms, path, prev = 0.0, {}, 0.0, info["true_pose"][:2]
    start = True
    steps = 0
    while True:
        action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
        start = False
        obs, r, terminated, truncated, info = env.step(action)
        steps += 1
        total += r
        for k, v in info.get("reward_terms", {}).items():
            terms[k] = terms.get(k, 0.0) + v
        path += float(np.hypot(*(info["true_pose"][:2] - prev)))
        prev = info["true_pose"][:2]
        if terminated or truncated or (max_steps is not None and steps >= max_steps):
            break
    b = info["belief"]
    out = {"return": total, "mapped": float(b.n_landmarks),
           "final_position_error": float(position_error(b.pose_mean, info["true_pose"])),
           "final_nees": pose_nees(b.pose_mean, b.pose_cov, info["true_pose"]),
           "path_length": path, "steps": steps, "event": info.get("event")}
    out.update({f"term_{k}": v for k, v in terms.items()})
    return out


def evaluate(policy, env, episodes: int = 10, seed: int = 1000,
             max_steps: int | None = None) -> dict:
    """Mean and 95% half-width of each metric over ``episodes`` seeded episodes."""
    runs = [run_policy(policy, env, seed + k, max_steps) for k in range(episodes)]
    keys = [k for k in runs[0] if k not in ("event",)]
    summary = {}
    for k in keys:
        mean, half = monte_carlo_summary(np.array([r[k] for r in runs], dtype=float))
        summary[k] = (mean, half)
    summary["episodes"] = episodes
    return summary


def baselines(env, seed: int = 0) -> dict:
    """The baseline policies for ``env`` (a task env)."""
    from agents.baselines import (
        FrontierExplorer,
        GreedyInfoExplorer,
        RandomPolicy,
        lawnmower_controller,
    )

    return {"random": RandomPolicy(env.action_space, seed),
            "lawnmower": lawnmower_controller(env),
            "greedy_info": GreedyInfoExplorer(env),
            "frontier": FrontierExplorer(env)}


def format_table(results: dict[str, dict]) -> str:
    cols = ["return", "mapped", "final_position_error", "final_nees", "path_length"]
    lines = ["| policy | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, s in results.items():
        cells = []
        for c in cols:
            mean, half = s[c]
            cells.append(f"{mean:.2f} ± {half:.2f}" if math.isfinite(half) else f"{mean:.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.evaluate", description=__doc__)
    p.add_argument("model", nargs="?", help="SB3 model .zip (omit with --baselines)")
    p.add_argument("--task", default="CarLikeSLAM-Explore-v0")
    p.add_argument("--filter", default="ekf")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--baselines", action="store_true", help="also evaluate the baselines")
    p.add_argument("--json", help="write the results here")
    args = p.parse_args(argv)
    env = gym.make(args.task, filter=args.filter)
    results = {}
    if args.model:
        from agents.train import load_model

        results["trained"] = evaluate(load_model(args.model), env, args.episodes, args.seed)
    if args.baselines or not args.model:
        for name, pol in baselines(env).items():
            results[name] = evaluate(pol, env, args.episodes, args.seed)
    print(format_table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
