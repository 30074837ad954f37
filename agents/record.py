"""Record a policy's episode on an active-SLAM task as a GIF, with the belief drawn.

    python -m agents.record runs/ppo/model.zip --out explore.gif
    python -m agents.record --baseline greedy_info --task CarLikeSLAM-Explore-v0 --out g.gif

Each frame is the env's ``rgb_array`` render: landmarks, true path (green), the filter's
estimated path and landmark ellipses (magenta), sensor footprint. Needs the ``video``
extra (imageio).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

from agents.baselines import make_baselines
from agents.tasks import TASKS
from agents.threads import pin_threads
from uhs_gym import commandline


def record(policy, env: gym.Env, out: str | Path, seed: int = 0, max_frames: int = 400,
           every: int = 1, fps: int = 10, shrink: int = 2) -> Path:
    """Run one episode of ``policy`` on ``env`` (made with ``render_mode="rgb_array"``)
    and write every ``every``-th frame (at most ``max_frames``, every ``shrink``-th
    pixel) to the animation ``out`` (:data:`FORMATS`)."""
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be an integer >= 1, got {every!r}")
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 1:
        raise ValueError(f"max_frames must be an integer >= 1, got {max_frames!r}")
    try:
        import imageio.v2 as imageio
    except ImportError as exc:
        raise ImportError("recording needs the 'video' extra: pip install -c constraints.txt "
                          "-e '.[video]'") from exc
    if env.unwrapped.render_mode != "rgb_array":
        raise ValueError("env must be made with render_mode='rgb_array'")
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    frames, state, start, k = [env.render()], None, True, 0
    while len(frames) < max_frames:
        action, state = policy.predict(obs, state=state, episode_start=np.array([start]),
                                       deterministic=True)
        start = False
        obs, _, terminated, truncated, _ = env.step(action)
        k += 1
        if k % every == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(out, [f[::shrink, ::shrink] for f in frames], duration=1.0 / fps,
                    loop=0)
    return out


#: the formats ``record`` writes (imageio: GIF, animated PNG, MP4 with ffmpeg)
FORMATS = (".gif", ".png", ".apng", ".mp4")


def build_parser(prog: str = "python -m agents.record") -> argparse.ArgumentParser:
    p = commandline.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=commandline.HelpFormatter)
    p.add_argument("model", nargs="?", help="SB3 model .zip (or --baseline)")
    p.add_argument("--baseline", default=None,
                   help="record a baseline instead: random, lawnmower, greedy_info, frontier")
    p.add_argument("--task", default=None, choices=sorted(TASKS),
                   help="task id (default: the model's)")
    p.add_argument("--env-kwargs", default=None, help="JSON task kwargs (default: the model's)")
    p.add_argument("--seed", type=int, default=0, help="episode seed")
    p.add_argument("--every", type=int, default=1, help="keep every n-th decision's frame")
    p.add_argument("--max-frames", type=int, default=400, help="frames at most")
    p.add_argument("--out", default="episode.gif",
                   help=f"animation path, one of {', '.join(FORMATS)}")
    return commandline.add_debug(p)


def _main(args: argparse.Namespace) -> int:
    from agents.model_files import check_model, load_model, read_config

    if (args.model is None) == (args.baseline is None):
        raise ValueError("give a model or --baseline NAME (one of them)")
    if args.every < 1:
        raise ValueError(f"--every must be >= 1, got {args.every}")
    if args.max_frames < 1:
        raise ValueError(f"--max-frames must be >= 1, got {args.max_frames}")
    commandline.output_file("--out", args.out, FORMATS)
    pin_threads(1)
    cfg = read_config(check_model(args.model)) if args.model else {}
    task = args.task or cfg.get("task", "CarLikeSLAM-Explore-v0")
    env_kwargs = (commandline.json_object("--env-kwargs", args.env_kwargs)
                  if args.env_kwargs is not None else cfg.get("env_kwargs", {}))
    env = gym.make(task, filter=cfg.get("filter", "ekf"), render_mode="rgb_array", **env_kwargs)
    if args.model:
        policy = load_model(args.model, env)
    else:
        pols = make_baselines(env)
        if args.baseline not in pols:
            raise ValueError(f"--baseline must be one of {sorted(pols)}, got {args.baseline!r}")
        policy = pols[args.baseline]
    out = record(policy, env, args.out, args.seed, args.max_frames, args.every)
    print(f"wrote {out}")
    return 0


def main(argv: list[str] | None = None, prog: str = "python -m agents.record") -> int:
    return commandline.run(build_parser(prog), _main, argv)


if __name__ == "__main__":
    sys.exit(main())
