"""01 — Drive a scenario with the waypoint controller
==================================================

The car-like robot follows the preset's route from its ground-truth pose, as the classic
SLAM simulators do, while the laser scans the landmark field. At the end we print how
many landmarks were seen and save the final frame (true path, landmarks, sensor
footprint, last detections) as a PNG.

    python examples/01_drive_waypoints.py --scenario domestic --out domestic.png
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import uhs_gym  # noqa: F401  (registers CarLikeSLAM-v0)
from agents import WaypointController


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="loop")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="drive.png")
    args = parser.parse_args(argv)

    env = gym.make("CarLikeSLAM-v0", scenario=args.scenario, render_mode="rgb_array")
    controller = WaypointController.from_env(env)
    obs, info = env.reset(seed=args.seed)
    steps = 0
    while not controller.done:
        action, _ = controller.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    env.unwrapped.save_frame(args.out)
    summary = dict(scenario=args.scenario, steps=steps, seconds=info["time"],
                   seen=info["n_seen"], landmarks=env.unwrapped.n_landmarks,
                   completed=controller.done)
    print(", ".join(f"{k}={v}" for k, v in summary.items()))
    env.close()
    return summary


if __name__ == "__main__":
    main()
