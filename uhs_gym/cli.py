"""Command line: ``python -m uhs_gym {scenarios,demo,bench}``."""

from __future__ import annotations

import argparse
import sys
import time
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
    import gymnasium as gym
    from tqdm import tqdm

    import uhs_gym  # noqa: F401  (registers the env)
    from agents.waypoint import WaypointController

    env = gym.make("CarLikeSLAM-v0", scenario=args.scenario, render_mode="rgb_array",
                   scenario_seed=args.seed)
    base = env.unwrapped
    ctrl = WaypointController.from_env(env)
    obs, info = env.reset(seed=args.seed)
    steps, reward, t0 = 0, 0.0, time.perf_counter()
    with tqdm(total=base.max_steps, desc=f"demo {args.scenario}", unit="step",
              disable=args.quiet, mininterval=0.5) as bar:
        while True:
            action, _ = ctrl.predict(obs)
            obs, r, terminated, truncated, info = env.step(action)
            reward += r
            steps += 1
            bar.update(1)
            if terminated or truncated or ctrl.done:
                break
    wall = time.perf_counter() - t0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    base.save_frame(str(out))
    status = "route completed" if ctrl.done else f"stopped ({info['event'] or 'time limit'})"
    print(f"{args.scenario}: {status} in {steps} steps ({info['time']:.1f} s simulated, "
          f"{wall:.2f} s wall), landmarks seen {info['n_seen']}/{base.n_landmarks}, "
          f"return {reward:.1f}; frame written to {out}")
    env.close()
    return 0 if ctrl.done else 1


def _cmd_bench(args: argparse.Namespace) -> int:
    from uhs_gym import bench

    return bench.main(args.rest)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m uhs_gym", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("scenarios", help="list the scenario presets")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_scenarios)
    p = sub.add_parser("demo", help="drive a scenario with the waypoint controller, save a PNG")
    p.add_argument("--scenario", default="loop")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="demo.png", help="PNG path for the final frame")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_demo)
    p = sub.add_parser("bench", help="benchmarks (see python -m uhs_gym.bench --help)")
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
