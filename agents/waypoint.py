"""Waypoint-following controller for the car-like robot (the classic simulators' steering law)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from uhs_gym.geometry import wrap_angle
from uhs_gym.models.vehicle import VehicleParams
from uhs_gym.validation import as_float_array, check_choice, check_positive

PoseFn = Callable[[object], np.ndarray]


def steer_toward(pose, goal, steer: float, vehicle: VehicleParams, dt: float) -> float:
    """The classic simulators' steering law: turn the steering angle toward the bearing
    of ``goal`` by at most ``max_steer_rate * dt``, within ``max_steer``; returns the new
    steering angle [rad]."""
    max_delta = vehicle.max_steer_rate * dt
    delta = wrap_angle(math.atan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2] - steer)
    delta = min(max(delta, -max_delta), max_delta)
    return min(max(steer + delta, -vehicle.max_steer), vehicle.max_steer)


class WaypointController:
    """Steer toward the current waypoint within the steering-angle and -rate limits.

    Each step the steering angle moves toward the bearing of the waypoint by at most
    ``max_steer_rate * dt`` and stays within ``max_steer``; the waypoint switches once the
    pose is within ``switch_distance``. When the last waypoint is reached, :attr:`done`
    becomes true and the controller commands a stop.

    The pose comes from ``pose_fn(obs)``: ground truth as in the classic simulators
    (``WaypointController.from_env(env)``), or the filter's estimate once a belief wrapper
    provides ``obs["pose_mean"]`` (``from_env(env, pose="belief")``).

    Args:
        waypoints: ``(K, 2)`` route in driving order [m].
        pose_fn: ``obs -> (x, y, phi)``.
        vehicle: limits used for steering and for scaling actions.
        dt: control period [s].
        speed: cruise encoder speed [m/s].
        switch_distance: [m].
        n_loops: drive the route this many times.
        action_mode: the env's ``action_mode`` (``"speed"`` or ``"accel"``).

    Example:
        >>> import gymnasium as gym, uhs_gym
        >>> from agents import WaypointController
        >>> env = gym.make("CarLikeSLAM-v0", scenario="clusters")
        >>> ctrl = WaypointController.from_env(env)
        >>> obs, info = env.reset(seed=0)
        >>> action, _ = ctrl.predict(obs)
    """

    def __init__(self, waypoints, pose_fn: PoseFn, *, vehicle: VehicleParams | None = None,
                 dt: float = 0.025, speed: float = 2.0, switch_distance: float = 1.0,
                 n_loops: int = 1, action_mode: str = "speed") -> None:
        wps = as_float_array("waypoints", waypoints, (None, 2))
        if len(wps) == 0:
            raise ValueError("waypoints must hold at least one point")
        if not callable(pose_fn):
            raise ValueError(f"pose_fn must be callable, got {pose_fn!r}")
        if not isinstance(n_loops, int) or n_loops < 1:
            raise ValueError(f"n_loops must be an integer >= 1, got {n_loops!r}")
        self.vehicle = vehicle or VehicleParams()
        self.dt = check_positive("dt", dt)
        self.speed = check_positive("speed", speed)
        if speed > self.vehicle.max_speed:
            raise ValueError(f"speed must be <= vehicle.max_speed={self.vehicle.max_speed}, "
                             f"got {speed!r}")
        self.switch_distance = check_positive("switch_distance", switch_distance)
        self.action_mode = check_choice("action_mode", action_mode, ("speed", "accel"))
        self.route = np.vstack([wps] * n_loops)
        self.pose_fn = pose_fn
        self.reset()

    @classmethod
    def from_env(cls, env, pose: str = "truth", **overrides) -> WaypointController:
        """A controller for ``env``'s scenario route, speed and vehicle.

        ``pose="truth"`` reads the true pose from the env (as the classic simulators do);
        ``pose="belief"`` reads ``obs["pose_mean"]`` from a belief wrapper.
        """
        check_choice("pose", pose, ("truth", "belief"))
        base = env.unwrapped
        scen = base.scenario
        if pose == "truth":
            def pose_fn(obs):
                return base.true_pose
        else:
            def pose_fn(obs):
                if not isinstance(obs, dict) or "pose_mean" not in obs:
                    raise ValueError("pose='belief' needs a Dict observation with 'pose_mean' "
                                     "(wrap the env in filters.SLAMBelief)")
                return np.asarray(obs["pose_mean"], dtype=float)
        kw = dict(vehicle=base.vehicle, dt=base.dt, speed=scen.cruise_speed,
                  switch_distance=scen.switch_distance, action_mode=base.action_mode)
        kw.update(overrides)
        return cls(scen.route(), pose_fn, **kw)

    def reset(self) -> None:
        """Start the route again from its first waypoint."""
        self.index = 0
        self.steer = 0.0
        self.current_speed = 0.0

    @property
    def done(self) -> bool:
        """Whether the last waypoint has been reached."""
        return self.index >= len(self.route)

    @property
    def target(self) -> np.ndarray | None:
        return None if self.done else self.route[self.index]

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style: ``(action (2,) float32 in [-1, 1], state)``."""
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        x, y, phi = (float(v) for v in self.pose_fn(obs))
        while not self.done:
            tx, ty = self.route[self.index]
            if math.hypot(tx - x, ty - y) >= self.switch_distance:
                break
            self.index += 1
        veh = self.vehicle
        max_delta = veh.max_steer_rate * self.dt
        if self.done:
            speed = 0.0
            new_steer = self.steer + min(max(-self.steer, -max_delta), max_delta)
        else:
            speed = self.speed
            new_steer = steer_toward((x, y, phi), self.route[self.index], self.steer, veh,
                                     self.dt)
        if self.action_mode == "speed":
            action = (2.0 * speed / veh.max_speed - 1.0, new_steer / veh.max_steer)
        else:
            accel = (speed - self.current_speed) / (veh.max_accel * self.dt)
            action = (min(max(accel, -1.0), 1.0), (new_steer - self.steer) / max_delta)
            self.current_speed = min(max(self.current_speed + action[0] * veh.max_accel
                                         * self.dt, 0.0), veh.max_speed)
        self.steer = new_steer
        return np.clip(np.array(action, dtype=np.float32), -1.0, 1.0), state
