"""Reward wrappers for active SLAM.

:class:`ActiveSLAMReward` computes the reward from the filter's belief; its information
term is *potential-based*: ``r_info = w_info (Phi(b_{t-1}) - Phi(b_t))`` with one
total-uncertainty potential

    Phi(b) = 1/2 log det P_pose + sum_mapped 1/2 log det P_m
             + (expected - mapped)_+ * 1/2 log det(prior_std^2 I_2)

(entropies up to constants, in nats). Its episode sum telescopes to ``Phi(start) -
Phi(end)``, so spinning in place or oscillating to re-observe the same landmarks cannot
farm it — any gain while observing is paid back by the uncertainty that grows while not
observing, and the term is never clipped. Every landmark not yet mapped carries the
entropy of a broad prior, so mapping a landmark with a tight covariance lowers the
potential. Discovery and loop-closure bonuses are paid at most once per landmark per
episode, so they are bounded as well.

:class:`CoverageReward` is a ground-truth baseline: the env's first-detection reward.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from filters import find_slam_wrapper
from uhs_gym.validation import check_positive


def _half_logdet(covs: np.ndarray) -> np.ndarray:
    sign, logdet = np.linalg.slogdet(covs)
    # a singular covariance (e.g. the known start pose) has -inf entropy; floor it
    return 0.5 * np.where(sign > 0, logdet, -50.0)


def check_weights(**weights: float | None) -> None:
    """Each given weight must be finite and >= 0 (``None``: not used); a ``ValueError``
    names the first that is not."""
    for name, value in weights.items():
        if value is not None:
            check_positive(name, value, allow_zero=True)


def active_slam_weights(w_info: float, w_discovery: float, w_loop: float, w_control: float,
                        w_exit: float, w_collision: float, loop_time: float,
                        expected_landmarks: int | None, prior_std: float) -> dict[str, float]:
    """:class:`ActiveSLAMReward`'s settings checked: its term weights by term name."""
    check_weights(w_info=w_info, w_discovery=w_discovery, w_loop=w_loop, w_control=w_control,
                  w_exit=w_exit, w_collision=w_collision, loop_time=loop_time)
    check_positive("prior_std", prior_std)
    if expected_landmarks is not None and expected_landmarks < 0:
        raise ValueError(f"expected_landmarks must be >= 0, got {expected_landmarks!r}")
    return dict(info=w_info, discovery=w_discovery, loop=w_loop, control=w_control,
                exit=w_exit, collision=w_collision)


def uncertainty_weights(w_uncertainty: float, w_discovery: float, confident: float,
                        w_control: float, w_exit: float) -> dict[str, float]:
    """:class:`UncertaintyReward`'s settings checked: its term weights by term name."""
    check_weights(w_uncertainty=w_uncertainty, w_discovery=w_discovery, w_control=w_control,
                  w_exit=w_exit)
    check_positive("confident", confident)
    return dict(uncertainty=w_uncertainty, discovery=w_discovery, control=w_control,
                exit=w_exit)


class ActiveSLAMReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Belief-driven reward for active SLAM on a :class:`filters.SLAMBelief` env.

    Terms (all logged in ``info["reward_terms"]``; the env's own reward is replaced):

    - ``info``: ``w_info * (Phi_{t-1} - Phi_t)`` (see the module docstring).
    - ``discovery``: ``w_discovery`` per landmark id mapped for the first time.
    - ``loop``: ``w_loop`` per landmark re-observed more than ``loop_time`` seconds after
      it was last observed (at most once per landmark per episode).
    - ``control``: ``-w_control * |a|^2``.
    - ``exit`` / ``collision``: ``-w_exit`` / ``-w_collision`` when the env ends the
      episode for leaving the arena / hitting a landmark.

    Args:
        env: a ``SLAMBelief``-wrapped ``CarLikeSLAM-v0`` env.
        expected_landmarks: landmarks assumed to exist for the prior-entropy term
            (default: the field's landmark count).
        prior_std: standard deviation of an unmapped landmark's prior [m].

    Example:
        >>> import gymnasium as gym
        >>> from agents.rewards import ActiveSLAMReward
        >>> from filters import SLAMBelief
        >>> env = ActiveSLAMReward(SLAMBelief(gym.make("CarLikeSLAM-v0", scenario="random"),
        ...                                   "ekf"))
        >>> obs, info = env.reset(seed=0)
        >>> _, r, *_ , info = env.step(env.action_space.sample())
        >>> sorted(info["reward_terms"])
        ['collision', 'control', 'discovery', 'exit', 'info', 'loop']
    """

    def __init__(self, env: gym.Env, w_info: float = 1.0, w_discovery: float = 1.0,
                 w_loop: float = 1.0, w_control: float = 0.01, w_exit: float = 10.0,
                 w_collision: float = 10.0, loop_time: float = 20.0,
                 expected_landmarks: int | None = None, prior_std: float = 10.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, w_info=w_info, w_discovery=w_discovery, w_loop=w_loop, w_control=w_control,
            w_exit=w_exit, w_collision=w_collision, loop_time=loop_time,
            expected_landmarks=expected_landmarks, prior_std=prior_std)
        gym.Wrapper.__init__(self, env)
        self.w = active_slam_weights(w_info, w_discovery, w_loop, w_control, w_exit,
                                     w_collision, loop_time, expected_landmarks, prior_std)
        self.slam = find_slam_wrapper(env)  # ValueError if there is none
        self.loop_time = float(loop_time)
        self.expected_landmarks = expected_landmarks
        self.prior_entropy = 0.5 * math.log((prior_std**2) ** 2)

    def potential(self, belief) -> float:
        """``Phi(b)`` [nats]."""
        expected = (self.expected_landmarks if self.expected_landmarks is not None
                    else self.env.unwrapped.n_landmarks)
        m = belief.n_landmarks
        phi = float(_half_logdet(belief.pose_cov[None])[0])
        if m:
            phi += float(np.sum(_half_logdet(belief.landmark_covs)))
        return phi + max(expected - m, 0) * self.prior_entropy

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        b = info["belief"]
        self._phi = self.potential(b)
        self._mapped: set[int] = set(b.landmark_ids.tolist())
        self._last_obs: dict[int, float] = {}
        self._closed: set[int] = set()
        self._updates = self.slam.filter.counters["updates"]
        self.episode_terms = {k: 0.0 for k in self.w}
        return obs, info

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        b = info["belief"]
        phi = self.potential(b)
        terms = dict.fromkeys(self.w, 0.0)
        terms["info"] = self.w["info"] * (self._phi - phi)
        self._phi = phi
        new = [i for i in b.landmark_ids.tolist() if i not in self._mapped]
        self._mapped.update(new)
        terms["discovery"] = self.w["discovery"] * len(new)
        filt = self.slam.filter
        if filt.counters["updates"] != self._updates:
            self._updates = filt.counters["updates"]
            now = info["time"]
            closed = 0
            for lid in np.unique(self.slam.decision_associations).tolist():
                if lid < 0:
                    continue
                last = self._last_obs.get(lid)
                if last is not None and now - last > self.loop_time and lid not in self._closed:
                    self._closed.add(lid)
                    closed += 1
                self._last_obs[lid] = now
            terms["loop"] = self.w["loop"] * closed
        a = np.asarray(action, dtype=float)
        # the action was held for the decision's control steps
        terms["control"] = -self.w["control"] * float(a @ a) * info.get("held_steps", 1)
        if info.get("event") == "left_arena":
            terms["exit"] = -self.w["exit"]
        elif info.get("event") == "collision":
            terms["collision"] = -self.w["collision"]
        for k, v in terms.items():
            self.episode_terms[k] += v
        info = dict(info)
        info["reward_terms"] = terms
        return obs, float(sum(terms.values())), terminated, truncated, info


def position_uncertainty(pose_cov: np.ndarray) -> np.ndarray:
    """``U = 1/4 log det P_xy`` of pose covariances ``(..., 3, 3)``: the log of the
    geometric mean of the position standard deviations [log m] (floored at ``log 1e-6``
    for the known start pose)."""
    sign, logdet = np.linalg.slogdet(np.asarray(pose_cov)[..., :2, :2])
    return np.where(sign > 0, 0.25 * np.maximum(logdet, 4 * math.log(1e-6)), math.log(1e-6))


class UncertaintyReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The ActiveSLAM task's reward (after Placed et al.'s pdrl-aslam): the belief's pose
    uncertainty drives it, so a loop closure pays most when the robot is lost.

    Terms (logged in ``info["reward_terms"]``; the env's own reward is replaced), with
    ``U`` of :func:`position_uncertainty` and the potential ``Phi = exp(2 U)`` (the
    geometric-mean position variance [m^2]):

    - ``uncertainty``: ``w_uncertainty * (Phi_{t-1} - Phi_t)``. ``Phi`` is convex in
      ``U``, so the same drop of the log-det pays ``exp(2 U)`` times more when the robot
      is lost (a closure from 2 m pays 400 times one from 0.1 m), and as a potential
      difference its episode sum telescopes to ``Phi(start) - Phi(end)``: getting lost
      and found again cannot farm it.
    - ``discovery``: ``w_discovery`` per landmark mapped for the first time, paid only
      when the position standard deviation (``exp U``) is below ``confident`` [m] or the
      uncertainty fell during the decision — a landmark mapped while lost is mapped
      where the robot wrongly thinks it is.
    - ``control``: ``-w_control * |a|^2`` per control step held; ``exit``: ``-w_exit``
      for leaving the arena.
    """

    TERMS = ("uncertainty", "discovery", "control", "exit")

    def __init__(self, env: gym.Env, w_uncertainty: float = 10.0, w_discovery: float = 1.0,
                 confident: float = 0.5, w_control: float = 0.002, w_exit: float = 50.0
                 ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, w_uncertainty=w_uncertainty, w_discovery=w_discovery, confident=confident,
            w_control=w_control, w_exit=w_exit)
        gym.Wrapper.__init__(self, env)
        self.w = uncertainty_weights(w_uncertainty, w_discovery, confident, w_control, w_exit)
        self.slam = find_slam_wrapper(env)
        self.log_confident = math.log(confident)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        b = info["belief"]
        self._u = float(position_uncertainty(b.pose_cov))
        self._mapped: set[int] = set(b.landmark_ids.tolist())
        return obs, info

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        b = info["belief"]
        u = float(position_uncertainty(b.pose_cov))
        terms = dict.fromkeys(self.TERMS, 0.0)
        terms["uncertainty"] = self.w["uncertainty"] * (math.exp(2 * self._u) - math.exp(2 * u))
        new = [i for i in b.landmark_ids.tolist() if i not in self._mapped]
        self._mapped.update(new)
        if new and (u < self.log_confident or u < self._u):
            terms["discovery"] = self.w["discovery"] * len(new)
        self._u = u
        a = np.asarray(action, dtype=float)
        terms["control"] = -self.w["control"] * float(a @ a) * info.get("held_steps", 1)
        if info.get("event") == "left_arena":
            terms["exit"] = -self.w["exit"]
        info = dict(info)
        info["reward_terms"] = terms
        return obs, float(sum(terms.values())), terminated, truncated, info


class CoverageReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Ground-truth baseline reward: +``w_discovery`` per true landmark detected for the
    first time (the env's ``new_landmarks``), ``-w_control |a|^2`` and the crash penalty.
    Uses ground truth, so it is a yardstick, not an active-SLAM objective."""

    def __init__(self, env: gym.Env, w_discovery: float = 1.0, w_control: float = 0.01,
                 w_crash: float = 10.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, w_discovery=w_discovery,
                                                 w_control=w_control, w_crash=w_crash)
        gym.Wrapper.__init__(self, env)
        for name, value in (("w_discovery", w_discovery), ("w_control", w_control),
                            ("w_crash", w_crash)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        self.w = dict(discovery=w_discovery, control=w_control, crash=w_crash)

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        a = np.asarray(action, dtype=float)
        terms = {"discovery": self.w["discovery"] * info["new_landmarks"],
                 "control": -self.w["control"] * float(a @ a),
                 "crash": -self.w["crash"] if info.get("event") else 0.0}
        info = dict(info)
        info["reward_terms"] = terms
        return obs, float(sum(terms.values())), terminated, truncated, info
