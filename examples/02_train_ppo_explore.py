"""02 — Train PPO to explore, then compare it with the baselines
=============================================================

A PPO agent (Stable-Baselines3, ``MultiInputPolicy`` on the belief ``Dict``) learns
``CarLikeSLAM-Explore-v0``: a new random field of 100 landmarks each episode, EKF-SLAM
belief as observation, the potential-based information reward plus discovery and loop
bonuses. The script writes the learning curve (evaluation return vs timesteps) as a PNG
and a Markdown table of the trained policy against the random, lawn-mower, greedy
information-gain and frontier baselines on the same evaluation seeds.

    python examples/02_train_ppo_explore.py --timesteps 300000 --n-envs 2 \\
        --out runs/ppo_explore

.. image:: ../../examples/results/ppo_explore_tuned/learning_curve.png
   :alt: learning_curve.png
"""

# sphinx_gallery_thumbnail_path = "../examples/results/ppo_explore_tuned/learning_curve.png"

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents  # noqa: F401  (registers the tasks)
from agents.baselines import make_baselines
from agents.train import load_model, train
from uhs_lab.evaluate import evaluate, format_table


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=300_000)
    p.add_argument("--n-envs", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--eval-freq", type=int, default=20_000)
    p.add_argument("--out", default="runs/ppo_explore")
    p.add_argument("--env-kwargs", default="{}", help="JSON task keyword arguments")
    args = p.parse_args(argv)
    out = Path(args.out)
    env_kwargs = json.loads(args.env_kwargs)
    train("ppo", "CarLikeSLAM-Explore-v0", args.timesteps, "ekf", args.n_envs, args.seed, out,
          env_kwargs, eval_freq=args.eval_freq, eval_episodes=5,
          algo_kwargs=dict(n_steps=1024, batch_size=256, learning_rate=3e-4, n_epochs=5))
    model = load_model(out / "model.zip")
    env = gym.make("CarLikeSLAM-Explore-v0", **env_kwargs)
    results = {"PPO (trained)": evaluate(model, env, args.episodes, seed=10_000)}
    for name, policy in make_baselines(env, seed=args.seed).items():
        results[name] = evaluate(policy, env, args.episodes, seed=10_000)
    table = format_table(results)
    (out / "evaluation.md").write_text(
        f"Evaluation on {args.episodes} seeded episodes (seeds 10000..), mean ± 95% CI\n\n"
        f"{table}\n\nCommand: python examples/02_train_ppo_explore.py "
        f"{' '.join(argv if argv is not None else sys.argv[1:])}\n")
    print(table)
    curve = out / "eval" / "evaluations.npz"
    if curve.exists():
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            print("matplotlib not installed: no learning-curve PNG (pip install '.[plot]')")
        else:
            data = np.load(curve)
            r = data["results"]
            fig, ax = plt.subplots(figsize=(6, 3.5))
            ax.plot(data["timesteps"], r.mean(axis=1), marker="o", label="PPO (eval mean)")
            ax.fill_between(data["timesteps"], r.min(axis=1), r.max(axis=1), alpha=0.2)
            for name in ("random", "greedy_info"):
                ax.axhline(results[name]["return"][0], ls="--", lw=1, label=name)
            ax.set_xlabel("timesteps")
            ax.set_ylabel("episode return")
            ax.set_title("PPO on CarLikeSLAM-Explore-v0 (EKF belief)")
            ax.legend(fontsize=8)
            fig.tight_layout()
            fig.savefig(out / "learning_curve.png", dpi=110)
            plt.close(fig)
    for junk in ("best", "checkpoints", "tb"):  # keep the committed result small
        d = out / junk
        if d.exists():
            import shutil

            shutil.rmtree(d)
    return results


if __name__ == "__main__":
    main()
