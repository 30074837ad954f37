"""Baseline policies behind Stable-Baselines3's ``predict`` signature.

``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``,
so one episode loop (:func:`uhs_lab.run_episode`) runs them and trained models alike. Each works
on one (non-vectorised) ``SLAMBelief`` env with a ``Dict`` observation and steers from
the *estimated* pose ``obs["pose_mean"]``.
"""

from __future__ import annotations

import math

import numpy as np

from agents.waypoint import WaypointController, steer_toward
from filters.wrappers import find_slam_wrapper
from uhs_gym.models.sensor import observe_jacobians
from uhs_gym.models.vehicle import motion


class RandomPolicy:
    """Uniform random actions from its own seeded generator."""

    def __init__(self, action_space, seed: int | None = None) -> None:
        self.action_space = action_space
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        low, high = self.action_space.low, self.action_space.high
        return self.rng.uniform(low, high).astype(np.float32), state


class SpinPolicy:
    """Drive a tight circle at a constant speed (the reward-hack probe)."""

    def __init__(self, speed_action: float = -0.2, steer_action: float = 1.0) -> None:
        self.action = np.array([speed_action, steer_action], dtype=np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.action.copy(), state


def lawnmower_route(arena, spacing: float, margin: float) -> np.ndarray:
    """Boustrophedon waypoints covering ``arena`` (xmin, xmax, ymin, ymax) [m] with lanes
    ``spacing`` apart, ``margin`` inside the border."""
    xmin, xmax, ymin, ymax = arena
    if not spacing > 0 or not 0 <= margin < min(xmax - xmin, ymax - ymin) / 2:
        raise ValueError(f"spacing must be > 0 and margin inside the arena, got "
                         f"{spacing!r}, {margin!r}")
    ys = np.arange(ymin + margin, ymax - margin + 1e-9, spacing)
    pts = []
    for k, y in enumerate(ys):
        xs = (xmin + margin, xmax - margin)
        pts.extend([(xs[0], y), (xs[1], y)] if k % 2 == 0 else [(xs[1], y), (xs[0], y)])
    return np.array(pts)


def lawnmower_controller(env, spacing: float = 15.0, margin: float = 12.0,
                         pose: str = "belief") -> WaypointController:
    """The waypoint controller on a lawn-mower route over the env's arena."""
    base = env.unwrapped
    route = lawnmower_route(base.arena, spacing, margin)
    ctrl = WaypointController.from_env(env, pose=pose, switch_distance=3.0)
    ctrl.route = route
    ctrl.reset()
    return ctrl


class _Steer:
    """Steering toward a goal point with the controller's law (rate-limited)."""

    def __init__(self, env, speed: float) -> None:
        base = env.unwrapped
        self.vehicle, self.dt, self.speed = base.vehicle, base.dt, speed
        self.steer = 0.0

    def toward(self, pose, goal) -> np.ndarray:
        veh = self.vehicle
        self.steer = steer_toward(pose, goal, self.steer, veh, self.dt)
        return np.array([2 * self.speed / veh.max_speed - 1, self.steer / veh.max_steer],
                        dtype=np.float32)


class _Coverage:
    """Grid of arena cells marked as seen when within sensor range of the estimate."""

    def __init__(self, env, cell: float) -> None:
        base = env.unwrapped
        xmin, xmax, ymin, ymax = base.arena
        self.cell, self.x0, self.y0 = cell, xmin, ymin
        self.nx = max(1, int(math.ceil((xmax - xmin) / cell)))
        self.ny = max(1, int(math.ceil((ymax - ymin) / cell)))
        cx = xmin + (np.arange(self.nx) + 0.5) * cell
        cy = ymin + (np.arange(self.ny) + 0.5) * cell
        self.centres = np.stack(np.meshgrid(cx, cy, indexing="ij"), -1).reshape(-1, 2)
        self.range = min(base.sensor.max_range, 0.8 * base.sensor.max_range)
        self.seen = np.zeros(len(self.centres), dtype=bool)

    def mark(self, xy) -> None:
        self.seen |= np.hypot(*(self.centres - xy).T) <= self.range

    def gain(self, path_xy: np.ndarray) -> int:
        d = np.hypot(self.centres[None, :, 0] - path_xy[:, None, 0],
                     self.centres[None, :, 1] - path_xy[:, None, 1])
        return int(np.sum(np.any(d <= self.range, axis=0) & ~self.seen))


class FrontierExplorer:
    """Head for the nearest arena cell not yet covered by the sensor footprint (from the
    estimated pose), re-targeting when it is covered."""

    def __init__(self, env, cell: float = 8.0, speed: float = 2.0, margin: float = 8.0) -> None:
        self.env, self.cell, self.speed, self.margin = env, cell, speed, margin
        self.reset()

    def reset(self) -> None:
        self.cov = _Coverage(self.env, self.cell)
        xmin, xmax, ymin, ymax = self.env.unwrapped.arena
        c = self.cov.centres
        self.inside = ((c[:, 0] > xmin + self.margin) & (c[:, 0] < xmax - self.margin)
                       & (c[:, 1] > ymin + self.margin) & (c[:, 1] < ymax - self.margin))
        self.steer = _Steer(self.env, self.speed)
        self.goal = None

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        pose = np.asarray(obs["pose_mean"], dtype=float)
        self.cov.mark(pose[:2])
        todo = np.flatnonzero(~self.cov.seen & self.inside)
        if self.goal is None or self.cov.seen[self.goal]:
            if todo.size:
                d = np.hypot(*(self.cov.centres[todo] - pose[:2]).T)
                self.goal = int(todo[np.argmin(d)])
            else:
                self.goal = None
        if self.goal is None:
            return np.array([-1.0, 0.0], np.float32), state
        return self.steer.toward(pose, self.cov.centres[self.goal]), state


class GreedyInfoExplorer:
    """Greedy information-gain explorer.

    Every ``hold`` steps it rolls ``n_candidates`` constant steering commands
    ``horizon`` steps ahead with the filter's own motion model from the estimated pose
    and scores each predicted path by the information it would gain: for mapped
    landmarks in range along the path ``1/2 log det(I + S R^-1)`` with
    ``S = H_m P_m H_m^T`` (how much an observation would shrink the belief), plus
    ``w_explore`` per arena cell the footprint would cover for the first time (where
    unmapped landmarks may be); candidates leaving the arena (with a margin) or passing
    within ``clearance`` of a mapped landmark are discarded. It picks the most
    informative.
    """

    def __init__(self, env, n_candidates: int = 7, horizon: int = 60, hold: int = 8,
                 speed: float = 2.0, w_explore: float = 1.0, cell: float = 8.0,
                 margin: float = 6.0, clearance: float = 2.0) -> None:
        if n_candidates < 2 or horizon < 1 or hold < 1:
            raise ValueError("n_candidates must be >= 2, horizon and hold >= 1")
        self.env, self.n, self.horizon, self.hold = env, n_candidates, horizon, hold
        self.slam = find_slam_wrapper(env)
        self.speed, self.w_explore, self.cell, self.margin = speed, w_explore, cell, margin
        self.clearance = clearance
        self.reset()

    def reset(self) -> None:
        self.cov = _Coverage(self.env, self.cell)
        self.t = 0
        self.action = np.array([2 * self.speed / self.env.unwrapped.vehicle.max_speed - 1, 0.0],
                               dtype=np.float32)

    def _score(self, pose, steer_action, belief) -> float:
        base = self.env.unwrapped
        veh = base.vehicle
        u = np.array([self.speed, steer_action * veh.max_steer])
        # the filter's motion model, many steps at once (constant control)
        path = [pose]
        p = pose
        for _ in range(max(self.horizon // 4, 1)):
            p = motion(p, u, 4 * base.dt, veh)
            path.append(p)
        path = np.array(path)
        if belief.n_landmarks:
            gap = np.hypot(path[:, None, 0] - belief.landmark_means[None, :, 0],
                           path[:, None, 1] - belief.landmark_means[None, :, 1])
            if gap.min() < self.clearance:
                return -np.inf
        xmin, xmax, ymin, ymax = base.arena
        m = self.margin
        if np.any((path[:, 0] < xmin + m) | (path[:, 0] > xmax - m)
                  | (path[:, 1] < ymin + m) | (path[:, 1] > ymax - m)):
            return -np.inf
        score = self.w_explore * self.cov.gain(path[:, :2])
        if belief.n_landmarks:
            end = path[-1]
            lm = belief.landmark_means
            d = np.hypot(lm[:, 0] - end[0], lm[:, 1] - end[1])
            near = d <= base.sensor.max_range
            if near.any():
                r_inv = np.linalg.inv(self.slam.filter.sensor_noise_cov)
                _, hm = observe_jacobians(end, lm[near])
                s = hm @ belief.landmark_covs[near] @ np.swapaxes(hm, 1, 2)
                score += float(np.sum(0.5 * np.linalg.slogdet(np.eye(2) + s @ r_inv)[1]))
        return score

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        pose = np.asarray(obs["pose_mean"], dtype=float)
        self.cov.mark(pose[:2])
        if self.t % self.hold == 0:
            belief = self.slam.belief
            cands = np.linspace(-1.0, 1.0, self.n)
            scores = [self._score(pose, c, belief) for c in cands]
            best = int(np.argmax(scores))
            if not np.isfinite(scores[best]):  # every candidate leaves: turn hardest
                best = 0
            self.action = np.array([self.action[0], cands[best]], dtype=np.float32)
        self.t += 1
        return self.action.copy(), state


def make_baselines(env, seed: int = 0) -> dict:
    """The baseline policies for ``env`` (an active-SLAM task env), by name:
    ``random``, ``lawnmower``, ``greedy_info`` and ``frontier``."""
    return {"random": RandomPolicy(env.action_space, seed),
            "lawnmower": lawnmower_controller(env),
            "greedy_info": GreedyInfoExplorer(env),
            "frontier": FrontierExplorer(env)}
