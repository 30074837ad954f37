"""``CarLikeSLAM-v0``: a car-like robot with a range/bearing laser among point landmarks."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from uhs_gym.models.noise import NoiseModel, check_noise
from uhs_gym.models.sensor import SensorParams
from uhs_gym.models.vehicle import VehicleParams
from uhs_gym.rendering import Renderer, RenderLayer
from uhs_gym.scenarios import Scenario, make_scenario
from uhs_gym.simulation import World
from uhs_gym.validation import (
    as_float_array,
    check_choice,
    check_int,
    check_positive,
    check_range,
)

ACTION_MODES = ("speed", "accel")


#: limits of the env's settings: control period [s], sensor period [s], detection slots
MIN_DT, MAX_DT = 1e-4, 1.0
MAX_SENSOR_PERIOD = 60.0
MAX_DETECTIONS = 10_000
#: ``info["detected_ids"]`` entry of an empty detection slot (clutter is -1)
NO_DETECTION = -2

class CarLikeSLAMEnv(gym.Env):
    """A car-like (Ackermann) robot driving among point landmarks, sensing them with a
    range/bearing laser (DESIGN §2–6).

    **Action** ``Box(-1, 1, (2,), float32)``. With ``action_mode="speed"`` (default)
    ``a[0]`` maps linearly to an encoder speed in ``[0, max_speed]`` and ``a[1]`` to a
    steering target ``a[1] * max_steer`` approached at the steering-rate limit; with
    ``"accel"`` they are an acceleration ``a[0] * max_accel`` and a steering rate
    ``a[1] * max_steer_rate``. Actions are clipped to ``[-1, 1]``; NaN or inf raises
    ``ValueError``.

    **Observation** a flat ``Dict`` of 1-D float32 arrays (fixed shapes):

    - ``odometry`` (2,): measured ``(v_e [m/s], alpha [rad])`` — the true control plus
      the world's motion noise; what a filter's ``predict`` consumes. Saturates at
      ``+-(4 max_speed + 10)`` m/s and ``+-pi`` rad.
    - ``scan`` (1,): 1.0 on steps where the laser fired (every ``sensor_period``).
    - ``ranges``, ``bearings`` (K_max,): detections [m], [rad, relative to the heading],
      nearest first; ``mask`` (K_max,) is 1.0 for valid slots. Noisy ranges saturate
      at ``[0, 2 max_range + 10]`` m (a range is never negative).
    - ``ids`` (K_max,): true landmark index per detection, -1 for clutter or empty slots
      (only with ``expose_ids=True``, for known data association).

    **Reward** ``discovery_reward`` per landmark detected for the first time, minus
    ``control_cost * |a|^2``; leaving the arena or coming within ``collision_radius`` of a
    landmark gives ``-crash_penalty`` and ``terminated=True``. ``truncated`` becomes true
    after ``max_steps`` steps (default: the scenario's time budget); ``gym.make``'s
    ``max_episode_steps`` works as usual.

    **Info** (ground truth, for metrics only — never part of the observation):
    ``true_pose`` (3,), ``true_landmarks`` (L, 2) (read-only), ``scan`` (whether the
    laser fired), ``n_detected`` and ``detected_ids`` (K_max,) (the true ids of this
    step's detections in the observation's slots, -1 for clutter, padded with
    :data:`NO_DETECTION` = -2 — every info value keeps its shape from step to step, as
    ``gym.make_vec`` needs), ``new_landmarks``, ``n_seen``, ``time`` [s] and ``event``
    (``None``, ``"left_arena"`` or ``"collision"``).

    Every argument is checked up front: a value outside its range raises a
    ``ValueError`` naming the parameter and the range.

    Args:
        scenario: preset name (see :func:`uhs_gym.list_scenarios`) or a
            :class:`~uhs_gym.Scenario`.
        scenario_seed, scenario_kwargs: seed (integer >= 0) and parameters of the
            preset's generator.
        randomize_field: draw a new landmark field from ``self.np_random`` at every reset
            (presets only).
        sensor_range: (0, 1e4] m; fov_deg: (0, 360]; detection_prob: (0, 1];
            clutter_rate: [0, 1000] per scan — override the scenario's laser.
        motion_noise, sensor_noise: override the world's noise models (scales in
            [0, 1000]).
        dt: control period [s], in [1e-4, 1]. sensor_period: laser period [s], a
            multiple of ``dt``, at most 60 s.
        max_detections: ``K_max`` in [1, 10000], override the scenario's.
        expose_ids: include true landmark ids in the observation.
        action_mode: ``"speed"`` or ``"accel"``.
        arena: ``(xmin, xmax, ymin, ymax)`` [m], override the scenario's.
        collision_radius: [m] in [0, 100], 0 disables collisions; no landmark may lie
            within it of the start pose.
        vehicle: :class:`~uhs_gym.VehicleParams`.
        max_steps: truncate after this many steps (at most 1e9); ``None`` = scenario time
            budget.
        discovery_reward, crash_penalty: reward weights in [-1e6, 1e6]; control_cost: in
            [0, 1e6].
        render_mode: ``None``, ``"human"`` or ``"rgb_array"``.

    The raw env refuses ``step`` before ``reset`` and after a termination (leaving the
    arena, a collision) with a ``RuntimeError``; ``reset`` starts a new episode.

    Example:
        >>> import gymnasium as gym, uhs_gym
        >>> env = gym.make("CarLikeSLAM-v0", scenario="loop")
        >>> obs, info = env.reset(seed=0)
        >>> sorted(obs)
        ['bearings', 'ids', 'mask', 'odometry', 'ranges', 'scan']
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 40}

    def __init__(
        self,
        scenario: str | Scenario = "loop",
        *,
        scenario_seed: int = 0,
        scenario_kwargs: dict[str, Any] | None = None,
        randomize_field: bool = False,
        sensor_range: float | None = None,
        fov_deg: float | None = None,
        detection_prob: float | None = None,
        clutter_rate: float | None = None,
        motion_noise: NoiseModel | None = None,
        sensor_noise: NoiseModel | None = None,
        dt: float = 0.025,
        sensor_period: float = 0.2,
        max_detections: int | None = None,
        expose_ids: bool = True,
        action_mode: str = "speed",
        arena: tuple[float, float, float, float] | None = None,
        collision_radius: float = 0.5,
        vehicle: VehicleParams | None = None,
        max_steps: int | None = None,
        discovery_reward: float = 1.0,
        crash_penalty: float = 10.0,
        control_cost: float = 1e-3,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            check_choice("render_mode", render_mode, self.metadata["render_modes"])
        self.render_mode = render_mode
        check_int("scenario_seed", scenario_seed, minimum=0)
        if scenario_kwargs is not None and not isinstance(scenario_kwargs, dict):
            raise ValueError(f"scenario_kwargs must be a dict or None, got {scenario_kwargs!r}")
        self._scenario_spec = scenario
        self._scenario_kwargs = dict(scenario_kwargs or {})
        if randomize_field and isinstance(scenario, Scenario):
            raise ValueError("randomize_field=True needs a preset name for scenario, "
                             "not a Scenario object")
        self.randomize_field = bool(randomize_field)
        base = make_scenario(scenario, seed=scenario_seed, **self._scenario_kwargs)

        # --- validated configuration (errors name the parameter)
        sensor = base.sensor
        overrides = {k: v for k, v in dict(max_range=sensor_range, fov_deg=fov_deg,
                                           detection_prob=detection_prob,
                                           clutter_rate=clutter_rate).items() if v is not None}
        if overrides:
            try:
                sensor = SensorParams(**{**sensor.__dict__, **overrides})
            except ValueError as exc:  # rename max_range -> sensor_range for the user
                raise ValueError(str(exc).replace("max_range", "sensor_range")) from None
        self.sensor = sensor
        self.motion_noise = check_noise("motion_noise", motion_noise or base.motion_noise)
        self.sensor_noise = check_noise("sensor_noise", sensor_noise or base.sensor_noise)
        self.dt = check_range("dt", dt, MIN_DT, MAX_DT)
        check_positive("sensor_period", sensor_period, maximum=MAX_SENSOR_PERIOD)
        ratio = sensor_period / dt
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"sensor_period must be a positive multiple of dt={dt}, "
                             f"got {sensor_period!r}")
        self.sensor_period = float(sensor_period)
        self.steps_per_scan = int(round(ratio))
        self.max_detections = check_int(
            "max_detections", base.max_detections if max_detections is None else max_detections,
            minimum=1, maximum=MAX_DETECTIONS)
        self.expose_ids = bool(expose_ids)
        self.action_mode = check_choice("action_mode", action_mode, ACTION_MODES)
        self.collision_radius = check_positive("collision_radius", collision_radius,
                                               allow_zero=True, maximum=100.0)
        if vehicle is None:
            vehicle = VehicleParams()
        elif not isinstance(vehicle, VehicleParams):
            raise ValueError(f"vehicle must be a VehicleParams, got {vehicle!r}")
        elif vehicle.model != "carlike":
            raise ValueError(f"vehicle.model must be 'carlike' for CarLikeSLAM-v0, got "
                             f"{vehicle.model!r} (the unicycle model is for replaying data)")
        self.vehicle = vehicle
        if max_steps is not None:
            check_int("max_steps", max_steps, minimum=1, maximum=10**9)
        self._max_steps_arg = max_steps
        self.discovery_reward = check_range("discovery_reward", discovery_reward, -1e6, 1e6)
        self.crash_penalty = check_range("crash_penalty", crash_penalty, -1e6, 1e6)
        self.control_cost = check_positive("control_cost", control_cost, allow_zero=True,
                                           maximum=1e6)
        self._arena_arg = arena
        self._set_scenario(base)

        # --- spaces: fixed shapes, 1-D float32 (what SB3 accepts without warnings)
        # Measurements saturate at finite bounds, as real sensors do: odometry at
        # +-(4 v_max + 10) m/s and +-pi rad, ranges at [0, 2 max_range + 10] m.
        k = self.max_detections
        f32 = np.float32
        self._odo_bound = 4.0 * self.vehicle.max_speed + 10.0
        self._range_bound = 2.0 * self.sensor.max_range + 10.0
        obs_spaces = {
            "odometry": spaces.Box(np.array([-self._odo_bound, -np.pi], f32),
                                   np.array([self._odo_bound, np.pi], f32), (2,), f32),
            "scan": spaces.Box(0.0, 1.0, (1,), f32),
            "ranges": spaces.Box(0.0, self._range_bound, (k,), f32),
            "bearings": spaces.Box(-np.pi, np.pi, (k,), f32),
            "mask": spaces.Box(0.0, 1.0, (k,), f32),
        }
        if self.expose_ids:
            obs_spaces["ids"] = spaces.Box(-1.0, float(max(self.n_landmarks - 1, 0)), (k,), f32)
        self.observation_space = spaces.Dict(obs_spaces)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), f32)

        self._renderer: Renderer | None = None
        self._layers: dict[str, RenderLayer] = {}
        self._path: list[tuple[float, float]] = []
        self._last_detections = np.empty((0, 2))
        self._steps = 0
        # the observation's arrays, laid out in one buffer copied afresh every step
        self._obs_template = np.zeros(3 + (4 if self.expose_ids else 3) * k, np.float32)
        if self.expose_ids:
            self._obs_template[3 + 3 * k:] = -1.0
        self._detected_template = np.full(k, NO_DETECTION, dtype=np.int64)

    # ------------------------------------------------------------------ configuration

    def _set_scenario(self, scen: Scenario) -> None:
        if self._arena_arg is not None:
            scen = scen.with_(arena=self._arena_arg)  # validated by Scenario
        if scen.n_landmarks and self.collision_radius > 0:
            d = np.hypot(*(scen.landmarks - scen.start_pose[:2]).T)
            if d.min() <= self.collision_radius:
                i = int(np.argmin(d))
                raise ValueError(
                    f"scenario landmark {i} at {scen.landmarks[i].tolist()} lies within "
                    f"collision_radius={self.collision_radius} m of the start pose "
                    f"{scen.start_pose[:2].tolist()}: the episode would end at once; move it "
                    "or lower collision_radius")
        self.scenario = scen
        self.arena = scen.arena
        self.n_landmarks = scen.n_landmarks
        self.world = World(scen.landmarks, self.vehicle, self.sensor, self.motion_noise,
                           self.sensor_noise, self.max_detections, self.collision_radius)
        self.max_steps = (self._max_steps_arg if self._max_steps_arg is not None
                          else int(math.ceil(scen.budget_seconds / self.dt)))
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def true_pose(self) -> np.ndarray:
        """Current true pose ``(x, y, phi)`` (a copy)."""
        return self.world.pose

    @property
    def landmarks(self) -> np.ndarray:
        """True landmark positions ``(L, 2)`` (read-only)."""
        return self.world.landmarks

    @property
    def seen(self) -> np.ndarray:
        """``(L,)`` bool: which true landmarks were detected since the reset (a copy;
        ground truth, for metrics)."""
        self._require_reset()
        return self._seen.copy()

    # ------------------------------------------------------------------ Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options`` (all optional): ``start_pose`` — ``(x, y, phi)``
        [m, m, rad] to start from instead of the scenario's, inside the arena and farther
        than ``collision_radius`` from every landmark. Another key, or options that are
        not a dict, raise a ``ValueError`` (and change nothing)."""
        start = self._reset_options(options)
        super().reset(seed=seed)
        if self.randomize_field:
            field_seed = int(self.np_random.integers(2**31 - 1))
            self._set_scenario(make_scenario(self._scenario_spec, seed=field_seed,
                                             **self._scenario_kwargs))
        self.world.reset(self.scenario.start_pose if start is None else start)
        self._seen = np.zeros(self.n_landmarks, dtype=bool)
        self._n_seen = 0
        self._ended: str | None = None
        self._steps = 0
        self._path = [(self.world.x, self.world.y)] if self.render_mode is not None else []
        self._last_detections = np.empty((0, 2))
        self._layers.clear()
        obs = self._observation((0.0, 0.0), None)
        info = self._info(None, 0, None)
        if self.render_mode == "human":
            self.render()
        return obs, info

    #: the keys ``reset(options=...)`` takes
    RESET_OPTIONS = ("start_pose",)

    def _reset_options(self, options) -> np.ndarray | None:
        """The start pose ``reset(options)`` asks for (``None``: the scenario's)."""
        if options is None:
            return None
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict (keys {list(self.RESET_OPTIONS)}) or "
                             f"None, got {type(options).__name__}")
        unknown = sorted(set(options) - set(self.RESET_OPTIONS))
        if unknown:
            raise ValueError(f"options: unknown keys {unknown}; CarLikeSLAM-v0's reset takes "
                             f"{list(self.RESET_OPTIONS)}")
        if "start_pose" not in options:
            return None
        start = as_float_array("options['start_pose']", options["start_pose"], (3,))
        xmin, xmax, ymin, ymax = self.arena
        if not (xmin < start[0] < xmax and ymin < start[1] < ymax):
            raise ValueError(f"options['start_pose'] {start.tolist()} lies outside the arena "
                             f"{self.arena}")
        if self.collision_radius > 0 and self.n_landmarks:
            d = np.hypot(*(self.scenario.landmarks - start[:2]).T).min()
            if d <= self.collision_radius:
                raise ValueError(f"options['start_pose'] {start.tolist()} lies {d:.3g} m from "
                                 f"a landmark, within collision_radius {self.collision_radius}")
        return start

    def _require_reset(self) -> None:
        if not hasattr(self, "_seen"):
            raise RuntimeError("call reset() before step() or reading episode state")

    def step(self, action):
        self._require_reset()
        if self._ended is not None:
            raise RuntimeError(f"the episode has terminated ({self._ended}); call reset() "
                               "before stepping again")
        action = np.asarray(action)
        if action.dtype.kind not in "iuf":  # strings, booleans, complex: refused
            raise ValueError(f"action must be 2 real numbers, got {action!r}")
        if action.shape != (2,):
            raise ValueError(f"action must have shape (2,), got {action.shape}")
        a0, a1 = float(action[0]), float(action[1])
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"action must be finite, got {action!r}")
        a0 = 1.0 if a0 > 1.0 else (-1.0 if a0 < -1.0 else a0)
        a1 = 1.0 if a1 > 1.0 else (-1.0 if a1 < -1.0 else a1)
        world, veh, dt = self.world, self.vehicle, self.dt
        if self.action_mode == "speed":
            speed_cmd = 0.5 * (a0 + 1.0) * veh.max_speed
            steer_cmd = a1 * veh.max_steer
        else:
            speed_cmd = world.speed + a0 * veh.max_accel * dt
            steer_cmd = world.steer + a1 * veh.max_steer_rate * dt
        world.apply_control(speed_cmd, steer_cmd, dt)
        odo = world.odometry(self.np_random)
        self._steps += 1
        scan = None
        new = 0
        if self._steps % self.steps_per_scan == 0:
            scan = world.scan(self.np_random)
            ids = scan.ids[scan.ids >= 0]
            if ids.size:
                fresh = ids[~self._seen[ids]]
                if fresh.size:
                    fresh = np.unique(fresh)
                    self._seen[fresh] = True
                    new = int(fresh.size)
                    self._n_seen += new
            if self.render_mode is not None:
                self._last_detections = self._detection_points(scan)
        reward = self.discovery_reward * new - self.control_cost * (a0 * a0 + a1 * a1)
        event = None
        x, y = world.x, world.y
        xmin, xmax, ymin, ymax = self.arena
        if not (xmin <= x <= xmax and ymin <= y <= ymax):
            event = "left_arena"
        elif world.collides():
            event = "collision"
        terminated = event is not None
        if terminated:
            reward -= self.crash_penalty
            self._ended = event
        truncated = self._steps >= self.max_steps and not terminated
        if self.render_mode is not None:
            self._path.append((x, y))
        obs = self._observation(odo, scan)
        info = self._info(scan.ids if scan is not None else None, new,
                          event)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _observation(self, odo, scan) -> dict[str, np.ndarray]:
        k = self.max_detections
        # one fresh buffer holds every array of the observation (views into it), so an
        # observation a caller keeps is never overwritten
        buf = self._obs_template.copy()  # zeros, and ids -1 (the empty slots)
        ob = self._odo_bound
        v, a = odo
        buf[0] = ob if v > ob else (-ob if v < -ob else v)
        buf[1] = math.pi if a > math.pi else (-math.pi if a < -math.pi else a)
        ranges, bearings, mask = buf[3: 3 + k], buf[3 + k: 3 + 2 * k], buf[3 + 2 * k: 3 + 3 * k]
        obs = {"odometry": buf[0:2], "scan": buf[2:3], "ranges": ranges,
               "bearings": bearings, "mask": mask}
        if self.expose_ids:
            ids = buf[3 + 3 * k:]
            obs["ids"] = ids
        if scan is not None:
            buf[2] = 1.0
            n = scan.z.shape[0]
            if n:
                np.clip(scan.z[:, 0], 0.0, self._range_bound, out=ranges[:n], casting="unsafe")
                # float32 rounding may push a bearing just past +-pi; keep it in the space
                np.clip(scan.z[:, 1], -np.pi, np.pi, out=bearings[:n], casting="unsafe")
                mask[:n] = 1.0
                if self.expose_ids:
                    ids[:n] = scan.ids
        return obs

    def _info(self, ids: np.ndarray | None, new: int, event: str | None) -> dict[str, Any]:
        w = self.world
        n = 0 if ids is None else len(ids)
        # fresh arrays every step: callers keep infos (Gymnasium's checker insists)
        detected = self._detected_template.copy()
        if n:
            detected[:n] = ids
        return {
            "true_pose": np.array([w.x, w.y, w.phi]),
            "true_landmarks": w.landmarks.copy(),
            "scan": ids is not None,
            "n_detected": n,
            "detected_ids": detected,
            "new_landmarks": new,
            "n_seen": self._n_seen,
            "time": self._steps * self.dt,
            "event": event,
        }

    # ------------------------------------------------------------------ rendering

    def _detection_points(self, scan) -> np.ndarray:
        w = self.world
        ang = w.phi + scan.z[:, 1]
        return np.stack([w.x + scan.z[:, 0] * np.cos(ang), w.y + scan.z[:, 0] * np.sin(ang)], 1)

    def set_render_layer(self, name: str, layer: RenderLayer | None) -> None:
        """Add, replace (or with ``None`` remove) a drawing layer, e.g. a filter's estimate."""
        if layer is None:
            self._layers.pop(name, None)
        elif not isinstance(layer, RenderLayer):
            raise ValueError(f"layer must be a RenderLayer or None, got {layer!r}")
        else:
            self._layers[name] = layer

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode="
                            "'rgb_array' or 'human' to gym.make")
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.arena)
        self._renderer.draw(
            self.world,
            true_path=np.array(self._path) if len(self._path) > 1 else None,
            waypoints=self.scenario.waypoints,
            detections=self._last_detections,
            seen=self._seen if hasattr(self, "_seen") else None,
            layers=self._layers,
            caption=f"{self.scenario.name}  t={self._steps * self.dt:.1f}s  "
                    f"seen {getattr(self, '_n_seen', 0)}/{self.n_landmarks}",
        )
        if self.render_mode == "human":
            self._renderer.show(self.metadata["render_fps"])
            return None
        return self._renderer.frame()

    def save_frame(self, path: str) -> None:
        """Draw the current state and write it to ``path`` as PNG."""
        if self._renderer is None:
            self._renderer = Renderer(self.arena)
        mode = self.render_mode
        self.render_mode = mode or "rgb_array"
        try:
            if mode != "human":
                self.render()
        finally:
            self.render_mode = mode
        self._renderer.save_png(path)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
