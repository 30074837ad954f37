"""Command line: ``python -m uhs_gym {scenarios,demo,bench}``."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from uhs_gym.scenarios import list_scenarios, make_scenario

    print(f"{'name':<12} {'landmarks':>9} {'arena [m]':>15} {'route [m]':>9} {'range [m]':>9} "
          f"{'speed':>6}  description")
    for name in list_scenarios():
        s = make_scenario(name, seed=args.seed)
        w, h = s.size
        print(f"{name:<12} {s.n_landmarks:>9d} {f'{w:.0f} x {h:.0f}':>15} "
              f"{s.route_length:>9.0f} {s.sensor.max_range:>9.0f} {s.cruise_speed:>6.1f}  "
              f"{s.description}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """SLAM demo: drive the route with the waypoint controller while a filter maps."""
    from uhs_gym.metrics import chi2_band, run_episode
    from uhs_gym.slam_env import make_slam_env

    options = {"association": args.association}
    env = make_slam_env(args.scenario, filter=args.filter, render_mode="rgb_array",
                        scenario_seed=args.seed, filter_options=options,
                        expose_ids=args.association == "known")
    rec = run_episode(env, seed=args.seed, progress=not args.quiet)
    s = rec.summary
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    env.save_frame(str(out))
    lo, hi = chi2_band(3, 1)
    status = "route completed" if s["completed"] else f"stopped ({s['terminated_by'] or 'time'})"
    print(f"{args.scenario} + {type(env.filter).__name__} ({args.association} association): "
          f"{status} in {s['steps']} steps ({s['sim_seconds']:.1f} s simulated, "
          f"{s['wall_seconds']:.2f} s wall, {s['ms_per_step']:.3f} ms/step)")
    print(f"  position RMSE {s['position_rmse']:.3f} m, final error "
          f"{s['final_position_error']:.3f} m, orientation RMSE "
          f"{math.degrees(s['orientation_rmse']):.2f} deg")
    print(f"  mean pose NEES {s['mean_nees']:.2f} (3 dof; single-step 95% band "
          f"[{lo:.2f}, {hi:.2f}]), NIS per dof {s['mean_nis_per_dof']:.2f}")
    print(f"  map: {int(s['mapped'])} landmarks mapped ({int(s['spurious'])} spurious) of "
          f"{s['landmarks_true']}, RMSE {s['map_rmse']:.3f} m, "
          f"{100 * s['map_in_2sigma']:.0f}% inside their 2-sigma ellipse")
    print(f"  frame (true path green, estimate magenta, 2-sigma ellipses) written to {out}")
    env.close()
    return 0 if s["completed"] else 1


def _cmd_experiment(args: argparse.Namespace) -> int:
    from uhs_gym.experiments import run_experiment

    names = args.names
    from uhs_gym.experiments import EXPERIMENTS

    if names == ["all"]:
        names = list(EXPERIMENTS)
    for name in names:
        rows = run_experiment(name, runs=args.runs, jobs=args.jobs, out=args.out,
                              scale=args.scale, progress=not args.quiet)
        failed = sum(r.get("status") == "error" for r in rows)
        print(f"{name}: {len(rows)} runs ({failed} failed), table in {args.out}/results.csv")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from uhs_gym.experiments.report import write_report

    print(f"report written to {write_report(args.dir)}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from uhs_gym import bench

    return bench.main(args.rest)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m uhs_gym", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("scenarios", help="list the scenario presets")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_scenarios)
    p = sub.add_parser("demo", help="SLAM demo: waypoint controller + filter, PNG + summary")
    p.add_argument("--scenario", default="loop")
    p.add_argument("--filter", default="ukf", help="ekf, ukf, ...")
    p.add_argument("--association", default="known", help="known, nn or jcbb")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="demo.png", help="PNG path for the final frame")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_demo)
    p = sub.add_parser("experiment", help="run thesis experiments (Monte Carlo, cached)")
    p.add_argument("names", nargs="+", help="experiment names, or 'all'")
    p.add_argument("--runs", type=int, default=10, help="seeds per configuration")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes")
    p.add_argument("--out", default="results")
    p.add_argument("--scale", choices=("small", "full"), default="full")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_experiment)
    p = sub.add_parser("report", help="figures and REPORT.md from a results directory")
    p.add_argument("dir")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("bench", help="benchmarks (see python -m uhs_gym.bench --help)")
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
