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
from uhs_gym.geometry import wrap_angle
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
    """Steering toward a goal point with the controller's law (rate-limited over the time
    between two decisions: ``decision_period`` control steps of a ``SLAMBelief`` env)."""

    def __init__(self, env, speed: float) -> None:
        base = env.unwrapped
        try:
            period = find_slam_wrapper(env).decision_period
        except ValueError:
            period = 1
        self.vehicle, self.dt, self.speed = base.vehicle, base.dt * period, speed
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
    """Head for the arena cell not yet covered by the sensor footprint (from the
    estimated pose) that is nearest, counting ``turn_cost`` metres per radian of turn,
    re-targeting when it is covered or after ``patience`` decisions without reaching it
    (then it is given up); when the point ``lookahead`` metres ahead leaves the arena
    (less ``edge``), it turns toward the arena's centre first."""

    def __init__(self, env, cell: float = 8.0, speed: float = 2.0, margin: float = 8.0,
                 patience: int = 40, turn_cost: float = 5.0, lookahead: float = 12.0,
                 edge: float = 5.0) -> None:
        self.env, self.cell, self.speed, self.margin = env, cell, speed, margin
        self.patience, self.turn_cost = int(patience), float(turn_cost)
        self.lookahead, self.edge = float(lookahead), float(edge)
        self.reset()

    def reset(self) -> None:
        self.cov = _Coverage(self.env, self.cell)
        xmin, xmax, ymin, ymax = self.env.unwrapped.arena
        c = self.cov.centres
        self.inside = ((c[:, 0] > xmin + self.margin) & (c[:, 0] < xmax - self.margin)
                       & (c[:, 1] > ymin + self.margin) & (c[:, 1] < ymax - self.margin))
        self.steer = _Steer(self.env, self.speed)
        self.goal = None
        self.since = 0
        self.given_up = np.zeros(len(c), dtype=bool)

    def toward(self, pose: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The action steering toward ``goal`` (toward the centre near the arena's edge)."""
        xmin, xmax, ymin, ymax = self.env.unwrapped.arena
        ahead = pose[:2] + self.lookahead * np.array([math.cos(pose[2]), math.sin(pose[2])])
        e = self.edge
        if not (xmin + e < ahead[0] < xmax - e and ymin + e < ahead[1] < ymax - e):
            goal = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
        return self.steer.toward(pose, goal)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        pose = np.asarray(obs["pose_mean"], dtype=float)
        self.cov.mark(pose[:2])
        self.since += 1
        if self.goal is not None and self.since > self.patience:
            self.given_up[self.goal] = True  # circling it: the turning circle is too wide
            self.goal = None
        if self.goal is None or self.cov.seen[self.goal]:
            self.since = 0
            todo = np.flatnonzero(~self.cov.seen & self.inside & ~self.given_up)
            if todo.size:
                dv = self.cov.centres[todo] - pose[:2]
                turn = np.abs(wrap_angle(np.arctan2(dv[:, 1], dv[:, 0]) - pose[2]))
                self.goal = int(todo[np.argmin(np.hypot(*dv.T) + self.turn_cost * turn)])
            else:
                self.goal = None
        if self.goal is None:
            return np.array([-1.0, 0.0], np.float32), state
        return self.toward(pose, self.cov.centres[self.goal]), state


class ActiveLoopCloser(FrontierExplorer):
    """Active loop closing (after Stachniss, Hähnel & Burgard 2004): explore by frontiers;
    when the position uncertainty (the largest standard deviation of the pose
    covariance's position block [m]) passes ``high``, drive back to the best-known
    mapped landmark (smallest ``sqrt(trace)`` of its covariance plus ``per_metre``
    times its distance, not within ``margin`` of the arena's edge) until the
    uncertainty falls below ``max(low, drop * its value at the start)`` or
    ``patience_close`` decisions pass, then resume exploring. The next closure starts
    above ``max(high, rearm * the uncertainty it ended at)``, so a closure that cannot
    shrink it further is not repeated at once."""

    def __init__(self, env, high: float = 0.7, low: float = 0.35, drop: float = 0.5,
                 rearm: float = 1.5, per_metre: float = 0.02, patience_close: int = 60,
                 **frontier) -> None:
        if not (0 < low < high):
            raise ValueError(f"need 0 < low < high, got low={low!r}, high={high!r}")
        self.high, self.low, self.drop, self.rearm = float(high), float(low), drop, rearm
        self.per_metre, self.patience_close = float(per_metre), int(patience_close)
        self.slam = find_slam_wrapper(env)
        super().__init__(env, **frontier)

    def reset(self) -> None:
        super().reset()
        self.closing: int | None = None
        self.closures = 0
        self.trigger = self.high
        self._t_close = 0
        self._std0 = math.inf

    def _target(self, belief, pose: np.ndarray) -> int | None:
        if not belief.n_landmarks:
            return None
        lm = belief.landmark_means
        sd = np.sqrt(np.trace(belief.landmark_covs, axis1=1, axis2=2))
        d = np.hypot(*(lm - pose[:2]).T)
        score = sd + self.per_metre * d
        score[d < 6.0] = np.inf  # in view already: the next one
        xmin, xmax, ymin, ymax = self.env.unwrapped.arena
        m = self.margin
        score[(lm[:, 0] < xmin + m) | (lm[:, 0] > xmax - m)
              | (lm[:, 1] < ymin + m) | (lm[:, 1] > ymax - m)] = np.inf
        return int(np.argmin(score)) if np.isfinite(score).any() else None

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        b = self.slam.belief
        pose = np.asarray(obs["pose_mean"], dtype=float)
        std = math.sqrt(max(float(np.linalg.eigvalsh(b.pose_cov[:2, :2]).max()), 0.0))
        if self.closing is None and std > self.trigger:
            self.closing = self._target(b, pose)
            if self.closing is not None:
                self.closures += 1
                self._t_close, self._std0 = 0, std
        if self.closing is not None:
            self._t_close += 1
            if std < max(self.low, self.drop * self._std0) or self._t_close > self.patience_close:
                self.closing = None
                self.trigger = max(self.high, self.rearm * std)
            else:
                goal = b.landmark_means[self.closing]
                if np.hypot(*(goal - pose[:2])) < 5.0:  # reached: the next best-known
                    nxt = self._target(b, pose)
                    if nxt is not None:
                        self.closing, goal = nxt, b.landmark_means[nxt]
                self.cov.mark(pose[:2])
                self.since = 0
                return self.toward(pose, goal), state
        return super().predict(obs, state, None, deterministic)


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


#: the frontier explorers' margin [m] from the arena's edge, per task (the ActiveSLAM
#: task's arena reaches 20 m past its landmark field)
FRONTIER_MARGINS = {"CarLikeSLAM-ActiveSLAM-v0": 10.0}


def make_baselines(env, seed: int = 0, margin: float | None = None) -> dict:
    """The baseline policies for ``env`` (an active-SLAM task env), by name:
    ``random``, ``lawnmower``, ``greedy_info``, ``frontier`` and ``loop_closer``
    (:class:`ActiveLoopCloser`); ``margin``: the frontier explorers' margin [m]
    (default: :data:`FRONTIER_MARGINS` for the task's id, else 8)."""
    if margin is None:
        margin = FRONTIER_MARGINS.get(getattr(env.spec, "id", None), 8.0)
    return {"random": RandomPolicy(env.action_space, seed),
            "lawnmower": lawnmower_controller(env),
            "greedy_info": GreedyInfoExplorer(env),
            "frontier": FrontierExplorer(env, margin=margin),
            "loop_closer": ActiveLoopCloser(env, margin=margin)}
