"""The reinforcement-learning benchmarks of ``python -m uhs_lab bench``: the full stack
(env, EKF belief, reward) one env at a time, the natively batched vector envs and PPO's
training rate by thread setting, each printed next to its target."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents  # noqa: F401  (registers the tasks)
from agents.train import make_vec

#: the BLAS/OpenMP thread variables the benchmarks pin (and a training run leaves unset)
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _at_least(value: float, target: float, unit: str) -> str:
    return f"  [target >= {target:g} {unit}: {'met' if value >= target else 'NOT met'}]"


def decisions_per_second(env, actions: np.ndarray, repeats: int) -> tuple[float, float]:
    """Best of ``repeats``: ``(decisions/s, control steps/s)`` over ``actions``."""
    best = (0.0, 0.0)
    for rep in range(repeats):
        env.reset(seed=rep)
        held = 0
        t0 = time.perf_counter()
        for a in actions:
            _, _, term, trunc, info = env.step(a)
            held += info.get("held_steps", 1)
            if term or trunc:
                env.reset()
        wall = time.perf_counter() - t0
        if len(actions) / wall > best[0]:
            best = (len(actions) / wall, held / wall)
    return best


def bench_rl(steps: int, repeats: int) -> None:
    """Full stack (env + EKF belief + reward) on Explore-v0 (random field, 100 landmarks):
    decisions/s and simulated seconds per wall second at the control rate and at one
    decision per scan; SB3's SubprocVecEnv with 2 workers; raw CarLikeSLAM-v0 against
    Pendulum-v1 in the same process."""
    rng = np.random.default_rng(0)
    actions = bench_actions(rng, steps)
    for period in (1, 8):
        env = gym.make("CarLikeSLAM-Explore-v0", filter="ekf", max_steps=10**7,
                       decision_period=period)
        dps, cps = decisions_per_second(env, actions[: max(steps // period, 1)], repeats)
        sim = cps * env.unwrapped.dt
        target = "  (target at one per scan: >= 1000 decisions/s, >= 200 sim s/s)" \
            if period == 8 else ""
        print(f"rl  Explore-v0 + EKF belief + reward, decision every {period} step(s): "
              f"{dps:>7,.0f} decisions/s, {sim:6.0f} simulated s per wall s{target}",
              flush=True)
    venv = make_vec("CarLikeSLAM-Explore-v0", "ekf", 2, seed=0,
                    env_kwargs={"max_steps": 10**7}, vec_env="subproc")
    venv.reset()
    batch = np.tile(actions[:, None, :], (1, 2, 1))
    t0 = time.perf_counter()
    for k in range(steps // 2):
        venv.step(batch[k])
    rate = 2 * (steps // 2) / (time.perf_counter() - t0)
    venv.close()
    print(f"rl  Explore-v0 + EKF belief + reward, 2 subprocesses {rate:>9,.0f} steps/s "
          "(total over both workers)", flush=True)
    raw = decisions_per_second(gym.make("CarLikeSLAM-v0", scenario="random"), actions,
                                repeats)[0]
    pend = gym.make("Pendulum-v1")
    pend_rate = decisions_per_second(pend, actions[:, :1] * 2.0, repeats)[0]
    print(f"rl  raw CarLikeSLAM-v0 {raw:>9,.0f} steps/s, Pendulum-v1 {pend_rate:>9,.0f} "
          f"steps/s: ratio {raw / pend_rate:.2f} (target >= 0.7)", flush=True)
    bench_vector(max(steps // 20, 50), repeats, pend_rate)
    bench_training_threads(2048)


#: targets of the batched vector env (issue #45): raw B = 256 against Pendulum-v1's single
#: env, and the full stack (EKF belief, one decision per scan) at B = 64 on one core
VECTOR_RAW_TARGET = 20.0
VECTOR_STACK_TARGET = 5000.0


def bench_vector(steps: int, repeats: int, pendulum: float | None = None) -> None:
    """The natively batched envs (``gym.make_vec``'s default): raw ``CarLikeSLAM-v0`` at
    B = 256 (aggregate steps/s, against Pendulum-v1's single env measured here) and
    Explore-v0 with the batched EKF belief and reward at one decision per scan, B = 16
    and 64 (aggregate decisions/s, against the single env in the same run); the actions
    are :func:`bench_rl`'s (slow, random steering), next to the targets."""
    rng = np.random.default_rng(0)
    if pendulum is None:
        pendulum = decisions_per_second(gym.make("Pendulum-v1"),
                                         rng.uniform(-2, 2, (20 * steps, 1)), repeats)[0]
    raw_kwargs = dict(scenario="random", randomize_field=True, collision_radius=0.25,
                      max_steps=1600)
    single = {"CarLikeSLAM-v0": decisions_per_second(
        gym.make("CarLikeSLAM-v0", **raw_kwargs), bench_actions(rng, 20 * steps), repeats)[0],
              "CarLikeSLAM-Explore-v0": decisions_per_second(
        gym.make("CarLikeSLAM-Explore-v0"), bench_actions(rng, steps), repeats)[0]}
    for env_id, b, kwargs, n in (("CarLikeSLAM-v0", 256, raw_kwargs, 4 * steps),
                                 ("CarLikeSLAM-Explore-v0", 16, {}, steps),
                                 ("CarLikeSLAM-Explore-v0", 64, {}, steps)):
        venv = gym.make_vec(env_id, num_envs=b, **kwargs)
        acts = bench_actions(rng, 16 * b).reshape(16, b, 2)
        best = 0.0
        for rep in range(repeats):
            venv.reset(seed=rep)
            t0 = time.perf_counter()
            for k in range(n):
                venv.step(acts[k % 16])
            best = max(best, n * b / (time.perf_counter() - t0))
        venv.close()
        if env_id == "CarLikeSLAM-v0":
            ratio = best / pendulum
            print(f"vec raw CarLikeSLAM-v0, B={b}: {best:>10,.0f} steps/s in aggregate "
                  f"({best / single[env_id]:.1f}x its single env) = {ratio:.1f}x "
                  f"Pendulum-v1's single env ({pendulum:,.0f} steps/s)"
                  f"{_at_least(ratio, VECTOR_RAW_TARGET, 'x')}", flush=True)
        else:
            note = _at_least(best, VECTOR_STACK_TARGET, "decisions/s") if b == 64 else ""
            print(f"vec Explore-v0 + batched EKF belief + reward, one decision per scan, "
                  f"B={b}: {best:>8,.0f} decisions/s in aggregate "
                  f"({best / single[env_id]:.1f}x the single env's "
                  f"{single[env_id]:,.0f}){note}", flush=True)


def bench_actions(rng: np.random.Generator, n: int) -> np.ndarray:
    """The benchmarks' actions ``(n, 2)``: slow (speed action -0.2, which keeps the car
    inside the arena), random steering."""
    a = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    a[:, 0] = -0.2
    return a


def bench_training_threads(timesteps: int) -> None:
    """PPO training fps (the shipped Explore hyperparameters, one decision per scan) with
    one torch/BLAS thread against the libraries' defaults (``--threads 0``), with 1 env and
    with 2 SubprocVecEnv workers beside the learner; each run in a fresh process (thread
    settings are per process), the learning time from its ``config.json``."""
    for n_envs in (1, 2):
        fps = {}
        for threads in ("1", "0"):
            with tempfile.TemporaryDirectory() as out:
                env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
                subprocess.run([sys.executable, "-m", "agents.train", "--timesteps",
                                str(timesteps), "--n-envs", str(n_envs), "--threads", threads,
                                "--vec-env", "subproc" if n_envs > 1 else "dummy",
                                "--eval-freq", str(10**9), "--out", out], env=env, check=True,
                               capture_output=True, timeout=1800)
                fps[threads] = json.loads((Path(out) / "config.json").read_text())["fps"]
        print(f"rl  PPO training, {n_envs} env(s): {fps['1']:6.0f} fps with 1 thread, "
              f"{fps['0']:6.0f} fps with the default threads (target: 1 thread no slower)",
              flush=True)
