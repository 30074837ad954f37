"""Command line of the study layer: ``python -m uhs_lab COMMAND`` (or ``uhs-gym COMMAND``).

Commands: ``scenarios`` (list the presets), ``demo`` (a SLAM run on a route: PNG and
summary), ``experiment`` (the thesis' Monte Carlo experiments, cached), ``report``
(figures and REPORT.md of a results folder), ``bench`` (benchmarks), ``train``,
``tune``, ``evaluate`` and ``record`` (active-SLAM policies; the ``rl`` and ``video`` extras).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import filters
from filters.registry import BUILTIN_NAMES
from uhs_gym import commandline
from uhs_gym.metrics import chi2_band
from uhs_gym.scenarios import list_scenarios, make_scenario
from uhs_lab.episode import run_episode
from uhs_lab.slam_env import make_slam_env

HELP = commandline.HelpFormatter


def _prog() -> str:
    """How this CLI was started, for usage lines (``uhs-gym`` or ``python -m uhs_lab``)."""
    name = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""
    return name if name == "uhs-gym" else "python -m uhs_lab"


def _cmd_scenarios(args: argparse.Namespace) -> int:
    print(f"{'name':<12} {'landmarks':>9} {'arena [m]':>15} {'route [m]':>9} {'range [m]':>9} "
          f"{'speed':>6}  description")
    for name in list_scenarios():
        s = make_scenario(name, seed=args.seed)
        w, h = s.size
        print(f"{name:<12} {s.n_landmarks:>9d} {f'{w:.0f} x {h:.0f}':>15} "
              f"{s.route_length:>9.0f} {s.sensor.max_range:>9.0f} {s.cruise_speed:>6.1f}  "
              f"{s.description}")
    return 0


#: the image formats a frame is written in (pygame's)
FRAME_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tga")


def _cmd_demo(args: argparse.Namespace) -> int:
    """SLAM demo: drive the route with the waypoint controller while a filter maps."""
    commandline.output_file("--out", args.out, FRAME_SUFFIXES)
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
    nis_text = (f"NIS per dof {s['mean_nis_per_dof']:.2f}" if math.isfinite(
        s["mean_nis_per_dof"]) else "no NIS (the filter reports no scan innovations)")
    print(f"  mean pose NEES {s['mean_nees']:.2f} (3 dof; single-step 95% band "
          f"[{lo:.2f}, {hi:.2f}]), {nis_text}")
    print(f"  map: {int(s['mapped'])} landmarks mapped ({int(s['spurious'])} spurious) of "
          f"{s['landmarks_true']}, RMSE {s['map_rmse']:.3f} m, "
          f"{100 * s['map_in_2sigma']:.0f}% inside their 2-sigma ellipse")
    print(f"  frame (true path green, estimate magenta, 2-sigma ellipses) written to {out}")
    env.close()
    return 0 if s["completed"] else 1


def _cmd_experiment(args: argparse.Namespace) -> int:
    from uhs_lab.experiments import EXPERIMENTS, run_experiment
    from uhs_lab.experiments.sweep import read_coverage

    names = list(EXPERIMENTS) if args.names == ["all"] else args.names
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        raise ValueError(f"experiment names must be among {sorted(EXPERIMENTS)} or 'all', "
                         f"got {unknown}")
    commandline.output_dir("--out", args.out)
    if args.plan:
        return _plan(names, args)
    if not args.stored_only:
        _check_datasets(names, args.data_dir, args.only, args.runs, args.scale)
    status = 0
    for name in names:
        rows = run_experiment(name, runs=args.runs, jobs=args.jobs, out=args.out,
                              scale=args.scale, progress=not args.quiet,
                              backend=args.backend, address=args.address,
                              retry=not args.no_retry, reuse_stale=args.reuse_stale,
                              data_dir=args.data_dir, compute=not args.stored_only,
                              only=None if args.only is None else tuple(args.only))
        failed = [r for r in rows if r.get("status") == "error"]
        if args.stored_only:
            cov = read_coverage(args.out).get(name, {})
            missing = cov.get("planned", len(rows)) - len(rows)
            print(f"{name}: {len(rows)} stored runs ({len(failed)} failed), {missing} not run "
                  f"(--stored-only){'; the report marks it interim' if missing else ''}")
            continue
        print(f"{name}: {len(rows)} runs ({len(failed)} failed), table in "
              f"{args.out}/results.csv")
        if failed:
            r = failed[0]
            print(f"error: {len(failed)} of {len(rows)} runs of {name} failed; first: "
                  f"{r.get('label')} seed {r.get('seed')}: {r.get('error')}", file=sys.stderr)
            status = 1
    return status


def _check_datasets(names: list[str], data_dir, only, runs, scale) -> None:
    """The recorded datasets the runs to compute replay are there (before any is run)."""
    from uhs_gym import datasets
    from uhs_lab.experiments import experiment_specs
    from uhs_lab.experiments.sweep import selected

    if data_dir is not None:
        commandline.input_dir("--data-dir", data_dir)
    needed = set()
    for name in names:
        specs = experiment_specs(name, runs, scale)
        specs = [specs[i] for i in selected(specs, None if only is None else tuple(only))]
        needed |= {s.replay.dataset for s in specs if s.replay is not None}
    for dataset in sorted(needed):
        datasets.data_root(dataset, data_dir)  # FileNotFoundError naming what is missing


def _plan(names: list[str], args: argparse.Namespace) -> int:
    """``experiment --plan``: what is left to compute, per configuration and claim."""
    from uhs_lab.experiments import EXPERIMENTS, experiment_specs
    from uhs_lab.experiments.plan import plan_experiment, plan_text
    from uhs_lab.experiments.sweep import selected

    total, blind, missing = 0.0, 0, 0
    for name in names:
        specs = experiment_specs(name, args.runs, args.scale)
        try:
            specs = [specs[i] for i in selected(specs, args.only)]
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
        p = plan_experiment(name, specs, args.out, EXPERIMENTS[name].claims,
                            reuse_stale=args.reuse_stale)
        total += p.seconds
        blind += sum(lp.missing - lp.estimated for lp in p.labels)
        missing += p.missing
        print(plan_text(p))
    if len(names) > 1:
        if missing and blind == missing:
            print(f"total: {missing} runs to compute, cost unknown (no earlier run to "
                  "estimate from)")
        else:
            more = f" + {blind} runs of unknown cost" if blind else ""
            print(f"total: about {total / 3600:.1f} CPU-hours (one core per run){more}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from uhs_lab.experiments.report import write_report

    folder = commandline.input_dir("DIR", args.dir)
    if not any((folder / f).exists() for f in ("results.csv", "coverage.json", "runs")):
        raise ValueError(f"DIR {args.dir!r} is not a results folder of 'experiment' (no "
                         "results.csv, coverage.json or runs/)")
    print(f"report written to {write_report(args.dir)}")
    return 0


def _cmd_bench(rest: list[str]) -> int:
    from uhs_lab import bench

    return bench.main(rest, prog=f"{_prog()} bench")


def _cmd_train(rest: list[str]) -> int:
    from agents import train

    return train.main(rest, prog=f"{_prog()} train")


def _cmd_tune(rest: list[str]) -> int:
    from agents import tune

    return tune.main(rest, prog=f"{_prog()} tune")


def _cmd_record(rest: list[str]) -> int:
    from agents import record

    return record.main(rest, prog=f"{_prog()} record")


def _cmd_evaluate(rest: list[str]) -> int:
    from uhs_lab import evaluate

    return evaluate.main(rest, prog=f"{_prog()} evaluate")


#: commands with a parser of their own: everything after the name goes to it
PASSTHROUGH = {"bench": _cmd_bench, "train": _cmd_train, "tune": _cmd_tune,
               "evaluate": _cmd_evaluate, "record": _cmd_record}


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    parser = commandline.ArgumentParser(prog=prog or _prog(), description=__doc__,
                                     formatter_class=commandline.HelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("scenarios", help="list the scenario presets", formatter_class=HELP)
    p.add_argument("--seed", type=int, default=0, help="generator seed of the presets")
    p.set_defaults(func=_cmd_scenarios)
    p = sub.add_parser("demo", help="SLAM demo: waypoint controller + filter, PNG + summary",
                       formatter_class=HELP)
    p.add_argument("--scenario", default="loop", help="scenario preset")
    p.add_argument("--filter", default="ukf", help="filter: "
                   + ", ".join(dict.fromkeys([*BUILTIN_NAMES, *filters.available()])))
    p.add_argument("--association", default="known", help="known, nn or jcbb (ml: particles)")
    p.add_argument("--seed", type=int, default=0, help="scenario and episode seed")
    p.add_argument("--out", default="demo.png", help="PNG path for the final frame")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_demo)
    p = sub.add_parser("experiment", help="run thesis experiments (Monte Carlo, cached)",
                       formatter_class=HELP)
    p.add_argument("names", nargs="+", help="experiment names, or 'all'")
    p.add_argument("--runs", type=int, default=None,
                   help="seeds per configuration (default: the experiment's own: 30 where a "
                        "run costs under a CPU-minute, else 10; 1 with --scale small)")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes")
    p.add_argument("--out", default="results", help="results folder (cache and table)")
    p.add_argument("--scale", choices=("small", "full"), default="full", help="study size")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: this process or a pool of --jobs processes; ray: one Ray "
                   "task per run (extra '.[ray]')")
    p.add_argument("--address", default=None,
                   help="Ray cluster to join: 'auto' or ray://host:port (default: start a "
                   "local Ray instance with --jobs CPUs)")
    p.add_argument("--no-retry", action="store_true",
                   help="keep stored failed runs instead of recomputing them")
    p.add_argument("--reuse-stale", action="store_true",
                   help="use stored runs made by another code version when this version "
                   "has none")
    p.add_argument("--data-dir", default=None,
                   help="folder holding the dataset folders (default: $UHS_GYM_DATA, else "
                   "shared/data beside the checkout)")
    p.add_argument("--stored-only", action="store_true",
                   help="run nothing: table the stored runs (an interim report for a study "
                   "still running elsewhere; the report judges no claim of an experiment "
                   "with runs missing)")
    p.add_argument("--only", nargs="+", metavar="PREFIX", default=None,
                   help="compute only the configurations whose label starts with one of "
                   "these prefixes, whole parts between '/' (e.g. uhs isam2/60; "
                   "known/fastslam1/100 does not select known/fastslam1/1000); the other "
                   "stored runs are tabled as with --stored-only")
    p.add_argument("--plan", action="store_true",
                   help="run nothing: print, per configuration and per claim, the runs "
                   "this code has not stored yet and their CPU time estimated from "
                   "earlier runs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_experiment)
    p = sub.add_parser("report", help="figures and REPORT.md from a results folder",
                       formatter_class=HELP)
    p.add_argument("dir", help="results folder of 'experiment'")
    p.set_defaults(func=_cmd_report)
    parser.commands = dict(sub.choices)  # type: ignore[attr-defined]
    for name, command in parser.commands.items():
        if name not in PASSTHROUGH:
            commandline.add_debug(command)
    for name, text in (
            ("bench", "benchmarks: env, filters, rl (see 'bench --help')"),
            ("train", "train an active-SLAM policy with SB3 (see 'train --help')"),
            ("tune", "search a policy's hyperparameters with Optuna (see 'tune --help')"),
            ("evaluate", "evaluate policies and baselines on a task (see 'evaluate --help')"),
            ("record", "GIF of a policy's episode with the belief drawn (see 'record --help')")):
        p = sub.add_parser(name, help=text, add_help=False)
        p.add_argument("rest", nargs=argparse.REMAINDER)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in PASSTHROUGH:
        return PASSTHROUGH[argv[0]](argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    # the command's own parser (its prog names the command) parses again for run()
    command = parser.commands[args.command]
    return commandline.run(command, lambda a: a.func(a), argv[1:])


if __name__ == "__main__":
    sys.exit(main())
