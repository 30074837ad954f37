"""Train an active-SLAM policy with Stable-Baselines3, the way RL Baselines3 Zoo does.

    python -m agents.train --algo ppo --task CarLikeSLAM-Explore-v0 --out runs/ppo_explore
    python -m agents.train --algo ppo --task CarLikeSLAM-Explore-v0 --out runs/ppo2 \\
        --hyperparams learning_rate=1e-4 n_steps=2048 --timesteps 500000
    python -m agents.train --resume runs/ppo_explore/model.zip --timesteps 100000 --out runs/more

Hyperparameters come from ``agents/hyperparams.yml`` (per algorithm and task), then
``--hyperparams key=value`` overrides. Writes ``OUT/model.zip``, ``OUT/vecnormalize.pkl``
(with ``normalize``), ``OUT/config.json`` (everything needed to rerun: the command as
written, the resolved hyperparameters, seeds, versions and the git commit),
``OUT/checkpoints/``, ``OUT/eval/`` (evaluation callback) and TensorBoard logs in
``OUT/tb/`` with the SLAM metrics of every finished episode under ``slam/``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import importlib.resources
import importlib.util
import json
import math
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.model_files import (  # NormalizedPolicy, load_model: imported from here too
    NormalizedPolicy,  # noqa: F401
    check_model,
    load_model,  # noqa: F401
    load_policy_model,
    read_config,
    read_vecnormalize,
)
from agents.tasks import TASKS, register_tasks
from agents.threads import pin_threads
from agents.vector_tasks import batchable as task_batchable
from uhs_gym import commandline
from uhs_gym.metrics import pose_nees, position_error

ALGOS = ("ppo", "sac")
#: hyperparameter entries that are not arguments of the SB3 algorithm
SPECIAL = ("n_timesteps", "n_envs", "normalize", "env_kwargs")


def _sb3():
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("training needs the 'rl' extra: pip install -c constraints.txt "
                          "-e '.[rl]'") from exc
    return sb3


#: the project's ``--help`` layout (tune imports it from here)
HelpFormatter = commandline.HelpFormatter


# ---------------------------------------------------------------------- hyperparameters


def default_hyperparams(algo: str, task: str) -> dict[str, Any]:
    """The shipped hyperparameters of ``algo`` on ``task`` (``agents/hyperparams.yml``)."""
    import yaml

    text = importlib.resources.files("agents").joinpath("hyperparams.yml").read_text()
    table = yaml.safe_load(text)
    if algo not in table:
        raise ValueError(f"algo must be one of {sorted(table)}, got {algo!r}")
    return dict(table[algo].get(task, {}))


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``["lr=1e-4", "policy_kwargs={net_arch: [64, 64]}"]`` -> a dict (values as YAML)."""
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--hyperparams entries must be key=value, got {item!r}")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise ValueError(f"--hyperparams {key}: cannot read {value!r} ({exc})") from None
        if isinstance(parsed, str):  # YAML 1.1 reads 1e-4 as a string
            try:
                parsed = float(parsed)
            except ValueError:
                pass
        out[key] = parsed
    return out


# ---------------------------------------------------------------------- environments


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


VEC_ENVS = ("auto", "batched", "dummy", "subproc")


def batchable(filter: str, env_kwargs: dict | None = None) -> bool:
    """Whether ``filter`` with these task kwargs runs in the natively batched env
    (:mod:`agents.vector_tasks`): EKF-SLAM with known association."""
    kw = env_kwargs or {}
    return task_batchable(filter, kw.get("filter_options"), kw.get("n_particles"))


def check_env_kwargs(task: str, filter: str, env_kwargs: dict) -> None:
    """Build one env of ``task`` with ``env_kwargs`` in this process (and close it): a bad
    keyword or value is a ``ValueError`` here, naming it, rather than a worker's failure."""
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"env_kwargs must be a dict, got {type(env_kwargs).__name__}")
    register_tasks()
    try:
        env = gym.make(task, filter=filter, **env_kwargs)
    except TypeError as exc:  # an unexpected keyword of the task's constructor
        # Gymnasium appends "was raised from the environment creator ..." per layer
        first = str(exc).split(" was raised from the environment creator")[0]
        raise ValueError(f"env_kwargs {env_kwargs}: {first}") from None
    env.close()


def make_vec(task: str, filter: str, n_envs: int, seed: int, env_kwargs: dict | None = None,
             vec_env: str = "auto"):
    """``n_envs`` envs seeded ``seed, seed + 1, ...``: ``batched`` (all envs stepped in one
    numpy call in this process, :mod:`agents.vector_tasks` through
    :mod:`agents.sb3_vec`; EKF-SLAM with known ids only), ``subproc`` (a worker process
    each) or ``dummy`` (in this process, one after another). ``auto``: batched where the
    filter allows, else subprocesses when ``n_envs > 1``. The episodes are the same
    whichever runs them."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {list(VEC_ENVS)}, got {vec_env!r}")
    can_batch = batchable(filter, env_kwargs)
    if vec_env == "batched" and not can_batch:
        raise ValueError(f"vec_env='batched' runs EKF-SLAM with known association; filter "
                         f"{filter!r} with env_kwargs {env_kwargs} needs 'subproc' or 'dummy'")
    if vec_env == "batched" or (vec_env == "auto" and can_batch):
        from gymnasium.vector import AutoresetMode

        from agents.sb3_vec import make_gymnasium_vec_env

        register_tasks()
        venv = gym.make_vec(task, num_envs=n_envs, vectorization_mode="vector_entry_point",
                            filter=filter, autoreset_mode=AutoresetMode.SAME_STEP,
                            **(env_kwargs or {}))
        venv.reset(seed=seed)  # as make_env_fn seeds each env (SB3 reseeds at learn)
        return make_gymnasium_vec_env(venv)
    fns = [make_env_fn(task, filter, seed + k, env_kwargs) for k in range(n_envs)]
    if vec_env == "subproc" or (vec_env == "auto" and n_envs > 1):
        return SubprocVecEnv(fns, start_method="fork" if sys.platform != "win32" else "spawn")
    return DummyVecEnv(fns)


def _slam_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class SLAMMetrics(BaseCallback):
        """Logs every finished episode's SLAM figures under ``slam/``: mapped landmarks,
        final position error [m] and pose NEES, path length [m] and each reward term."""

        def _on_training_start(self) -> None:
            n = self.training_env.num_envs
            self._terms = [dict() for _ in range(n)]
            self._path = np.zeros(n)
            self._prev = [None] * n

        def _on_step(self) -> bool:
            for i, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"],
                                                 strict=True)):
                for k, v in info.get("reward_terms", {}).items():
                    self._terms[i][k] = self._terms[i].get(k, 0.0) + float(v)
                xy = np.asarray(info["true_pose"][:2])
                if self._prev[i] is not None:
                    self._path[i] += float(np.hypot(*(xy - self._prev[i])))
                self._prev[i] = xy
                if done:
                    b = info["belief"]
                    rec = self.logger.record_mean
                    rec("slam/mapped", b.n_landmarks)
                    rec("slam/final_position_error",
                        float(position_error(b.pose_mean, info["true_pose"])))
                    nees = pose_nees(b.pose_mean, b.pose_cov, info["true_pose"])
                    if math.isfinite(nees):
                        rec("slam/final_nees", nees)
                    rec("slam/path_length", self._path[i])
                    for k, v in self._terms[i].items():
                        rec(f"slam/term_{k}", v)
                    self._terms[i], self._path[i], self._prev[i] = {}, 0.0, None
            return True

    return SLAMMetrics()


# ---------------------------------------------------------------------- provenance


def versions() -> dict[str, str]:
    """Versions of the packages a run depends on."""
    out = {"python": platform.python_version()}
    for dist in ("uhs-gym", "numpy", "scipy", "gymnasium", "stable-baselines3", "torch"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def git_commit() -> str | None:
    """The commit of the source tree (``None`` outside a git checkout); ``+dirty`` marks
    uncommitted changes."""
    root = Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=10,
                               check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("+dirty" if dirty else "")


# ---------------------------------------------------------------------- training


def train(algo: str = "ppo", task: str = "CarLikeSLAM-Explore-v0",
          timesteps: int | None = None, filter: str = "ekf", n_envs: int | None = None,
          seed: int = 0, out: str | Path = "runs/train", env_kwargs: dict | None = None,
          eval_freq: int = 10_000, eval_episodes: int = 5, algo_kwargs: dict | None = None,
          verbose: int = 0, threads: int | None = 1, normalize: bool | None = None,
          resume: str | Path | None = None, progress_bar: bool = False,
          use_defaults: bool = False, vec_env: str = "auto",
          overrides: dict | None = None):
    """Train and save; returns the SB3 model.

    ``algo_kwargs`` go to the SB3 algorithm, on top of the shipped hyperparameters of
    ``algo`` on ``task`` with ``use_defaults`` (the CLI's default); ``timesteps``, ``n_envs``,
    ``normalize`` and ``env_kwargs`` override theirs. ``resume``: continue from a saved
    model (and its ``vecnormalize.pkl``). ``threads``: torch and BLAS threads of the
    learner (``None``: the libraries' defaults); env workers always run one. ``vec_env``:
    see :func:`make_vec` (the same episodes either way). Everything is validated before
    ``out`` is created (one env is built in this process first, so a bad ``env_kwargs``
    is an error here, not a worker's broken pipe). ``overrides``: recorded in
    ``config.json`` (what a resumed training changed of its model's settings).
    """
    sb3 = _sb3()
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    if task not in TASKS:
        raise ValueError(f"task must be one of {sorted(TASKS)}, got {task!r}")
    import filters

    if filter not in filters.available():
        raise ValueError(f"filter must be one of {filters.available()}, got {filter!r}")
    out = commandline.output_dir("out", out)
    if resume is not None:
        resume = check_model(resume)
        if algo_kwargs:
            raise ValueError(f"algo_kwargs {sorted(algo_kwargs)} do not apply when resuming: "
                             f"the model {str(resume)!r} keeps its own hyperparameters")
        resumed = read_config(resume)  # a damaged config.json beside the model is an error
    hp = default_hyperparams(algo, task) if use_defaults and resume is None else {}
    hp.update(algo_kwargs or {})
    timesteps = int(timesteps if timesteps is not None else hp.get("n_timesteps", 100_000))
    n_envs = int(n_envs if n_envs is not None else hp.get("n_envs", 1))
    normalize = bool(normalize if normalize is not None else hp.get("normalize", False))
    env_kwargs = {**hp.get("env_kwargs", {}), **(env_kwargs or {})}
    kwargs = {k: v for k, v in hp.items() if k not in SPECIAL}
    if resume is not None:  # recorded only: the model brings its own
        kwargs = dict(resumed.get("algo_kwargs") or {})
    if timesteps < 1 or n_envs < 1:
        raise ValueError(f"timesteps and n_envs must be >= 1, got {timesteps}, {n_envs}")
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {list(VEC_ENVS)}, got {vec_env!r}")
    pin_threads(threads)
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    check_env_kwargs(task, filter, env_kwargs)  # here, not as a worker's broken pipe
    venv = make_vec(task, filter, n_envs, seed, env_kwargs, vec_env)
    eval_env = make_vec(task, filter, 1, seed + 10_000, env_kwargs)
    cls = sb3.PPO if algo == "ppo" else sb3.SAC
    try:
        if normalize:
            stats = None if resume is None else resume.parent / "vecnormalize.pkl"
            if stats is not None and stats.exists():
                venv = read_vecnormalize(stats, venv)
            else:
                venv = VecNormalize(venv, norm_obs=True, norm_reward=True)
            eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)
        tb = str(out / "tb") if importlib.util.find_spec("tensorboard") else None
        if resume is not None:
            model = load_policy_model(resume, algo, env=venv, tensorboard_log=tb)
        else:
            model = cls("MultiInputPolicy", venv, seed=seed, verbose=verbose,
                        tensorboard_log=tb, device="cpu", **kwargs)
    except (TypeError, ValueError, AssertionError) as exc:  # a bad hyperparameter or model
        venv.close()
        eval_env.close()
        what = f"the model {str(resume)!r}" if resume is not None else \
            f"{algo} with hyperparameters {algo_kwargs or {}}"
        raise ValueError(f"cannot build {what}: {exc or type(exc).__name__}") from None
    out.mkdir(parents=True, exist_ok=True)
    if normalize:
        eval_env.obs_rms = venv.obs_rms  # evaluate with the learner's statistics
    callbacks = [
        EvalCallback(eval_env, n_eval_episodes=eval_episodes,
                     eval_freq=max(eval_freq // n_envs, 1), log_path=str(out / "eval"),
                     best_model_save_path=str(out / "best"), deterministic=True),
        CheckpointCallback(save_freq=max(5 * eval_freq // n_envs, 1),
                           save_path=str(out / "checkpoints"), name_prefix="model"),
        _slam_callback(),
    ]
    commit = git_commit()  # the code that trains, not the tree at the end
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=callbacks, progress_bar=progress_bar,
                reset_num_timesteps=resume is None)
    wall = time.perf_counter() - t0
    model.save(out / "model.zip")
    if normalize:
        venv.save(str(out / "vecnormalize.pkl"))
    config = dict(algo=algo, task=task, timesteps=timesteps, filter=filter, n_envs=n_envs,
                  seed=seed, env_kwargs=env_kwargs, algo_kwargs=kwargs, normalize=normalize,
                  resume=None if resume is None else str(resume), threads=threads,
                  vec_env=vec_env, eval_freq=eval_freq, eval_episodes=eval_episodes,
                  overrides=dict(overrides or {}),
                  wall_seconds=wall, fps=timesteps / wall, versions=versions(),
                  git_commit=commit,
                  command=_command(algo, task, timesteps, filter, n_envs, seed, out,
                                   env_kwargs, kwargs, normalize, resume, vec_env, eval_freq,
                                   progress_bar))
    (out / "config.json").write_text(json.dumps(config, indent=2, default=str))
    venv.close()
    eval_env.close()
    return model


def _command(algo, task, timesteps, filter, n_envs, seed, out, env_kwargs, kwargs,
             normalize, resume, vec_env="auto", eval_freq=10_000, progress=False) -> str:
    """A command that reruns this training as written (resolved values, no defaults)."""
    args = ["python", "-m", "agents.train", "--algo", algo, "--task", task, "--timesteps",
            str(timesteps), "--filter", filter, "--n-envs", str(n_envs), "--seed", str(seed),
            "--eval-freq", str(eval_freq), "--out", str(out), "--env-kwargs",
            json.dumps(env_kwargs)]
    args += ["--no-defaults"] if resume is None else []
    args += ["--progress"] if progress else []
    if kwargs and resume is None:
        args += ["--hyperparams", *(f"{k}={json.dumps(v)}" for k, v in kwargs.items())]
    args += ["--normalize"] if normalize else []
    args += ["--resume", str(resume)] if resume is not None else []
    args += ["--vec-env", vec_env] if vec_env != "auto" else []
    return shlex.join(args)


#: what ``load_config`` was: the strict reader of ``config.json``
load_config = read_config


def build_parser(prog: str = "python -m agents.train") -> argparse.ArgumentParser:
    p = commandline.ArgumentParser(prog=prog, description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--algo", choices=ALGOS, default=None,
                   help="SB3 algorithm (default: ppo; with --resume, the model's)")
    p.add_argument("--task", default=None, choices=sorted(TASKS),
                   help="task id (default: CarLikeSLAM-Explore-v0; with --resume, the model's)")
    p.add_argument("--timesteps", type=int, default=None,
                   help="agent decisions to train (default: the hyperparameter file's)")
    p.add_argument("--filter", default=None,
                   help="filter name, filters.available() (default: ekf; with --resume, the "
                   "model's)")
    p.add_argument("--n-envs", type=int, default=None,
                   help="parallel envs, SubprocVecEnv if > 1 (default: the file's)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the model and the envs (default: 0; with --resume, the model's)")
    p.add_argument("--eval-freq", type=int, default=None,
                   help="steps between evaluations (default: 10000; with --resume, the model's)")
    p.add_argument("--out", default="runs/train", help="output folder")
    p.add_argument("--env-kwargs", default=None,
                   help="JSON dict of task keyword arguments (default: {}; with --resume, the "
                   "model's)")
    p.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE",
                   help="override hyperparameters (values read as YAML)")
    p.add_argument("--no-defaults", action="store_true",
                   help="ignore agents/hyperparams.yml (SB3's defaults plus --hyperparams)")
    p.add_argument("--normalize", action="store_true", default=None,
                   help="VecNormalize observations and rewards (default: the file's)")
    p.add_argument("--resume", default=None,
                   help="continue training this saved model on its own task, filter, env "
                   "kwargs and vec-env settings (its config.json); flags given override them")
    p.add_argument("--vec-env", choices=VEC_ENVS, default=None,
                   help="all envs in one batched numpy env (batched; EKF with known ids), "
                   "in worker processes (subproc) or one after another in the learner's "
                   "(dummy); auto (the default): batched where the filter allows, else "
                   "subproc when n_envs > 1")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.add_argument("--threads", type=int, default=1,
                   help="torch/BLAS threads of the learner (0: the libraries' defaults)")
    return commandline.add_debug(p)


#: settings a resumed training takes from its model's ``config.json`` unless given
RESUMED = ("algo", "task", "filter", "n_envs", "seed", "env_kwargs", "normalize", "vec_env",
           "eval_freq")
#: their defaults for a new training
DEFAULTS = {"algo": "ppo", "task": "CarLikeSLAM-Explore-v0", "filter": "ekf", "seed": 0,
            "eval_freq": 10_000, "env_kwargs": {}, "vec_env": "auto", "n_envs": None,
            "normalize": None}


def _settings(args: argparse.Namespace) -> tuple[dict, dict]:
    """The training's settings and, when resuming, which explicit flags override the
    model's own (``config.json`` beside it)."""
    given = {k: getattr(args, k) for k in RESUMED}
    if given["env_kwargs"] is not None:
        given["env_kwargs"] = commandline.json_object("--env-kwargs", given["env_kwargs"])
    if args.resume is None:
        return {k: DEFAULTS[k] if v is None else v for k, v in given.items()}, {}
    if args.hyperparams:
        raise ValueError("--hyperparams do not apply with --resume: the model keeps its own")
    cfg = read_config(check_model(args.resume))
    if cfg.get("normalize") is None:  # a model trained with VecNormalize has its statistics
        cfg["normalize"] = (Path(args.resume).parent / "vecnormalize.pkl").exists()
    settings, overrides = {}, {}
    for k, v in given.items():
        own = cfg.get(k)
        settings[k] = v if v is not None else (own if own is not None else DEFAULTS[k])
        if v is not None and own is not None and v != own:
            overrides[k] = {"model": own, "now": v}
    return settings, overrides


def _main(args: argparse.Namespace) -> int:
    settings, overrides = _settings(args)
    hp = parse_overrides(args.hyperparams)
    if args.timesteps is not None and args.timesteps < 1:
        raise ValueError(f"--timesteps must be >= 1, got {args.timesteps}")
    if args.threads < 0:
        raise ValueError(f"--threads must be >= 0, got {args.threads}")
    train(settings["algo"], settings["task"], args.timesteps, settings["filter"],
          settings["n_envs"], settings["seed"], args.out, settings["env_kwargs"],
          settings["eval_freq"], verbose=1, threads=args.threads or None, algo_kwargs=hp,
          normalize=settings["normalize"], resume=args.resume, progress_bar=args.progress,
          use_defaults=not args.no_defaults, vec_env=settings["vec_env"], overrides=overrides)
    if overrides:
        print(f"resumed {args.resume} with {sorted(overrides)} changed (config.json says so)")
    print(f"saved {Path(args.out) / 'model.zip'}")
    return 0


def main(argv: list[str] | None = None, prog: str = "python -m agents.train") -> int:
    return commandline.run(build_parser(prog), _main, argv)


if __name__ == "__main__":
    sys.exit(main())
