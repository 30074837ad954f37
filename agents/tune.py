"""Search hyperparameters of an algorithm on a task with Optuna, as RL Baselines3 Zoo does.

    python -m agents.tune --algo ppo --task CarLikeSLAM-Explore-v0 --trials 16 \\
        --timesteps 50000 --jobs 2 --out examples/results/tune_ppo_explore

Every trial trains from the shipped entry of ``agents/hyperparams.yml`` with the sampled
values on top (the same training seed for every trial, so trials differ by their
hyperparameters only), for ``--timesteps`` agent decisions (a fraction of a full
training's budget). Every ``timesteps / n_evaluations`` decisions the deterministic policy
drives ``--eval-episodes`` episodes of fixed tuning seeds (from ``--eval-seed``, disjoint
from the training seeds and from the final evaluation's seeds 10000-10029); the mean
return is reported to a median pruner, and the last evaluation is the trial's value (RL
Zoo's objective: the training reward, not the task's evaluation metric). Trials run in
``--jobs`` processes sharing one Optuna journal (``OUT/study.log``; rerun the command to
add trials to the same study). Writes ``OUT/trials.csv`` (every trial: state, value,
evaluations, parameters, seconds), ``OUT/best.yml`` (the best trial as a
``hyperparams.yml`` entry) and ``OUT/tune.json`` (the command, versions, CPU time).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing as mp
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.tasks import TASKS
from agents.threads import pin_threads
from agents.train import (
    ALGOS,
    SPECIAL,
    HelpFormatter,
    default_hyperparams,
    git_commit,
    make_vec,
    versions,
)
from uhs_gym import commandline

#: network sizes a trial may pick (policy_kwargs.net_arch)
NET_ARCH = {"small": [64, 64], "medium": [128, 128], "large": [256, 256]}


def sample_ppo(trial) -> dict[str, Any]:
    """PPO's search space: RL Zoo's, narrowed to the values that fit this budget."""
    n_steps = trial.suggest_categorical("n_steps", [256, 512, 1024, 2048])
    batch = trial.suggest_categorical("batch_size", [64, 128, 256])
    return dict(
        n_steps=n_steps, batch_size=min(batch, n_steps),
        learning_rate=trial.suggest_float("learning_rate", 5e-5, 2e-3, log=True),
        n_epochs=trial.suggest_categorical("n_epochs", [3, 5, 10]),
        gamma=trial.suggest_categorical("gamma", [0.98, 0.99, 0.995, 0.999]),
        gae_lambda=trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        clip_range=trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        ent_coef=trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
        policy_kwargs={"net_arch": NET_ARCH[trial.suggest_categorical(
            "net_arch", list(NET_ARCH))]},
    )


def sample_sac(trial) -> dict[str, Any]:
    """SAC's search space: RL Zoo's, narrowed to the values that fit this budget."""
    train_freq = trial.suggest_categorical("train_freq", [1, 4, 8])
    return dict(
        learning_rate=trial.suggest_float("learning_rate", 1e-4, 2e-3, log=True),
        batch_size=trial.suggest_categorical("batch_size", [128, 256, 512]),
        gamma=trial.suggest_categorical("gamma", [0.98, 0.99, 0.995, 0.999]),
        tau=trial.suggest_categorical("tau", [0.005, 0.01, 0.02]),
        train_freq=train_freq, gradient_steps=train_freq,
        learning_starts=trial.suggest_categorical("learning_starts", [500, 1000, 2000]),
        policy_kwargs={"net_arch": NET_ARCH[trial.suggest_categorical(
            "net_arch", list(NET_ARCH))]},
    )


SAMPLERS = {"ppo": sample_ppo, "sac": sample_sac}
#: SB3's defaults of the searched parameters the shipped file may leave out
SB3_DEFAULTS = {"ppo": {"clip_range": 0.2, "ent_coef": 0.0, "gae_lambda": 0.95, "n_epochs": 10,
                        "gamma": 0.99},
                "sac": {"tau": 0.005, "train_freq": 1, "learning_starts": 100, "gamma": 0.99}}


def shipped_params(algo: str, task: str) -> dict[str, Any]:
    """The shipped ``hyperparams.yml`` entry as values of the search's parameters (so the
    study scores it like any trial: the search has to beat it)."""
    hp = {**SB3_DEFAULTS[algo], **default_hyperparams(algo, task)}
    arch = hp.get("policy_kwargs", {}).get("net_arch", [64, 64])
    names = [k for k, v in NET_ARCH.items() if v == list(arch)]
    keys = (("n_steps", "batch_size", "learning_rate", "n_epochs", "gamma", "gae_lambda",
             "clip_range", "ent_coef") if algo == "ppo" else
            ("learning_rate", "batch_size", "gamma", "tau", "train_freq", "learning_starts"))
    out = {k: hp[k] for k in keys if k in hp}
    if algo == "ppo":
        out["ent_coef"] = max(float(out.get("ent_coef", 0.0)), 1e-8)  # the log range's floor
    if names:
        out["net_arch"] = names[0]
    return out


def _evaluate(model, eval_env, train_env, normalize: bool, seed: int, episodes: int) -> float:
    """Mean return of the deterministic policy over ``episodes`` episodes drawn from
    ``seed`` (the same episodes at every evaluation)."""
    from stable_baselines3.common.evaluation import evaluate_policy

    if normalize:
        eval_env.obs_rms = train_env.obs_rms
    eval_env.seed(seed)
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=episodes, deterministic=True)
    return float(mean)


def objective(trial, algo: str, task: str, timesteps: int, seed: int, eval_seed: int,
              eval_episodes: int, n_evaluations: int, filter: str) -> float:
    """Train one sampled configuration; the last evaluation's mean return."""
    import optuna
    import stable_baselines3 as sb3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    hp = default_hyperparams(algo, task)
    sampled = SAMPLERS[algo](trial)
    trial.set_user_attr("hyperparams", json.dumps(sampled))
    n_envs, normalize = int(hp.get("n_envs", 1)), bool(hp.get("normalize", False))
    env_kwargs = dict(hp.get("env_kwargs", {}))
    kwargs = {**{k: v for k, v in hp.items() if k not in SPECIAL}, **sampled}
    # in-process envs: a trial is one process on one core
    venv = make_vec(task, filter, n_envs, seed, env_kwargs, vec_env="dummy")
    eval_env = make_vec(task, filter, 1, eval_seed, env_kwargs, vec_env="dummy")
    if normalize:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True)
        eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)
    cls = sb3.PPO if algo == "ppo" else sb3.SAC
    model = cls("MultiInputPolicy", venv, seed=seed, device="cpu", verbose=0, **kwargs)
    every = max(timesteps // n_evaluations, 1)
    values: list[float] = []
    prunable = not trial.user_attrs.get("shipped", False)  # the baseline runs in full

    class Report(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= every * (len(values) + 1):
                values.append(_evaluate(self.model, eval_env, venv, normalize, eval_seed,
                                        eval_episodes))
                trial.report(values[-1], len(values))
                trial.set_user_attr("evaluations", values)
                if prunable and trial.should_prune():
                    return False
            return True

    try:
        model.learn(total_timesteps=timesteps, callback=Report())
        if prunable and trial.should_prune() and len(values) < n_evaluations:
            raise optuna.TrialPruned()
        if not values:
            values.append(_evaluate(model, eval_env, venv, normalize, eval_seed,
                                    eval_episodes))
    finally:
        venv.close()
        eval_env.close()
    if not math.isfinite(values[-1]):
        raise optuna.TrialPruned()
    return values[-1]


def _storage(out: Path):
    import optuna
    from optuna.storages.journal import JournalFileBackend

    return optuna.storages.JournalStorage(JournalFileBackend(str(out / "study.log")))


def _worker(study_name: str, out: str, n_trials: int, worker: int, args: dict) -> None:
    import optuna

    pin_threads(1)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(
        study_name=study_name, storage=_storage(Path(out)),
        sampler=optuna.samplers.TPESampler(seed=args["seed"] * 1000 + worker,
                                           n_startup_trials=args["startup"]),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=args["startup"],
                                           n_warmup_steps=1))

    def obj(trial):
        return objective(trial, args["algo"], args["task"], args["timesteps"], args["seed"],
                         args["eval_seed"], args["eval_episodes"], args["n_evaluations"],
                         args["filter"])

    study.optimize(obj, n_trials=n_trials, catch=(ValueError, RuntimeError))


def tune(algo: str, task: str, trials: int, timesteps: int, out: str | Path,
         jobs: int = 1, seed: int = 0, eval_seed: int = 20_000, eval_episodes: int = 10,
         n_evaluations: int = 4, startup: int = 4, filter: str = "ekf",
         command: str | None = None, confirm: int = 0, confirm_seeds: int = 2) -> dict:
    """Run (or continue) the study by ``trials`` trials and write its tables; with
    ``confirm``, retrain the ``confirm`` best trials and the shipped values with
    ``confirm_seeds`` more training seeds and pick by the mean over all seeds (one
    training seed's return is noisy: the search's pick may be luck). Returns
    ``tune.json``'s dict."""
    import optuna

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    if task not in TASKS:
        raise ValueError(f"task must be one of {sorted(TASKS)}, got {task!r}")
    for name, v, low in (("trials", trials, 0), ("timesteps", timesteps, 1), ("jobs", jobs, 1),
                         ("eval_episodes", eval_episodes, 1), ("confirm", confirm, 0),
                         ("confirm_seeds", confirm_seeds, 1),
                         ("n_evaluations", n_evaluations, 1), ("startup", startup, 0)):
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
    import filters

    if filter not in filters.available():
        raise ValueError(f"filter must be one of {filters.available()}, got {filter!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    name = f"{algo}-{task}"
    study = optuna.create_study(study_name=name, storage=_storage(out), direction="maximize",
                                load_if_exists=True)
    args = dict(algo=algo, task=task, timesteps=timesteps, seed=seed, eval_seed=eval_seed,
                eval_episodes=eval_episodes, n_evaluations=n_evaluations, startup=startup,
                filter=filter)
    scored = {k: v for k, v in args.items() if k != "startup"}  # what a trial's value means
    known = study.user_attrs.get("settings")
    if known is None:
        study.set_user_attr("settings", scored)
    elif known != scored:
        raise ValueError(f"{out} holds a study scored with {known}; these arguments give "
                         f"{scored} (use another --out)")
    if not any(t.user_attrs.get("shipped") for t in study.trials):  # score the shipped values
        study.enqueue_trial(shipped_params(algo, task), user_attrs={"shipped": True})
    shares = [trials // jobs + (k < trials % jobs) for k in range(jobs)]
    t0, commit = time.perf_counter(), git_commit()  # the code that runs, not the end's
    if trials == 0:
        pass
    elif jobs == 1:
        _worker(name, str(out), trials, 0, args)
    else:
        ctx = mp.get_context("spawn")  # fresh interpreters: no inherited thread pools
        procs = [ctx.Process(target=_worker, args=(name, str(out), n, k, args))
                 for k, n in enumerate(shares) if n]
        for p in procs:
            p.start()
        for p in procs:
            p.join()
    study = optuna.load_study(study_name=name, storage=_storage(out))
    summary = write_tables(study, out, algo, task)
    if confirm:
        summary["confirmed"] = confirm_best(study, out, algo, task, confirm, confirm_seeds,
                                            jobs, args)
    log = out / "tune.json"
    runs = json.loads(log.read_text()).get("invocations", []) if log.exists() else []
    runs.append(dict(command=command, trials=trials, confirm=confirm,
                     confirm_seeds=confirm_seeds, jobs=jobs,
                     wall_seconds=time.perf_counter() - t0, git_commit=commit))
    summary.update(settings=scored, invocations=runs, versions=versions())
    log.write_text(json.dumps(summary, indent=2, default=str))
    return summary


def write_tables(study, out: Path, algo: str, task: str) -> dict:
    """``trials.csv`` and ``best.yml`` of a study; the best trial's summary."""
    import optuna
    import yaml

    rows = []
    for t in study.trials:
        rows.append(dict(number=t.number, state=t.state.name,
                         shipped=bool(t.user_attrs.get("shipped", False)),
                         value="" if t.value is None else f"{t.value:.3f}",
                         evaluations=" ".join(f"{v:.2f}" for v in
                                              t.user_attrs.get("evaluations", [])),
                         seconds=("" if t.duration is None
                                  else f"{t.duration.total_seconds():.0f}"),
                         hyperparams=t.user_attrs.get("hyperparams", "")))
    with open(out / "trials.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["number"])
        w.writeheader()
        w.writerows(rows)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    states = {s: sum(t.state.name == s for t in study.trials)
              for s in ("COMPLETE", "PRUNED", "FAIL")}
    # one core per trial: the trials' wall time is the study's CPU time
    states["trial_seconds"] = round(sum(t.duration.total_seconds() for t in study.trials
                                        if t.duration is not None))
    if not done:
        return dict(best=None, states=states)
    best = max(done, key=lambda t: t.value)
    entry = {**default_hyperparams(algo, task), **json.loads(best.user_attrs["hyperparams"])}
    (out / "best.yml").write_text(yaml.safe_dump({algo: {task: entry}}, sort_keys=False))
    values = np.array([t.value for t in done])
    return dict(best=dict(number=best.number, value=best.value,
                          hyperparams=json.loads(best.user_attrs["hyperparams"])),
                states=states, completed_values=dict(
                    min=float(values.min()), median=float(np.median(values)),
                    max=float(values.max())))


def _confirm_one(job: tuple) -> float:
    """One confirmation training (a worker process): the last evaluation's mean return."""
    import optuna

    params, seed, a = job
    pin_threads(1)
    return objective(optuna.trial.FixedTrial(params), a["algo"], a["task"], a["timesteps"],
                     seed, a["eval_seed"], a["eval_episodes"], a["n_evaluations"], a["filter"])


def confirm_best(study, out: Path, algo: str, task: str, k: int, seeds: int, jobs: int,
                 args: dict) -> dict:
    """Retrain the ``k`` best completed trials and the shipped one with the training
    seeds ``seed + 1 .. seed + seeds``; write ``confirm.csv`` and ``best.yml`` (the
    highest mean over all seeds). Returns the pick and every candidate's scores."""
    import optuna
    import yaml

    complete = optuna.trial.TrialState.COMPLETE
    done = sorted((t for t in study.trials if t.state == complete),
                  key=lambda t: t.value, reverse=True)
    # the shipped values are always a candidate, pruned or not (then seed 0 is rerun too)
    cands = done[:k] + [t for t in study.trials if t.user_attrs.get("shipped")
                        and t not in done[:k]]
    if not cands:
        return {}
    seed_list = [args["seed"] + s for s in range(seeds + 1)]
    cached = study.user_attrs  # confirmation values of earlier calls: "confirm:N:SEED"
    todo = [(t, sd) for t in cands for sd in seed_list
            if not (sd == args["seed"] and t.state == complete)
            and f"confirm:{t.number}:{sd}" not in cached]
    jobs_list = [(t.params, sd, args) for t, sd in todo]
    if jobs == 1 or len(jobs_list) <= 1:
        values = [_confirm_one(j) for j in jobs_list]
    else:
        with mp.get_context("spawn").Pool(min(jobs, len(jobs_list))) as pool:
            values = pool.map(_confirm_one, jobs_list, chunksize=1)
    for (t, sd), v in zip(todo, values, strict=True):
        study.set_user_attr(f"confirm:{t.number}:{sd}", v)
    cached = study.user_attrs
    rows = []
    for t in cands:
        v = [t.value if sd == args["seed"] and t.state == complete
             else cached[f"confirm:{t.number}:{sd}"] for sd in seed_list]
        rows.append(dict(number=t.number, shipped=bool(t.user_attrs.get("shipped", False)),
                         values=" ".join(f"{x:.2f}" for x in v), mean=float(np.mean(v)),
                         sd=float(np.std(v, ddof=1)), hyperparams=t.user_attrs["hyperparams"]))
    with open(out / "confirm.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    pick = max(rows, key=lambda r: r["mean"])
    entry = {**default_hyperparams(algo, task), **json.loads(pick["hyperparams"])}
    (out / "best.yml").write_text(yaml.safe_dump({algo: {task: entry}}, sort_keys=False))
    return dict(pick=pick["number"], seeds=seed_list, candidates=rows)


def build_parser(prog: str = "python -m agents.tune") -> argparse.ArgumentParser:
    p = commandline.ArgumentParser(prog=prog, description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--algo", choices=ALGOS, default="ppo", help="SB3 algorithm")
    p.add_argument("--task", default="CarLikeSLAM-Explore-v0", choices=sorted(TASKS),
                   help="task id")
    p.add_argument("--trials", type=int, default=16,
                   help="trials to add to the study (0: only --confirm)")
    p.add_argument("--timesteps", type=int, default=50_000, help="agent decisions per trial")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (one core each)")
    p.add_argument("--seed", type=int, default=0, help="training seed of every trial")
    p.add_argument("--eval-seed", type=int, default=20_000, help="first tuning episode seed")
    p.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation")
    p.add_argument("--n-evaluations", type=int, default=4, help="evaluations per trial")
    p.add_argument("--startup", type=int, default=4,
                   help="random trials before TPE, and trials before pruning")
    p.add_argument("--confirm", type=int, default=0,
                   help="retrain this many best trials (and the shipped values) with more "
                   "seeds and pick by the mean")
    p.add_argument("--confirm-seeds", type=int, default=2,
                   help="extra training seeds per confirmed trial")
    p.add_argument("--filter", default="ekf", help="filter name (filters.available())")
    p.add_argument("--out", default="runs/tune", help="output folder (the study lives here)")
    return p


def _main(args: argparse.Namespace, command: str) -> int:
    try:
        import optuna  # noqa: F401
    except ImportError:
        raise ImportError("tuning needs the 'tune' extra: pip install -c constraints.txt -e "
                          "'.[tune]'") from None
    commandline.output_dir("--out", args.out)
    s = tune(args.algo, args.task, args.trials, args.timesteps, args.out, args.jobs,
             args.seed, args.eval_seed, args.eval_episodes, args.n_evaluations,
             args.startup, args.filter, command=command, confirm=args.confirm,
             confirm_seeds=args.confirm_seeds)
    print(json.dumps({k: s[k] for k in ("best", "states", "confirmed") if k in s}, indent=2,
                     default=str))
    print(f"wrote {Path(args.out) / 'best.yml'}")
    return 0


def main(argv: list[str] | None = None, prog: str = "python -m agents.tune") -> int:
    command = shlex.join(["python", "-m", "agents.tune", *(argv if argv is not None
                                                           else sys.argv[1:])])
    return commandline.run(commandline.add_debug(build_parser(prog)),
                           lambda args: _main(args, command), argv)


if __name__ == "__main__":
    sys.exit(main())
