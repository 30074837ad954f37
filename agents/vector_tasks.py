"""The active-SLAM tasks natively batched: their ``vector_entry_point``.

``gym.make_vec("CarLikeSLAM-Explore-v0", num_envs=B)`` builds
:class:`~filters.vector_belief.SLAMBeliefVectorEnv` (worlds and EKFs batched) with
:class:`ActiveSLAMVectorReward` — the same episodes, rewards and reward terms as B
``gym.make("CarLikeSLAM-Explore-v0")`` envs under ``vectorization_mode="sync"``. A
filter that is not batched (anything but ``"ekf"`` with known ids) gets a
``SyncVectorEnv`` of the single task envs instead, so ``make_vec`` works for every
filter.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from agents.rewards import (
    UncertaintyReward,
    active_slam_weights,
    check_weights,
    position_uncertainty,
    uncertainty_weights,
)
from agents.tasks import (
    active_slam_world,
    explore_world,
    make_active_slam,
    make_explore,
    make_loop_close,
)
from filters.vector_belief import SLAMBeliefVectorEnv, VectorReward
from uhs_gym.envs.carlike_slam_vector import check_autoreset_mode

#: the order :class:`~agents.rewards.ActiveSLAMReward` sums its terms in
TERMS = ("info", "discovery", "loop", "control", "exit", "collision")


def _half_logdet(covs: np.ndarray) -> np.ndarray:
    sign, logdet = np.linalg.slogdet(covs)
    return 0.5 * np.where(sign > 0, logdet, -50.0)


class ActiveSLAMVectorReward:
    """:class:`agents.rewards.ActiveSLAMReward` over a batch: the same terms, weights
    and potential, computed with array operations (the arguments are checked by
    building one ``ActiveSLAMReward``'s settings). With ``w_return`` / ``w_final`` it
    adds LoopClose's end-of-episode terms (:class:`agents.tasks.ReturnBonus`)."""

    def __init__(self, w_info: float = 1.0, w_discovery: float = 1.0, w_loop: float = 1.0,
                 w_control: float = 0.01, w_exit: float = 10.0, w_collision: float = 10.0,
                 loop_time: float = 20.0, expected_landmarks: int | None = None,
                 prior_std: float = 10.0, w_return: float | None = None,
                 w_final: float | None = None) -> None:
        self.w = active_slam_weights(w_info, w_discovery, w_loop, w_control, w_exit,
                                     w_collision, loop_time, expected_landmarks, prior_std)
        check_weights(w_return=w_return, w_final=w_final)
        self.loop_time = float(loop_time)
        self.expected_landmarks = expected_landmarks
        self.prior_entropy = 0.5 * math.log((prior_std**2) ** 2)
        self.return_bonus = w_return is not None or w_final is not None
        self.w_return = float(w_return or 0.0)
        self.w_final = float(w_final or 0.0)
        self._b = 0

    def _setup(self, env: SLAMBeliefVectorEnv) -> None:
        b, c = env.num_envs, env.filter.capacity
        self._b = b
        self._phi = np.zeros(b)
        self._mapped = np.zeros(b, np.int64)
        self._last_obs = np.full((b, c), np.nan)
        self._closed = np.zeros((b, c), bool)
        self._updates = np.zeros(b, np.int64)
        self.episode_terms = {k: np.zeros(b) for k in TERMS}

    def potential(self, env: SLAMBeliefVectorEnv) -> np.ndarray:
        """``Phi(b)`` of every env [nats] (:meth:`ActiveSLAMReward.potential`)."""
        f = env.filter
        expected = (np.full(env.num_envs, self.expected_landmarks)
                    if self.expected_landmarks is not None else env.worlds.n_landmarks)
        m = f.n_landmarks
        phi = _half_logdet(f.P[:, :3, :3])
        _, covs, _ = f.landmarks()
        have = np.arange(covs.shape[1]) < m[:, None]
        lm = np.zeros(have.shape)
        if have.any():
            lm[have] = _half_logdet(covs[have])
        # the single env adds the landmarks' sum only when it maps any
        phi = phi + np.where(m > 0, lm.sum(axis=1), 0.0)
        return phi + np.maximum(expected - m, 0) * self.prior_entropy

    def reset(self, env: SLAMBeliefVectorEnv, rows: np.ndarray) -> None:
        if self._b != env.num_envs:
            self._setup(env)
        phi = self.potential(env)
        self._phi[rows] = phi[rows]
        self._mapped[rows] = env.filter.n_landmarks[rows]
        self._last_obs[rows] = np.nan
        self._closed[rows] = False
        self._updates[rows] = env.filter.updates[rows]
        for v in self.episode_terms.values():
            v[rows] = 0.0

    def __call__(self, env: SLAMBeliefVectorEnv, decision: dict[str, Any]
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        f = env.filter
        stepped = decision["stepped"]
        b = env.num_envs
        phi = self.potential(env)
        terms = {k: np.zeros(b) for k in TERMS}
        terms["info"] = self.w["info"] * (self._phi - phi)
        self._phi = np.where(stepped, phi, self._phi)
        m = f.n_landmarks
        terms["discovery"] = self.w["discovery"] * (m - self._mapped)
        self._mapped = np.where(stepped, m, self._mapped)
        updated = stepped & (f.updates != self._updates)
        self._updates = np.where(stepped, f.updates, self._updates)
        assoc = decision["associations"]
        if updated.any() and assoc.size:
            now = env.worlds.time()
            seen = np.zeros(self._closed.shape, bool)
            r, j = np.nonzero((assoc >= 0) & updated[:, None])
            seen[r, assoc[r, j]] = True
            gap = now[:, None] - self._last_obs
            closing = seen & ~np.isnan(self._last_obs) & (gap > self.loop_time) & ~self._closed
            self._closed |= closing
            terms["loop"] = self.w["loop"] * closing.sum(axis=1)
            self._last_obs = np.where(seen, now[:, None], self._last_obs)
        a = np.asarray(decision["actions"], dtype=float)
        terms["control"] = -self.w["control"] * np.einsum("bi,bi->b", a, a) * decision["held"]
        event = decision["event"]
        terms["exit"] = np.where(event == 1, -self.w["exit"], 0.0)
        terms["collision"] = np.where(event == 2, -self.w["collision"], 0.0)
        reward = np.zeros(b)
        for k in TERMS:
            terms[k] = np.where(stepped, terms[k], 0.0)
            reward = reward + terms[k]
            self.episode_terms[k] += terms[k]
        if self.return_bonus:
            done = stepped & (decision["terminated"] | decision["truncated"])
            dist = np.hypot(*(env.worlds.pose[:, :2] - env.start_pose[:, :2]).T)
            sign, logdet = np.linalg.slogdet(f.P[:, :2, :2])
            terms["return"] = np.where(done, -self.w_return * dist, 0.0)
            terms["final_uncertainty"] = np.where(
                done, -self.w_final * 0.5 * np.where(sign > 0, logdet, -50.0), 0.0)
            reward = reward + terms["return"] + terms["final_uncertainty"]
        return reward, terms


class UncertaintyVectorReward:
    """:class:`agents.rewards.UncertaintyReward` over a batch (same terms and weights)."""

    TERMS = UncertaintyReward.TERMS

    def __init__(self, w_uncertainty: float = 10.0, w_discovery: float = 1.0,
                 confident: float = 0.5, w_control: float = 0.002, w_exit: float = 50.0
                 ) -> None:
        self.w = uncertainty_weights(w_uncertainty, w_discovery, confident, w_control, w_exit)
        self.log_confident = math.log(confident)
        self._b = 0

    def reset(self, env: SLAMBeliefVectorEnv, rows: np.ndarray) -> None:
        if self._b != env.num_envs:
            self._b = env.num_envs
            self._u = np.zeros(env.num_envs)
            self._mapped = np.zeros(env.num_envs, np.int64)
        self._u[rows] = position_uncertainty(env.filter.P[rows, :3, :3])
        self._mapped[rows] = env.filter.n_landmarks[rows]

    def __call__(self, env: SLAMBeliefVectorEnv, decision: dict[str, Any]
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        f, stepped = env.filter, decision["stepped"]
        u = position_uncertainty(f.P[:, :3, :3])
        new = f.n_landmarks - self._mapped
        terms = {"uncertainty": self.w["uncertainty"] * (np.exp(2 * self._u) - np.exp(2 * u)),
                 "discovery": np.where((u < self.log_confident) | (u < self._u),
                                       self.w["discovery"] * new, 0.0)}
        a = np.asarray(decision["actions"], dtype=float)
        terms["control"] = -self.w["control"] * np.einsum("bi,bi->b", a, a) * decision["held"]
        terms["exit"] = np.where(decision["event"] == 1, -self.w["exit"], 0.0)
        self._u = np.where(stepped, u, self._u)
        self._mapped = np.where(stepped, f.n_landmarks, self._mapped)
        reward = np.zeros(env.num_envs)
        for k in self.TERMS:
            terms[k] = np.where(stepped, terms[k], 0.0)
            reward = reward + terms[k]
        return reward, terms


def batchable(filter: str, filter_options: dict | None = None,
              n_particles: int | None = None) -> bool:
    """Whether a task with this filter runs natively batched: EKF-SLAM with known ids."""
    return (filter == "ekf" and n_particles is None
            and (filter_options or {}).get("association", "known") == "known")


def _vector(single_factory: Callable, num_envs: int, filter: str, autoreset_mode,
            single: dict, world: dict, reward: Callable[[], VectorReward]
            ) -> gym.vector.VectorEnv:
    """The batched env of a task (its ``CarLikeSLAM-v0`` arguments ``world`` and its
    batched ``reward()``), or a ``SyncVectorEnv`` of ``single_factory(filter=filter,
    **single)`` envs where the filter is not batched."""
    if single.get("n_particles") is not None and filter == "ekf":
        raise ValueError("n_particles applies to particle filters, not 'ekf'")
    if not batchable(filter, single.get("filter_options"), single.get("n_particles")):
        return gym.vector.SyncVectorEnv(
            [lambda: single_factory(filter=filter, **single)] * num_envs,
            autoreset_mode=check_autoreset_mode(autoreset_mode))
    belief = {k: single[k] for k in ("k_nearest", "flatten", "filter_options",
                                     "decision_period")}
    return SLAMBeliefVectorEnv(num_envs, filter=filter, autoreset_mode=autoreset_mode,
                               reward=reward(), **belief, **world)


def make_explore_vector(num_envs: int = 1, filter: str = "ekf", n_landmarks: int = 100,
                        max_steps: int = 1600, k_nearest: int = 8, flatten: bool = False,
                        n_particles: int | None = None, reward_kwargs: dict | None = None,
                        filter_options: dict | None = None,
                        decision_period: int | None = None,
                        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                        max_episode_steps: int | None = None, **env_kwargs: Any):
    """``CarLikeSLAM-Explore-v0``'s ``vector_entry_point`` (arguments as
    :func:`agents.tasks.make_explore`)."""
    single = dict(n_landmarks=n_landmarks, max_steps=max_steps, k_nearest=k_nearest,
                  flatten=flatten, n_particles=n_particles, reward_kwargs=reward_kwargs,
                  filter_options=filter_options, decision_period=decision_period,
                  **env_kwargs)
    return _vector(make_explore, num_envs, filter, autoreset_mode, single,
                   explore_world(n_landmarks, max_steps, **env_kwargs),
                   lambda: ActiveSLAMVectorReward(**(reward_kwargs or {})))


def make_loop_close_vector(num_envs: int = 1, filter: str = "ekf", n_landmarks: int = 100,
                           max_steps: int = 2400, k_nearest: int = 8, flatten: bool = False,
                           n_particles: int | None = None, reward_kwargs: dict | None = None,
                           w_return: float = 1.0, w_final: float = 1.0,
                           filter_options: dict | None = None,
                           decision_period: int | None = None,
                           autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                           max_episode_steps: int | None = None, **env_kwargs: Any):
    """``CarLikeSLAM-LoopClose-v0``'s ``vector_entry_point`` (arguments as
    :func:`agents.tasks.make_loop_close`)."""
    single = dict(n_landmarks=n_landmarks, max_steps=max_steps, k_nearest=k_nearest,
                  flatten=flatten, n_particles=n_particles, reward_kwargs=reward_kwargs,
                  w_return=w_return, w_final=w_final, filter_options=filter_options,
                  decision_period=decision_period, **env_kwargs)
    return _vector(make_loop_close, num_envs, filter, autoreset_mode, single,
                   explore_world(n_landmarks, max_steps, **env_kwargs),
                   lambda: ActiveSLAMVectorReward(**(reward_kwargs or {}), w_return=w_return,
                                                  w_final=w_final))


def make_active_slam_vector(num_envs: int = 1, filter: str = "ekf", n_landmarks: int = 60,
                            max_steps: int = 9600, k_nearest: int = 8, flatten: bool = False,
                            n_particles: int | None = None, reward_kwargs: dict | None = None,
                            filter_options: dict | None = None,
                            decision_period: int | None = None,
                            autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                            max_episode_steps: int | None = None, **env_kwargs: Any):
    """``CarLikeSLAM-ActiveSLAM-v0``'s ``vector_entry_point`` (arguments as
    :func:`agents.tasks.make_active_slam`)."""
    single = dict(n_landmarks=n_landmarks, max_steps=max_steps, k_nearest=k_nearest,
                  flatten=flatten, n_particles=n_particles, reward_kwargs=reward_kwargs,
                  filter_options=filter_options, decision_period=decision_period,
                  **env_kwargs)
    return _vector(make_active_slam, num_envs, filter, autoreset_mode, single,
                   active_slam_world(n_landmarks, max_steps, **env_kwargs),
                   lambda: UncertaintyVectorReward(**(reward_kwargs or {})))


__all__ = ["ActiveSLAMVectorReward", "UncertaintyVectorReward", "batchable",
           "make_active_slam_vector",
           "make_explore_vector", "make_loop_close_vector"]
