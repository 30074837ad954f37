"""``BatchedWorlds``: B ``CarLikeSLAM-v0`` worlds stepped together in numpy.

The simulation core of the natively batched vector env
(:class:`~uhs_gym.envs.carlike_slam_vector.CarLikeSLAMVectorEnv`) and of the batched
belief env in ``filters``. Each world keeps its own :class:`CarLikeSLAMEnv` for what
happens at a reset (argument checks, the landmark field drawn from the reset seed, the
start pose, the generator ``np_random``); a step moves every world at once — motion,
detection, sensor noise, rewards and events are array operations over the batch. Each
world draws its noise from its own env's generator in the order the single env draws
it, so world ``i`` reproduces ``CarLikeSLAMEnv`` reset with the same seed and given the
same actions (to round-off; the tests hold it to 1e-9).

Odometry noise is drawn a scan cycle at a time (one generator call per world per
laser period rather than per control step); a world whose episode ends mid-cycle has
its generator rewound to the single env's position, so autoresets stay in step too.
Rendering is off: ``render_mode`` must be ``None``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from uhs_gym.envs.carlike_slam import NO_DETECTION, CarLikeSLAMEnv
from uhs_gym.geometry import wrap_angle
from uhs_gym.models.noise import Gaussian
from uhs_gym.models.vehicle import motion
from uhs_gym.simulation import missed_and_clutter
from uhs_gym.validation import check_int

#: coordinates of a padding landmark (worlds with fewer landmarks than the batch's most):
#: far enough never to be detected or hit, finite so that no arithmetic warns
_FAR = 1e9
#: ``event`` codes of :meth:`BatchedWorlds.step` (index into :data:`EVENTS`)
EVENTS = (None, "left_arena", "collision")


class BatchedWorlds:
    """``num_envs`` worlds of ``CarLikeSLAM-v0``, all made with ``env_kwargs``.

    State arrays (one row per world): :attr:`pose` ``(B, 3)`` [m, m, rad], :attr:`speed`
    and :attr:`steer` ``(B,)`` (encoder speed [m/s], steering angle [rad]),
    :attr:`steps` ``(B,)``, :attr:`landmarks` ``(B, L, 2)`` (padded with far points
    where a world has fewer; :attr:`n_landmarks` ``(B,)`` says how many are real),
    :attr:`seen` ``(B, L)`` and :attr:`ended` ``(B,)`` (the world terminated and needs
    a reset).

    Args:
        num_envs: B, in [1, 100000].
        **env_kwargs: ``CarLikeSLAMEnv``'s arguments, checked by it (``render_mode``
            must be ``None``).
    """

    def __init__(self, num_envs: int, **env_kwargs: Any) -> None:
        self.num_envs = check_int("num_envs", num_envs, minimum=1, maximum=100_000)
        if env_kwargs.get("render_mode") is not None:
            raise ValueError(f"render_mode must be None for the batched env (rendering is "
                             f"off), got {env_kwargs['render_mode']!r}; use "
                             "vectorization_mode='sync' to render")
        self.envs = [CarLikeSLAMEnv(**env_kwargs) for _ in range(self.num_envs)]
        e0 = self.envs[0]
        self.template = e0
        self.vehicle, self.sensor = e0.vehicle, e0.sensor
        self.dt, self.steps_per_scan = e0.dt, e0.steps_per_scan
        self.max_detections = e0.max_detections
        self.expose_ids = e0.expose_ids
        self.action_mode = e0.action_mode
        self.collision_radius = e0.collision_radius
        self.motion_noise, self.sensor_noise = e0.motion_noise, e0.sensor_noise
        self.discovery_reward, self.crash_penalty = e0.discovery_reward, e0.crash_penalty
        self.control_cost = e0.control_cost
        self.observation_space = e0.observation_space
        self.action_space = e0.action_space
        self._odo_bound = np.float64(e0._odo_bound)
        self._range_bound = e0._range_bound
        self._gaussian_odometry = type(self.motion_noise) is Gaussian
        self._motion_sigma = np.asarray(self.motion_noise.sigma, dtype=float) \
            if self._gaussian_odometry else None
        self._no_motion_noise = bool(self._gaussian_odometry and
                                     np.all(self._motion_sigma == 0.0))
        self._plain_scan = self.sensor.detection_prob >= 1.0 and self.sensor.clutter_rate <= 0.0
        b = self.num_envs
        self.pose = np.zeros((b, 3))
        self.speed = np.zeros(b)
        self.steer = np.zeros(b)
        self.steps = np.zeros(b, dtype=np.int64)
        self.max_steps = np.zeros(b, dtype=np.int64)
        self.ended = np.ones(b, dtype=bool)
        self.arena = np.zeros((b, 4))
        self.n_seen = np.zeros(b, dtype=np.int64)
        self.n_landmarks = np.zeros(b, dtype=np.int64)
        self.landmarks = np.full((b, 0, 2), _FAR)
        self.seen = np.zeros((b, 0), dtype=bool)
        self._safe_centre = np.zeros((b, 2))
        self._safe_radius = np.full(b, -1.0)
        # the odometry noise of the current scan cycle, per world
        spc = self.steps_per_scan
        self._odo_noise = np.zeros((b, spc, 2))
        self._drawn = np.zeros(b, dtype=np.int64)  # pairs drawn for this cycle
        self._used = np.zeros(b, dtype=np.int64)   # pairs used
        self._state_before: list[dict | None] = [None] * b
        self.has_reset = np.zeros(b, dtype=bool)
        #: each world's generator (its env's ``np_random``, taken again at every reset)
        self._gens: list[np.random.Generator | None] = [None] * b

    # ------------------------------------------------------------------ reset

    def reset(self, index: int, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset world ``index`` as ``CarLikeSLAMEnv.reset(seed=..., options=...)`` would
        (same checks, same field and generator); returns that env's observation and
        info. A ``ValueError`` leaves the world as it was."""
        env = self.envs[index]
        obs, info = env.reset(seed=seed, options=options)
        self._gens[index] = env.np_random
        lm = env.landmarks
        n = lm.shape[0]
        if n > self.landmarks.shape[1]:  # a world with more landmarks: widen the padding
            grow = n - self.landmarks.shape[1]
            self.landmarks = np.concatenate(
                [self.landmarks, np.full((self.num_envs, grow, 2), _FAR)], axis=1)
            self.seen = np.concatenate(
                [self.seen, np.zeros((self.num_envs, grow), dtype=bool)], axis=1)
        self.landmarks[index, :n] = lm
        self.landmarks[index, n:] = _FAR
        self.seen[index] = False
        self.n_landmarks[index] = n
        w = env.world
        self.pose[index] = (w.x, w.y, w.phi)
        self.speed[index] = self.steer[index] = 0.0
        self.steps[index] = 0
        self.max_steps[index] = env.max_steps
        self.arena[index] = env.arena
        self.n_seen[index] = 0
        self.ended[index] = False
        self.has_reset[index] = True
        self._safe_centre[index] = (w.x, w.y)
        self._safe_radius[index] = -1.0
        self._drawn[index] = self._used[index] = 0
        self._state_before[index] = None
        return obs, info

    # ------------------------------------------------------------------ step

    def check_actions(self, actions) -> np.ndarray:
        """``(B, 2)`` finite real actions as float64 (a ``ValueError`` otherwise)."""
        a = np.asarray(actions)
        if a.dtype.kind not in "iuf":
            raise ValueError(f"actions must be real numbers, got dtype {a.dtype}")
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        a = a.astype(np.float64)
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise ValueError(f"actions must be finite; env(s) {np.flatnonzero(bad).tolist()} "
                             f"got {a[bad].tolist()}")
        return a

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> dict[str, Any]:
        """Advance the worlds where ``active (B,)`` is true (default: all) by one control
        step with ``actions (B, 2)`` (checked with :meth:`check_actions` first; rows of
        inactive worlds are ignored). A world must have been reset and not have ended.

        Returns a dict of arrays over the batch: the observation's arrays (``odometry``,
        ``scan``, ``ranges``, ``bearings``, ``mask``, ``ids``), ``reward``,
        ``terminated``, ``truncated``, ``n_detected``, ``detected_ids``, ``new``,
        ``event`` (codes into :data:`EVENTS`) and ``z`` ``(B, K, 2)`` (the detections in
        float64). Rows of inactive worlds are zeros."""
        a = self.check_actions(actions)
        b = self.num_envs
        act = np.ones(b, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if act.shape != (b,):
            raise ValueError(f"active must have shape ({b},), got {act.shape}")
        if not self.has_reset[act].all():
            raise RuntimeError("call reset() on every world before stepping it")
        if self.ended[act].any():
            raise RuntimeError(f"world(s) {np.flatnonzero(act & self.ended).tolist()} have "
                               "terminated; reset them before stepping again")
        idx = np.flatnonzero(act)
        a = np.clip(a[idx], -1.0, 1.0)
        veh, dt = self.vehicle, self.dt
        if self.action_mode == "speed":
            speed_cmd = 0.5 * (a[:, 0] + 1.0) * veh.max_speed
            steer_cmd = a[:, 1] * veh.max_steer
        else:
            speed_cmd = self.speed[idx] + a[:, 0] * veh.max_accel * dt
            steer_cmd = self.steer[idx] + a[:, 1] * veh.max_steer_rate * dt
        speed = np.minimum(np.maximum(speed_cmd, 0.0), veh.max_speed)
        max_step = veh.max_steer_rate * dt
        steer0 = self.steer[idx]
        delta = np.minimum(np.maximum(steer_cmd - steer0, -max_step), max_step)
        steer = np.minimum(np.maximum(steer0 + delta, -veh.max_steer), veh.max_steer)
        pose = motion(self.pose[idx], np.stack([speed, steer], axis=1), dt, veh)
        self.speed[idx], self.steer[idx], self.pose[idx] = speed, steer, pose
        steps_before = self.steps[idx]
        odo = self._odometry(idx, steps_before, speed, steer)
        self.steps[idx] = steps = steps_before + 1

        k = self.max_detections
        out_z = np.zeros((b, k, 2))
        out_ids = np.full((b, k), -1, dtype=np.int64)
        n_det = np.zeros(b, dtype=np.int64)
        scan = np.zeros(b, dtype=bool)
        scan[idx] = steps % self.steps_per_scan == 0
        new = np.zeros(b, dtype=np.int64)
        if scan.any():
            self._scan(np.flatnonzero(scan), out_z, out_ids, n_det, new)

        x, y = pose[:, 0], pose[:, 1]
        ar = self.arena[idx]
        left = ~((ar[:, 0] <= x) & (x <= ar[:, 1]) & (ar[:, 2] <= y) & (y <= ar[:, 3]))
        hit = np.zeros(idx.size, dtype=bool)
        if self.collision_radius > 0.0 and self.landmarks.shape[1]:
            hit = self._collides(idx) & ~left
        event = np.zeros(b, dtype=np.int64)
        event[idx] = np.where(left, 1, np.where(hit, 2, 0))
        terminated = event > 0
        truncated = np.zeros(b, dtype=bool)
        truncated[idx] = (steps >= self.max_steps[idx]) & ~terminated[idx]
        reward = np.zeros(b)
        reward[idx] = (self.discovery_reward * new[idx]
                       - self.control_cost * (a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1]))
        reward[terminated] -= self.crash_penalty
        self.ended |= terminated
        ended_mid_cycle = terminated & (self._used < self._drawn)
        if ended_mid_cycle.any():
            self._rewind(np.flatnonzero(ended_mid_cycle))

        # the observation, float32 as CarLikeSLAMEnv lays it out
        odometry = np.zeros((b, 2), np.float32)
        odometry[idx, 0] = np.clip(odo[:, 0], -self._odo_bound, self._odo_bound)
        odometry[idx, 1] = np.clip(odo[:, 1], -math.pi, math.pi)
        mask = np.arange(k) < n_det[:, None]
        ranges = np.where(mask, np.clip(out_z[:, :, 0], 0.0, self._range_bound), 0.0
                          ).astype(np.float32)
        bearings = np.where(mask, np.clip(out_z[:, :, 1], -np.pi, np.pi), 0.0).astype(np.float32)
        result = {"odometry": odometry, "scan": scan.astype(np.float32)[:, None],
                  "ranges": ranges, "bearings": bearings, "mask": mask.astype(np.float32)}
        if self.expose_ids:
            result["ids"] = np.where(mask, out_ids, -1).astype(np.float32)
        detected = np.where(mask, out_ids, NO_DETECTION)
        result.update(reward=reward, terminated=terminated, truncated=truncated,
                      n_detected=n_det, detected_ids=detected, new=new, event=event,
                      z=out_z, active=act)
        return result

    def _odometry(self, idx: np.ndarray, steps_before: np.ndarray, speed: np.ndarray,
                  steer: np.ndarray) -> np.ndarray:
        """Measured ``(v_e, alpha)`` of the stepping worlds ``idx``: the true control
        plus the motion noise, drawn from each world's generator in its env's order."""
        out = np.stack([speed, steer], axis=1)
        if self._no_motion_noise:
            return out
        if not self._gaussian_odometry:  # a generic model: one draw per step, as the env
            noise = self.motion_noise
            for j, i in enumerate(idx.tolist()):
                out[j] += noise.sample(self._gens[i])
            return out
        spc = self.steps_per_scan
        refill = idx[self._used[idx] >= self._drawn[idx]]
        if refill.size:
            to_scan = spc - self.steps[refill] % spc
            left = self.max_steps[refill] - self.steps[refill]
            # a truncated episode stepped on (the single env allows it) draws whole cycles
            pairs = np.where(left > 0, np.minimum(to_scan, left), to_scan)
            gens, bufs, states = self._gens, self._odo_noise, self._state_before
            for i, p in zip(refill.tolist(), pairs.tolist(), strict=True):
                g = gens[i]
                states[i] = g.bit_generator.state
                bufs[i, :p] = g.standard_normal((p, 2))
            self._drawn[refill] = pairs
            self._used[refill] = 0
        out += self._odo_noise[idx, self._used[idx]] * self._motion_sigma
        self._used[idx] += 1
        return out

    def _rewind(self, worlds: np.ndarray) -> None:
        """Put the generators of ``worlds`` (their episodes ended mid-cycle) where the
        single env's would be: before the cycle's draw, then the pairs actually used."""
        for i in worlds.tolist():
            g = self._gens[i]
            g.bit_generator.state = self._state_before[i]
            used = int(self._used[i])
            if used:
                g.standard_normal((used, 2))
            self._drawn[i] = self._used[i] = 0

    def _scan(self, worlds: np.ndarray, out_z: np.ndarray, out_ids: np.ndarray,
              n_det: np.ndarray, new: np.ndarray) -> None:
        """Detections of the scanning ``worlds`` into the output rows (nearest first, at
        most ``K``), with sensor noise; marks first detections in :attr:`seen`."""
        sensor = self.sensor
        p = self.pose[worlds]
        lm = self.landmarks[worlds]
        dx = lm[:, :, 0] - p[:, 0:1]
        dy = lm[:, :, 1] - p[:, 1:2]
        d2 = dx * dx + dy * dy
        inside = d2 <= sensor.max_range**2
        if sensor.min_range > 0:
            inside &= d2 >= sensor.min_range**2
        r = np.sqrt(d2)
        bearing = wrap_angle(np.arctan2(dy, dx) - p[:, 2:3])
        if sensor.fov_deg < 360.0:
            inside &= np.abs(bearing) <= math.radians(sensor.fov_deg) / 2.0
        k = self.max_detections
        if not self._plain_scan:  # detection draws and clutter: each world as its env
            self._scan_each(worlds, inside, r, bearing, out_z, out_ids, n_det)
        else:
            key = np.where(inside, r, np.inf)
            order = np.argsort(key, axis=1, kind="stable")[:, :k]
            count = np.minimum(inside.sum(axis=1), k)
            rows = np.arange(worlds.size)[:, None]
            out_z[worlds, :order.shape[1], 0] = r[rows, order]
            out_z[worlds, :order.shape[1], 1] = bearing[rows, order]
            out_ids[worlds, :order.shape[1]] = order
            n_det[worlds] = count
            if not self.sensor_noise.is_zero:
                gens = self._gens
                if type(self.sensor_noise) is Gaussian:
                    # Gaussian.sample's own draw, without its per-call checks
                    sigma = self.sensor_noise.sigma
                    for i, c in zip(worlds.tolist(), count.tolist(), strict=True):
                        if c:
                            out_z[i, :c] += gens[i].standard_normal((c, 2)) * sigma
                else:
                    noise = self.sensor_noise
                    for i, c in zip(worlds.tolist(), count.tolist(), strict=True):
                        if c:
                            out_z[i, :c] += noise.sample(gens[i], c)
        if not self.sensor_noise.is_zero:
            out_z[worlds, :, 1] = wrap_angle(out_z[worlds, :, 1])
        valid = (np.arange(k) < n_det[worlds, None]) & (out_ids[worlds] >= 0)
        ids = np.where(valid, out_ids[worlds], 0)
        rows = np.arange(worlds.size)[:, None]
        hit = np.zeros((worlds.size, self.landmarks.shape[1]), dtype=bool)
        hit[np.broadcast_to(rows, ids.shape)[valid], ids[valid]] = True
        fresh = hit & ~self.seen[worlds]
        new[worlds] = fresh.sum(axis=1)
        self.seen[worlds] |= hit
        self.n_seen[worlds] += new[worlds]

    def _scan_each(self, worlds, inside, r, bearing, out_z, out_ids, n_det) -> None:
        """:meth:`World.scan`'s draws (detection probability, clutter, noise), per world."""
        k = self.max_detections
        for j, i in enumerate(worlds.tolist()):
            g = self._gens[i]
            sel = np.flatnonzero(inside[j])
            sel, rr, bb = missed_and_clutter(g, self.sensor, sel, r[j, sel], bearing[j, sel])
            order = np.argsort(rr, kind="stable")[:k]
            c = order.size
            z = np.stack([rr[order], bb[order]], axis=1)
            if c and not self.sensor_noise.is_zero:
                z += self.sensor_noise.sample(g, c)
            out_z[i, :c] = z
            out_ids[i, :c] = sel[order]
            n_det[i] = c

    def _collides(self, idx: np.ndarray) -> np.ndarray:
        """``(len(idx),)``: worlds within ``collision_radius`` of a landmark. As
        :meth:`World.collides`, a world is checked only once it has left the disc around
        its last full check in which no landmark can be reached."""
        p = self.pose[idx, :2]
        moved = np.hypot(*(p - self._safe_centre[idx]).T) >= self._safe_radius[idx]
        out = np.zeros(idx.size, dtype=bool)
        if moved.any():
            check = idx[moved]
            d = self.landmarks[check] - self.pose[check, None, :2]
            clearance = np.sqrt(np.min(np.einsum("blc,blc->bl", d, d), axis=1))
            self._safe_centre[check] = self.pose[check, :2]
            self._safe_radius[check] = clearance - self.collision_radius
            out[moved] = self._safe_radius[check] < 0.0
        return out

    # ------------------------------------------------------------------ views

    def world_landmarks(self, index: int) -> np.ndarray:
        """True landmarks ``(L_i, 2)`` of world ``index`` (read-only)."""
        return self.envs[index].landmarks

    def time(self) -> np.ndarray:
        """``(B,)`` episode time [s]."""
        return self.steps * self.dt
