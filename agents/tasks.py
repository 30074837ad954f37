"""Registered active-SLAM tasks (``CarLikeSLAM-Explore-v0``, ``CarLikeSLAM-LoopClose-v0``,
``CarLikeSLAM-ActiveSLAM-v0``).

Each draws a new ``random`` landmark field from the reset seed every episode and runs a
filter (``filter="ekf"`` by default: the fastest) in :class:`filters.SLAMBelief`;
Explore and LoopClose reward with :class:`agents.rewards.ActiveSLAMReward`, ActiveSLAM
with :class:`agents.rewards.UncertaintyReward`. ``import agents`` registers them
(or name the module in the id: ``gym.make("agents:CarLikeSLAM-Explore-v0")``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import uhs_gym  # noqa: F401  (registers CarLikeSLAM-v0)
from agents.rewards import ActiveSLAMReward, UncertaintyReward, check_weights
from filters import SLAMBelief, merge_options


def explore_world(n_landmarks: int, max_steps: int, **env_kwargs) -> dict:
    """``CarLikeSLAM-v0``'s arguments for Explore and LoopClose: a new ``random`` field of
    ``n_landmarks`` every reset, ``max_steps`` control steps, ``env_kwargs`` on top."""
    env_kwargs.setdefault("randomize_field", True)
    # a 0.5 m car-sized radius hits a tree every ~60 m in this dense field
    env_kwargs.setdefault("collision_radius", 0.25)
    return dict(scenario="random", max_steps=max_steps,
                scenario_kwargs={"n_landmarks": n_landmarks}, **env_kwargs)


def make_explore(filter: str = "ekf", n_landmarks: int = 100, max_steps: int = 1600,
                 k_nearest: int = 8, flatten: bool = False, n_particles: int | None = None,
                 reward_kwargs: dict | None = None, filter_options: dict | None = None,
                 decision_period: int | None = None, **env_kwargs):
    """Explore: map as much of a random field as possible in ``max_steps`` steps while
    keeping the pose uncertainty bounded (the potential-based information term pays for
    both). ``filter`` is a name of :func:`filters.available`, built for the env with
    ``filter_options`` (and ``n_particles``); ``decision_period`` control steps per
    decision (default: one decision per laser scan, ``steps_per_scan`` = 8; 1 is the
    control rate);
    ``env_kwargs`` go to ``CarLikeSLAM-v0`` (``max_steps`` counts control steps)."""
    options = merge_options(filter_options, n_particles=n_particles)
    env = gym.make("CarLikeSLAM-v0", **explore_world(n_landmarks, max_steps, **env_kwargs))
    if decision_period is None:
        decision_period = env.unwrapped.steps_per_scan
    # info_joint_cov=False: SubprocVecEnv pickles info every step
    env = SLAMBelief(env, filter, filter_options=options, k_nearest=k_nearest,
                     flatten=flatten, info_joint_cov=False, decision_period=decision_period)
    return ActiveSLAMReward(env, **(reward_kwargs or {}))


class ReturnBonus(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """At the end of the episode: ``-w_return * distance(true pose, start)`` and
    ``-w_final * 1/2 log det(final position covariance)`` (logged in ``reward_terms``)."""

    def __init__(self, env: gym.Env, w_return: float = 1.0, w_final: float = 1.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, w_return=w_return, w_final=w_final)
        gym.Wrapper.__init__(self, env)
        check_weights(w_return=w_return, w_final=w_final)
        self.w_return, self.w_final = float(w_return), float(w_final)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._start = info["true_pose"][:2].copy()
        return obs, info

    def step(self, action):
        obs, r, terminated, truncated, info = self.env.step(action)
        terms = dict(info.get("reward_terms", {}))
        terms["return"] = terms["final_uncertainty"] = 0.0
        if terminated or truncated:
            dist = float(np.hypot(*(info["true_pose"][:2] - self._start)))
            sign, logdet = np.linalg.slogdet(info["belief"].pose_cov[:2, :2])
            terms["return"] = -self.w_return * dist
            terms["final_uncertainty"] = -self.w_final * 0.5 * (logdet if sign > 0 else -50.0)
            r += terms["return"] + terms["final_uncertainty"]
        info = dict(info)
        info["reward_terms"] = terms
        return obs, r, terminated, truncated, info


def make_loop_close(filter: str = "ekf", n_landmarks: int = 100, max_steps: int = 2400,
                    k_nearest: int = 8, flatten: bool = False, n_particles: int | None = None,
                    reward_kwargs: dict | None = None, w_return: float = 1.0,
                    w_final: float = 1.0, filter_options: dict | None = None,
                    decision_period: int | None = None, **env_kwargs):
    """LoopClose: explore, then come back to the start and reduce the final pose
    uncertainty (an end-of-episode bonus on top of the Explore reward)."""
    env = make_explore(filter=filter, n_landmarks=n_landmarks, max_steps=max_steps,
                       k_nearest=k_nearest, flatten=flatten, n_particles=n_particles,
                       reward_kwargs=reward_kwargs, filter_options=filter_options,
                       decision_period=decision_period, **env_kwargs)
    return ReturnBonus(env, w_return=w_return, w_final=w_final)


#: the ActiveSLAM task's world: 60 landmarks in a 80 x 80 m square inside a 120 x 120 m
#: arena, an 8 m laser, 240 s; collisions are off (the landmarks are point features)
ACTIVE_SLAM_WORLD = dict(scenario="random", randomize_field=True, sensor_range=8.0,
                         collision_radius=0.0, arena=(-60.0, 60.0, -60.0, 60.0))


def active_slam_world(n_landmarks: int, max_steps: int, **env_kwargs) -> dict:
    """``CarLikeSLAM-v0``'s arguments for ActiveSLAM: :data:`ACTIVE_SLAM_WORLD` with
    ``n_landmarks`` in the 80 x 80 m square, ``env_kwargs`` on top."""
    return dict(max_steps=max_steps,
                scenario_kwargs={"n_landmarks": n_landmarks, "half_size": 40.0},
                **{**ACTIVE_SLAM_WORLD, **env_kwargs})


def make_active_slam(filter: str = "ekf", n_landmarks: int = 60, max_steps: int = 9600,
                     k_nearest: int = 8, flatten: bool = False, n_particles: int | None = None,
                     reward_kwargs: dict | None = None, filter_options: dict | None = None,
                     decision_period: int | None = None, **env_kwargs):
    """ActiveSLAM: map a sparse field *accurately* — with an 8 m laser among 60
    landmarks an explorer that never returns drifts (its map's error grows with the path),
    and re-observing well-known landmarks (loop closure) is what corrects it. The
    reward is :class:`agents.rewards.UncertaintyReward`; the primary metric, fixed
    before any training, is ``accurately_mapped`` (true landmarks whose estimate lies
    within 0.5 m of them at the end, :func:`uhs_gym.metrics.map_metrics`).
    ``env_kwargs`` override :data:`ACTIVE_SLAM_WORLD` and go to ``CarLikeSLAM-v0``."""
    options = merge_options(filter_options, n_particles=n_particles)
    env = gym.make("CarLikeSLAM-v0", **active_slam_world(n_landmarks, max_steps, **env_kwargs))
    if decision_period is None:
        decision_period = env.unwrapped.steps_per_scan
    env = SLAMBelief(env, filter, filter_options=options, k_nearest=k_nearest,
                     flatten=flatten, info_joint_cov=False, decision_period=decision_period)
    return UncertaintyReward(env, **(reward_kwargs or {}))


TASKS = {"CarLikeSLAM-Explore-v0": "agents.tasks:make_explore",
         "CarLikeSLAM-LoopClose-v0": "agents.tasks:make_loop_close",
         "CarLikeSLAM-ActiveSLAM-v0": "agents.tasks:make_active_slam"}


#: natively batched versions (``gym.make_vec``'s default for these ids)
VECTOR_TASKS = {"CarLikeSLAM-Explore-v0": "agents.vector_tasks:make_explore_vector",
                "CarLikeSLAM-LoopClose-v0": "agents.vector_tasks:make_loop_close_vector",
                "CarLikeSLAM-ActiveSLAM-v0": "agents.vector_tasks:make_active_slam_vector"}


def register_tasks() -> None:
    """Register the task ids with Gymnasium (idempotent)."""
    for env_id, entry_point in TASKS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, disable_env_checker=True,
                         vector_entry_point=VECTOR_TASKS[env_id])
