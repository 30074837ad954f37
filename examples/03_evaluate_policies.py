"""03 — A trained active-SLAM policy against every baseline, on paired episodes
============================================================================

Every policy drives the same seeded episodes (the same random field and noise per seed),
so the per-seed difference of the primary metric between the trained policy and the best
baseline is paired; the verdict needs its 95 % interval to exclude zero. Writes
``evaluation.md`` (table, paired difference, verdict), ``episodes.json`` (every episode),
``learning_curve.png`` (from the training's evaluation callback) and ``episode.gif``.

    python examples/03_evaluate_policies.py examples/results/ppo_explore_tuned --episodes 30

.. image:: ../../examples/results/ppo_explore_tuned/episode.gif
   :alt: episode.gif
"""

# sphinx_gallery_thumbnail_path = "../examples/results/ppo_explore_tuned/episode.gif"

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents  # noqa: F401  (registers the tasks)
from agents.baselines import make_baselines
from agents.record import record
from agents.threads import pin_threads
from agents.train import load_config, load_model
from uhs_lab.evaluate import run_policy
from uhs_lab.experiments.verdicts import paired_difference

#: the primary metric per task and whether larger is better: landmarks mapped; for
#: LoopClose the end-of-episode return term, minus the distance from the start [m] (the
#: task's "come back"; mapped landmarks in the table show it did not stay at home)
PRIMARY = {"CarLikeSLAM-Explore-v0": ("mapped", True),
           "CarLikeSLAM-LoopClose-v0": ("term_return", True),
           "CarLikeSLAM-ActiveSLAM-v0": ("accurately_mapped", True)}
COLUMNS = ("return", "mapped", "accurately_mapped", "map_rmse", "final_position_error",
           "final_nees", "path_length")


def _mean_ci(v: np.ndarray) -> str:
    from uhs_gym.metrics import monte_carlo_summary

    m, h = monte_carlo_summary(v)
    return f"{m:.2f} ± {h:.2f}" if math.isfinite(h) else f"{m:.2f}"


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("run", help="training output folder (model.zip, config.json)")
    p.add_argument("--episodes", type=int, default=30, help="paired episodes per policy")
    p.add_argument("--seed", type=int, default=10_000, help="seed of the first episode")
    p.add_argument("--gif-frames", type=int, default=200, help="frames of the GIF")
    args = p.parse_args(argv)
    pin_threads(1)
    run = Path(args.run)
    cfg = load_config(run / "model.zip")
    task, env_kwargs = cfg["task"], cfg.get("env_kwargs", {})
    env = gym.make(task, filter=cfg.get("filter", "ekf"), **env_kwargs)
    policies = {"trained": load_model(run / "model.zip", env), **make_baselines(env)}
    rows = []
    for name, pol in policies.items():
        for k in range(args.episodes):
            r = run_policy(pol, env, args.seed + k)
            rows.append({"label": name, "seed": k, "status": "ok", **r})
    key, larger = PRIMARY[task]
    columns = COLUMNS + ((key,) if key not in COLUMNS else ())
    base_means = {n: np.mean([r[key] for r in rows if r["label"] == n])
                  for n in policies if n != "trained"}
    best = (max if larger else min)(base_means, key=base_means.get)
    diff, half = paired_difference(rows, "trained", best, key)
    better = (diff - half > 0) if larger else (diff + half < 0)
    verdict = ("the trained policy beats the best baseline" if better else
               "not established: the interval includes zero or favours the baseline")
    lines = [f"# {task}: trained {cfg['algo'].upper()} vs the baselines", "",
             f"{args.episodes} paired episodes (seeds {args.seed}..{args.seed + args.episodes - 1},"
             f" the same for every policy), env_kwargs {env_kwargs}; mean ± 95 % interval.",
             "", "| policy | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for name in policies:
        vals = [np.array([r.get(c, math.nan) for r in rows if r["label"] == name], float)
                for c in columns]
        lines.append(f"| {name} | " + " | ".join(_mean_ci(v) for v in vals) + " |")
    lines += ["", f"Primary metric: `{key}` ({'higher' if larger else 'lower'} is better). "
              f"Best baseline: **{best}**. Paired difference trained − {best}: "
              f"**{diff:+.3f} ± {half:.3f}** (95 %, {args.episodes} seeds) → {verdict}.", "",
              f"Training: `{cfg['command']}` ({cfg.get('wall_seconds', float('nan')) / 60:.1f} "
              f"min, {cfg.get('fps', float('nan')):.0f} decisions/s, commit "
              f"{cfg.get('git_commit')})."]
    (run / "evaluation.md").write_text("\n".join(lines) + "\n")
    (run / "episodes.json").write_text(json.dumps(rows, indent=1, default=str))
    curve = run / "eval" / "evaluations.npz"
    if curve.exists():
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        data = np.load(curve)
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(data["timesteps"], data["results"].mean(axis=1), marker="o",
                label=f"{cfg['algo'].upper()} (evaluation mean)")
        ax.set_xlabel("decisions")
        ax.set_ylabel("episode return")
        ax.set_title(f"{task}, {cfg.get('filter', 'ekf').upper()} belief")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(run / "learning_curve.png", dpi=110)
        plt.close(fig)
    genv = gym.make(task, filter=cfg.get("filter", "ekf"), render_mode="rgb_array",
                    **env_kwargs)
    record(load_model(run / "model.zip", genv), genv, run / "episode.gif", seed=args.seed,
           max_frames=args.gif_frames)
    print("\n".join(lines))
    return {"diff": diff, "half": half, "best": best, "better": bool(better)}


if __name__ == "__main__":
    main()
