"""10 — Loop closure pays: the ActiveSLAM task, frontier vs active loop closing
=============================================================================

``CarLikeSLAM-ActiveSLAM-v0`` puts 60 landmarks in an 80 x 80 m square, gives the car an
8 m laser and 240 s. The frontier explorer keeps driving into new ground, so its pose
and map drift with the path; :class:`agents.baselines.ActiveLoopCloser` explores the same
way but drives back to its best-known landmarks whenever its position uncertainty passes
0.7 m. Both drive the same seeded episodes (field and noise per seed); the primary
metric, fixed before any training, is ``accurately_mapped`` — true landmarks whose
estimate ends within 0.5 m of them — and the verdict needs the paired 95 % interval of
``loop_closer − frontier`` to exclude zero. Writes ``baselines.md``, ``episodes.json``
and ``drift.png`` (position error against time, mean and 10-90 % band over the
episodes still running).

    python examples/10_active_loop_closing.py --episodes 30

.. image:: ../../examples/results/active_slam/drift.png
   :alt: drift.png
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents  # noqa: F401  (registers the tasks)
from agents.baselines import make_baselines
from agents.threads import pin_threads
from uhs_gym.metrics import monte_carlo_summary
from uhs_lab.episode import run_episode
from uhs_lab.experiments.verdicts import paired_difference

TASK = "CarLikeSLAM-ActiveSLAM-v0"
COLUMNS = ("accurately_mapped", "mapped", "map_rmse", "final_position_error",
           "position_rmse", "path_length", "return")


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--episodes", type=int, default=30, help="paired episodes per policy")
    p.add_argument("--seed", type=int, default=10_000, help="seed of the first episode")
    p.add_argument("--policies", nargs="+", default=["frontier", "loop_closer", "lawnmower"],
                   help="baselines to run (frontier and loop_closer are compared)")
    p.add_argument("--out", default="examples/results/active_slam", help="output folder")
    args = p.parse_args(argv)
    pin_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make(TASK)
    rows, curves = [], {}
    for name in args.policies:
        pol = make_baselines(env)[name]
        curves[name] = []
        for k in range(args.episodes):
            rec = run_episode(env, controller=pol, seed=args.seed + k, stop_when_done=False)
            s = rec.summary
            rows.append({"label": name, "seed": k, "status": "ok",
                         **{c: float(s[c]) for c in COLUMNS},
                         "closures": int(getattr(pol, "closures", 0)),
                         "event": s["terminated_by"]})
            curves[name].append((rec.steps["time"], rec.steps["position_error"]))
    diff, half = paired_difference(rows, "loop_closer", "frontier", "accurately_mapped")
    holds = math.isfinite(half) and diff - half > 0
    verdict = ("loop closure pays: the loop closer maps more landmarks accurately"
               if holds else "not established: the interval includes zero")
    lines = [f"# {TASK}: does loop closure pay?", "",
             f"{args.episodes} paired episodes (seeds {args.seed}..{args.seed + args.episodes - 1}"
             "), mean ± 95 % interval. Primary metric: `accurately_mapped` (estimate within "
             "0.5 m of the truth at the end of the episode).", "",
             "| policy | " + " | ".join(COLUMNS) + " | closures |",
             "|---" * (len(COLUMNS) + 2) + "|"]
    for name in args.policies:
        cells = []
        for c in (*COLUMNS, "closures"):
            m, h = monte_carlo_summary(np.array([r[c] for r in rows if r["label"] == name],
                                                float))
            cells.append(f"{m:.2f} ± {h:.2f}" if math.isfinite(h) else f"{m:.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", f"Paired difference loop_closer − frontier (accurately mapped): "
              f"**{diff:+.2f} ± {half:.2f}** (95 %, {args.episodes} seeds) → {verdict}.", "",
              f"Command: `python examples/10_active_loop_closing.py --episodes {args.episodes}"
              f" --seed {args.seed}`."]
    (out / "baselines.md").write_text("\n".join(lines) + "\n")
    (out / "episodes.json").write_text(json.dumps(rows, indent=1, default=str))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    for name, runs in curves.items():
        # episodes that end early (leaving the arena) drop out of the later statistics
        n = max(len(t) for t, _ in runs)
        t = next(t for t, _ in runs if len(t) == n)
        e = np.full((len(runs), n), np.nan)
        for j, (_, pe) in enumerate(runs):
            e[j, :len(pe)] = pe
        ax.plot(t, np.nanmean(e, axis=0), label=f"{name} (mean)")
        ax.fill_between(t, np.nanpercentile(e, 10, axis=0), np.nanpercentile(e, 90, axis=0),
                        alpha=0.2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position error [m]")
    ax.set_title(f"{TASK}: pose error over {args.episodes} episodes (10-90 % band)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "drift.png", dpi=110)
    plt.close(fig)
    print("\n".join(lines))
    return {"diff": diff, "half": half, "holds": bool(holds)}


if __name__ == "__main__":
    main()
