"""Evaluate policies (trained SB3 models and baselines) on an active-SLAM task.

    python -m uhs_lab evaluate MODEL.zip --task CarLikeSLAM-Explore-v0 --episodes 10
    python -m uhs_lab evaluate --baselines --task CarLikeSLAM-Explore-v0 --episodes 10
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents  # noqa: F401  (registers the active-SLAM tasks)
from agents.baselines import make_baselines
from agents.threads import pin_threads
from uhs_gym import commandline
from uhs_gym.metrics import monte_carlo_summary
from uhs_lab.episode import run_episode

#: summary entries of :func:`run_episode` reported per policy
METRICS = ("return", "mapped", "accurately_mapped", "map_rmse", "final_position_error",
           "final_nees", "path_length", "steps")
TABLE_COLUMNS = ("return", "mapped", "accurately_mapped", "map_rmse", "final_position_error",
                 "final_nees", "path_length")


def run_policy(policy, env: gym.Env, seed: int, max_steps: int | None = None) -> dict:
    """One episode of ``policy`` on a task env: the :data:`METRICS`, the episode's end
    ``event`` and each reward term summed (``term_NAME``), from :func:`run_episode`."""
    rec = run_episode(env, controller=policy, seed=seed, max_steps=max_steps,
                      stop_when_done=False)
    s = rec.summary
    out = {k: float(s[k]) for k in METRICS}
    out["event"] = s["terminated_by"]
    out.update({k: v for k, v in s.items() if k.startswith("term_")})
    return out


def evaluate(policy, env: gym.Env, episodes: int = 10, seed: int = 1000,
             max_steps: int | None = None) -> dict:
    """Mean and 95% half-width of each metric over ``episodes`` seeded episodes."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    runs = [run_policy(policy, env, seed + k, max_steps) for k in range(episodes)]
    keys = [k for k in runs[0] if k != "event"]
    summary: dict = {k: monte_carlo_summary(np.array([r.get(k, math.nan) for r in runs],
                                                     dtype=float)) for k in keys}
    summary["episodes"] = episodes
    return summary


def format_table(results: dict[str, dict]) -> str:
    """A Markdown table of :func:`evaluate` results, one row per policy: the metrics and
    every reward term (episode sums), mean ± 95 % half-width."""
    terms = sorted({k for s in results.values() for k in s if k.startswith("term_")})
    cols = [*TABLE_COLUMNS, *terms]
    # a reward term is "NAME term": LoopClose's "return" term is not the episode return
    heads = [f"{c.removeprefix('term_')} term" if c.startswith("term_") else c for c in cols]
    lines = ["| policy | " + " | ".join(heads) + " |",
             "|---" * (len(cols) + 1) + "|"]
    for name, s in results.items():
        cells = []
        for c in cols:
            mean, half = s.get(c, (math.nan, math.nan))
            cells.append(f"{mean:.2f} ± {half:.2f}" if math.isfinite(half) else f"{mean:.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def build_parser(prog: str = "python -m uhs_lab evaluate") -> argparse.ArgumentParser:
    p = commandline.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=commandline.HelpFormatter)
    p.add_argument("model", nargs="?", help="SB3 model .zip (omit with --baselines)")
    p.add_argument("--task", default=None,
                   help="task id (default: the model's, else CarLikeSLAM-Explore-v0)")
    p.add_argument("--filter", default=None, help="filter name (default: the model's, else ekf)")
    p.add_argument("--env-kwargs", default=None,
                   help="JSON task keyword arguments (default: the model's)")
    p.add_argument("--episodes", type=int, default=10, help="seeded episodes per policy")
    p.add_argument("--seed", type=int, default=1000, help="seed of the first episode")
    p.add_argument("--baselines", action="store_true", help="also evaluate the baselines")
    p.add_argument("--json", help="write the results here (strict JSON; null where a "
                   "one-episode interval is undefined)")
    return commandline.add_debug(p)


def _json_safe(value):
    """Results as strict JSON: NaN and infinities as ``null``."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _main(args: argparse.Namespace) -> int:
    from agents.model_files import check_model, load_model, read_config

    if args.model is None and not args.baselines:
        raise ValueError("give a model, --baselines, or both")
    if isinstance(args.episodes, bool) or args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.json is not None:
        commandline.output_file("--json", args.json, (".json",))
    pin_threads(1)
    cfg = read_config(check_model(args.model)) if args.model else {}
    task = args.task or cfg.get("task", "CarLikeSLAM-Explore-v0")
    filt = args.filter or cfg.get("filter", "ekf")
    env_kwargs = (commandline.json_object("--env-kwargs", args.env_kwargs)
                  if args.env_kwargs is not None else cfg.get("env_kwargs", {}))
    try:
        env = gym.make(task, filter=filt, **env_kwargs)
    except gym.error.Error as exc:
        raise ValueError(str(exc)) from None
    results = {}
    if args.model:
        policy = load_model(args.model, env)
        results["trained"] = evaluate(policy, env, args.episodes, args.seed)
    if args.baselines:
        for name, pol in make_baselines(env).items():
            results[name] = evaluate(pol, env, args.episodes, args.seed)
    print(f"{task}, filter {filt}, env_kwargs {env_kwargs}; {args.episodes} episodes from "
          f"seed {args.seed}")
    print(format_table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(_json_safe(results), indent=2,
                                              allow_nan=False))
    return 0


def main(argv: list[str] | None = None, prog: str = "python -m uhs_lab evaluate") -> int:
    return commandline.run(build_parser(prog), _main, argv)


if __name__ == "__main__":
    sys.exit(main(prog="python -m uhs_lab.evaluate"))
