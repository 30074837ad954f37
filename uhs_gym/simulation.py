"""Ground-truth simulation: the car, its steering dynamics and the laser scan.

Pure simulation, no drawing and no Gymnasium: :class:`World` advances the true state
with the car-like model and produces noisy odometry and detections, drawing every
random number from the generator it is handed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uhs_gym.geometry import wrap_angle
from uhs_gym.models.noise import NoiseModel
from uhs_gym.models.sensor import SensorParams
from uhs_gym.models.vehicle import VehicleParams, motion_scalar


@dataclass
class Scan:
    """One laser scan: ``K <= K_max`` detections sorted by range.

    ``z`` ``(K, 2)`` noisy (range [m], bearing [rad]); ``ids`` ``(K,)`` true landmark
    index, ``-1`` for clutter.
    """

    z: np.ndarray
    ids: np.ndarray


def missed_and_clutter(rng: np.random.Generator, sensor: SensorParams, idx: np.ndarray,
                       r: np.ndarray, b: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A scan's random part after its geometry: each landmark in view ``idx`` (range
    ``r`` [m], bearing ``b`` [rad]) detected with ``sensor.detection_prob``, then Poisson
    clutter (id -1) uniform over the footprint's area, drawn from ``rng`` in this order."""
    if sensor.detection_prob < 1.0 and idx.size:
        keep = rng.random(idx.size) < sensor.detection_prob
        idx, r, b = idx[keep], r[keep], b[keep]
    if sensor.clutter_rate > 0.0:
        n_c = int(rng.poisson(sensor.clutter_rate))
        if n_c:
            # uniform over the footprint's area (annular sector)
            u = rng.random((2, n_c))
            r_lo2 = sensor.min_range**2
            rc = np.sqrt(r_lo2 + u[0] * (sensor.max_range**2 - r_lo2))
            half = math.pi if sensor.fov_deg >= 360.0 else math.radians(sensor.fov_deg) / 2.0
            bc = (2.0 * u[1] - 1.0) * half
            idx = np.concatenate([idx, np.full(n_c, -1)])
            r = np.concatenate([r, rc])
            b = np.concatenate([b, bc])
    return idx, r, b


class World:
    """True state of one car among fixed point landmarks.

    Args:
        landmarks: ``(L, 2)`` positions [m] (kept read-only).
        vehicle: car geometry and limits.
        sensor: laser settings.
        motion_noise: noise added to the odometry the car reports (not to its motion).
        sensor_noise: noise added to each detection's (range, bearing).
        max_detections: at most this many detections per scan, nearest first.
        collision_radius: closer than this to a landmark is a collision [m]; 0 disables.
    """

    def __init__(self, landmarks: np.ndarray, vehicle: VehicleParams, sensor: SensorParams,
                 motion_noise: NoiseModel, sensor_noise: NoiseModel, max_detections: int,
                 collision_radius: float) -> None:
        self.landmarks = np.array(landmarks, dtype=float)
        self.landmarks.setflags(write=False)
        self._lx = np.ascontiguousarray(self.landmarks[:, 0])
        self._ly = np.ascontiguousarray(self.landmarks[:, 1])
        self.vehicle = vehicle
        self.sensor = sensor
        self.motion_noise = motion_noise
        self.sensor_noise = sensor_noise
        self._sensor_noise_zero = sensor_noise.is_zero  # models are frozen: once
        self.max_detections = max_detections
        self.collision_radius = collision_radius
        self._motion_sigma = None
        if type(motion_noise).__name__ == "Gaussian":
            # fast path: two scalar normals per step instead of a generic array draw
            self._motion_sigma = (float(motion_noise.sigma[0]), float(motion_noise.sigma[1]))
        self._max_r2 = sensor.max_range**2
        self._min_r2 = sensor.min_range**2
        self._half_fov = math.radians(sensor.fov_deg) / 2.0
        self._full_fov = sensor.fov_deg >= 360.0
        self.reset(np.zeros(3))

    def reset(self, pose: np.ndarray) -> None:
        self.x, self.y, self.phi = (float(v) for v in pose)
        self.speed = 0.0  # encoder speed v_e [m/s]
        self.steer = 0.0  # steering angle alpha [rad]
        self._safe_centre = (self.x, self.y)
        self._safe_radius = -1.0  # forces a full check on the first call

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.x, self.y, self.phi])

    def apply_control(self, speed_cmd: float, steer_cmd: float, dt: float) -> None:
        """Set speed and steer toward ``steer_cmd`` within the vehicle's limits, then move."""
        veh = self.vehicle
        self.speed = min(max(speed_cmd, 0.0), veh.max_speed)
        max_step = veh.max_steer_rate * dt
        delta = min(max(steer_cmd - self.steer, -max_step), max_step)
        self.steer = min(max(self.steer + delta, -veh.max_steer), veh.max_steer)
        self.x, self.y, self.phi = motion_scalar(
            self.x, self.y, self.phi, self.speed, self.steer, dt, veh)

    def odometry(self, rng: np.random.Generator) -> tuple[float, float]:
        """The encoder's measured ``(v_e, alpha)``: true control plus motion noise."""
        if self._motion_sigma is not None:
            sv, sa = self._motion_sigma
            if sv == 0.0 and sa == 0.0:
                return self.speed, self.steer
            n = rng.standard_normal(2)
            return self.speed + sv * float(n[0]), self.steer + sa * float(n[1])
        n = self.motion_noise.sample(rng)
        return self.speed + float(n[0]), self.steer + float(n[1])

    def scan(self, rng: np.random.Generator) -> Scan:
        """Detect landmarks in range and field of view, with detection probability,
        Poisson clutter and sensor noise; the nearest ``max_detections`` are kept."""
        sensor = self.sensor
        dx = self._lx - self.x
        dy = self._ly - self.y
        d2 = dx * dx + dy * dy
        inside = d2 <= self._max_r2
        if self._min_r2 > 0:
            inside &= d2 >= self._min_r2
        idx = np.flatnonzero(inside)
        r = np.sqrt(d2[idx])
        b = wrap_angle(np.arctan2(dy[idx], dx[idx]) - self.phi)
        if not self._full_fov:
            keep = np.abs(b) <= self._half_fov
            idx, r, b = idx[keep], r[keep], b[keep]
        idx, r, b = missed_and_clutter(rng, sensor, idx, r, b)
        order = np.argsort(r, kind="stable")[: self.max_detections]
        z = np.stack([r[order], b[order]], axis=1)
        if z.shape[0] and not self._sensor_noise_zero:
            z += self.sensor_noise.sample(rng, z.shape[0])
            z[:, 1] = wrap_angle(z[:, 1])
        return Scan(z=z, ids=idx[order])

    def collides(self) -> bool:
        """Whether the car is within ``collision_radius`` of a landmark.

        Remembers the clearance ``d`` to the nearest landmark at the last full check; no
        collision is possible until the car has moved ``d - collision_radius`` from that
        spot, so the full (vectorised) check runs only every few metres.
        """
        if self.collision_radius <= 0.0 or self._lx.size == 0:
            return False
        cx, cy = self._safe_centre
        if math.hypot(self.x - cx, self.y - cy) < self._safe_radius:
            return False
        dx, dy = self._lx - self.x, self._ly - self.y
        clearance = math.sqrt(float(np.min(dx * dx + dy * dy)))
        self._safe_centre = (self.x, self.y)
        self._safe_radius = clearance - self.collision_radius
        return self._safe_radius < 0.0
