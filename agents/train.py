"""Train an active-SLAM policy with Stable-Baselines3.

    python -m agents.train --algo ppo --task CarLikeSLAM-Explore-v0 --timesteps 200000 \\
        --filter ekf --n-envs 2 --out runs/ppo_explore

Writes ``OUT/model.zip``, ``OUT/config.json`` (the command, seeds, versions),
``OUT/checkpoints/``, ``OUT/eval/`` (evaluation callback logs) and TensorBoard logs in
``OUT/tb/`` when ``tensorboard`` is installed.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import sys
import time
from pathlib import Path

import gymnasium as gym

from agents.tasks import register_tasks
from agents.threads import pin_threads

ALGOS = ("ppo", "sac")


def _sb3():
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("training needs the 'rl' extra: pip install -c constraints.txt "
                          "-e '.[rl]'") from exc
    return sb3


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter,
                    argparse.RawDescriptionHelpFormatter):
    """``--help`` with the module docstring as written and every default shown."""


def make_env_fn(task: str, filter: str, seed: int, env_kwargs: dict | None = None):
    """A picklable env factory for SB3's vectorised envs."""
    kwargs = dict(env_kwargs or {})

    def _make():
        from stable_baselines3.common.monitor import Monitor

        register_tasks()  # a spawned worker imports this module afresh
        pin_threads(1)  # the env and its filter: small matrices, one BLAS thread
        env = gym.make(task, filter=filter, **kwargs)
        env.reset(seed=seed)
        return Monitor(env)

    return _make


def make_vec(task: str, filter: str, n_envs: int, seed: int, env_kwargs: dict | None = None):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [make_env_fn(task, filter, seed + k, env_kwargs) for k in range(n_envs)]
    if n_envs > 1:
        return SubprocVecEnv(fns, start_method="fork" if sys.platform != "win32" else "spawn")
    return DummyVecEnv(fns)


def train(algo: str = "ppo", task: str = "CarLikeSLAM-Explore-v0", timesteps: int = 100_000,
          filter: str = "ekf", n_envs: int = 1, seed: int = 0, out: str | Path = "runs/train",
          env_kwargs: dict | None = None, eval_freq: int = 10_000, eval_episodes: int = 5,
          algo_kwargs: dict | None = None, verbose: int = 0, threads: int | None = 1):
    """Train and save; returns the SB3 model. ``threads``: torch and BLAS threads of the
    learner (``None``: the libraries' defaults); env workers always run one."""
    sb3 = _sb3()
    pin_threads(threads)
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    if timesteps < 1 or n_envs < 1:
        raise ValueError(f"timesteps and n_envs must be >= 1, got {timesteps}, {n_envs}")
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    venv = make_vec(task, filter, n_envs, seed, env_kwargs)
    eval_env = make_vec(task, filter, 1, seed + 10_000, env_kwargs)
    tb = str(out / "tb") if importlib.util.find_spec("tensorboard") else None
    cls = sb3.PPO if algo == "ppo" else sb3.SAC
    kwargs = dict(algo_kwargs or {})
    model = cls("MultiInputPolicy", venv, seed=seed, verbose=verbose, tensorboard_log=tb,
                device="cpu", **kwargs)
    callbacks = [
        EvalCallback(eval_env, n_eval_episodes=eval_episodes,
                     eval_freq=max(eval_freq // n_envs, 1), log_path=str(out / "eval"),
                     best_model_save_path=str(out / "best"), deterministic=True),
        CheckpointCallback(save_freq=max(5 * eval_freq // n_envs, 1),
                           save_path=str(out / "checkpoints"), name_prefix="model"),
    ]
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=callbacks, progress_bar=False)
    wall = time.perf_counter() - t0
    model.save(out / "model.zip")
    config = dict(algo=algo, task=task, timesteps=timesteps, filter=filter, n_envs=n_envs,
                  seed=seed, env_kwargs=env_kwargs or {}, algo_kwargs=kwargs,
                  threads=threads, wall_seconds=wall, command=" ".join(sys.argv),
                  python=platform.python_version(),
                  sb3=sb3.__version__)
    (out / "config.json").write_text(json.dumps(config, indent=2, default=str))
    venv.close()
    eval_env.close()
    return model


def load_model(path: str | Path):
    """Load a saved model; the algorithm comes from ``config.json`` beside it."""
    sb3 = _sb3()
    path = Path(path)
    cfg = path.parent / "config.json"
    algo = json.loads(cfg.read_text())["algo"] if cfg.exists() else "ppo"
    return (sb3.PPO if algo == "ppo" else sb3.SAC).load(path, device="cpu")


def build_parser(prog: str = "python -m agents.train") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--algo", choices=ALGOS, default="ppo", help="SB3 algorithm")
    p.add_argument("--task", default="CarLikeSLAM-Explore-v0", help="task id")
    p.add_argument("--timesteps", type=int, default=100_000, help="environment steps")
    p.add_argument("--filter", default="ekf", help="filter name (filters.available())")
    p.add_argument("--n-envs", type=int, default=1, help="parallel envs (SubprocVecEnv if > 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the model and the envs")
    p.add_argument("--eval-freq", type=int, default=10_000, help="steps between evaluations")
    p.add_argument("--out", default="runs/train", help="output folder")
    p.add_argument("--env-kwargs", default="{}", help="JSON dict of task keyword arguments")
    p.add_argument("--threads", type=int, default=1,
                   help="torch/BLAS threads of the learner (0: the libraries' defaults)")
    return p


def main(argv: list[str] | None = None, prog: str = "python -m agents.train") -> int:
    args = build_parser(prog).parse_args(argv)
    train(args.algo, args.task, args.timesteps, args.filter, args.n_envs, args.seed, args.out,
          json.loads(args.env_kwargs), args.eval_freq, verbose=1,
          threads=args.threads or None)
    print(f"saved {Path(args.out) / 'model.zip'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
