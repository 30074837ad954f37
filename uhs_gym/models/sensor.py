"""Range/bearing laser: observation model ``h``, its inverse and their Jacobians.

DESIGN §3 / thesis §4.3. Poses are ``(..., 3)`` ``(x [m], y [m], phi [rad])``,
landmarks ``(..., 2)`` in metres, observations ``(..., 2)`` ``(range [m], bearing [rad])``
with the bearing relative to the heading and wrapped to ``[-pi, pi)``. All functions
broadcast over leading batch dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uhs_gym.geometry import wrap_angle
from uhs_gym.validation import check_positive, check_range

#: largest laser range [m] and clutter rate [detections per scan] accepted
MAX_RANGE = 1e4
MAX_CLUTTER_RATE = 1e3


@dataclass(frozen=True)
class SensorParams:
    """Laser settings.

    Attributes:
        max_range: detection range [m], in (0, 1e4].
        fov_deg: field of view centred on the heading [deg], in (0, 360].
        detection_prob: probability that a landmark inside the footprint is detected, (0, 1].
        clutter_rate: mean number of spurious detections per scan (Poisson), in [0, 1000].
        min_range: landmarks closer than this are not detected [m], >= 0.
    """

    max_range: float = 100.0
    fov_deg: float = 360.0
    detection_prob: float = 1.0
    clutter_rate: float = 0.0
    min_range: float = 0.0

    def __post_init__(self) -> None:
        check_positive("max_range", self.max_range, maximum=MAX_RANGE)
        check_range("fov_deg", self.fov_deg, 0.0, 360.0, low_open=True)
        check_range("detection_prob", self.detection_prob, 0.0, 1.0, low_open=True)
        check_positive("clutter_rate", self.clutter_rate, allow_zero=True,
                       maximum=MAX_CLUTTER_RATE)
        check_range("min_range", self.min_range, 0.0, self.max_range, high_open=True)

    @property
    def half_fov(self) -> float:
        """Half the field of view [rad]."""
        return np.deg2rad(self.fov_deg) / 2.0


def observe(pose: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
    """``z = h(x, m)``: range and bearing of landmarks ``(..., 2)`` seen from poses ``(..., 3)``."""
    pose = np.asarray(pose, dtype=float)
    landmarks = np.asarray(landmarks, dtype=float)
    dx = landmarks[..., 0] - pose[..., 0]
    dy = landmarks[..., 1] - pose[..., 1]
    return np.stack([np.hypot(dx, dy), wrap_angle(np.arctan2(dy, dx) - pose[..., 2])], axis=-1)


def observe_jacobians(pose: np.ndarray, landmarks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`observe`: ``H_x (..., 2, 3)`` w.r.t. the pose and ``H_m (..., 2, 2)``
    w.r.t. the landmark (eq. 4.33–4.37). Undefined when the landmark sits on the pose."""
    return observe_with_jacobians(pose, landmarks)[1:]


def observe_with_jacobians(pose, landmarks):
    """``(z, H_x, H_m)`` of :func:`observe` in one pass over the differences."""
    pose = np.asarray(pose, dtype=float)
    landmarks = np.asarray(landmarks, dtype=float)
    dx = landmarks[..., 0] - pose[..., 0]
    dy = landmarks[..., 1] - pose[..., 1]
    q = dx * dx + dy * dy
    r = np.sqrt(q)
    z = np.stack([r, wrap_angle(np.arctan2(dy, dx) - pose[..., 2])], axis=-1)
    shape = dx.shape
    hm = np.empty(shape + (2, 2))
    hm[..., 0, 0] = dx / r
    hm[..., 0, 1] = dy / r
    hm[..., 1, 0] = -dy / q
    hm[..., 1, 1] = dx / q
    hx = np.zeros(shape + (2, 3))
    hx[..., :, :2] = -hm
    hx[..., 1, 2] = -1.0
    return z, hx, hm


def inverse_observe(pose: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``m = h^-1(x, z)``: landmark positions ``(..., 2)`` from poses and observations."""
    pose = np.asarray(pose, dtype=float)
    z = np.asarray(z, dtype=float)
    ang = pose[..., 2] + z[..., 1]
    return np.stack(
        [pose[..., 0] + z[..., 0] * np.cos(ang), pose[..., 1] + z[..., 0] * np.sin(ang)], axis=-1
    )


def inverse_observe_jacobians(pose: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`inverse_observe`: ``G_x (..., 2, 3)`` and ``G_z (..., 2, 2)``."""
    pose = np.asarray(pose, dtype=float)
    z = np.asarray(z, dtype=float)
    ang = pose[..., 2] + z[..., 1]
    c, s = np.cos(ang), np.sin(ang)
    r = z[..., 0]
    shape = np.broadcast_shapes(pose.shape[:-1], z.shape[:-1])
    gx = np.zeros(shape + (2, 3))
    gx[..., 0, 0] = gx[..., 1, 1] = 1.0
    gx[..., 0, 2] = -r * s
    gx[..., 1, 2] = r * c
    gz = np.empty(shape + (2, 2))
    gz[..., 0, 0] = c
    gz[..., 0, 1] = -r * s
    gz[..., 1, 0] = s
    gz[..., 1, 1] = r * c
    return gx, gz
