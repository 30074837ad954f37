"""Angle wrapping and SE(2) composition — the one place where angles are wrapped.

All functions broadcast over leading batch dimensions. Poses are ``(..., 3)`` arrays
``(x [m], y [m], phi [rad])``; points are ``(..., 2)`` arrays in metres.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(angle):
    """Wrap an angle (or an array of angles) in radians to ``[-pi, pi)``.

    Works on Python floats and numpy arrays alike; every angle difference in the
    package goes through this helper.
    """
    return (angle + math.pi) % TWO_PI - math.pi


def compose_pose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a ⊕ b``: pose ``b`` given in the frame of pose ``a``, expressed in ``a``'s parent frame."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            a[..., 0] + c * b[..., 0] - s * b[..., 1],
            a[..., 1] + s * b[..., 0] + c * b[..., 1],
            wrap_angle(a[..., 2] + b[..., 2]),
        ],
        axis=-1,
    )


def compose_point(a: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``a ⊕ p``: point ``p`` given in the frame of pose ``a``, expressed in the parent frame."""
    a = np.asarray(a, dtype=float)
    p = np.asarray(p, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [a[..., 0] + c * p[..., 0] - s * p[..., 1], a[..., 1] + s * p[..., 0] + c * p[..., 1]],
        axis=-1,
    )


def compose_pose_jacobians(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``d(a⊕b)/da`` and ``d(a⊕b)/db``, each ``(..., 3, 3)``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    shape = np.broadcast_shapes(a.shape, b.shape)[:-1]
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    ja = np.zeros(shape + (3, 3))
    ja[..., 0, 0] = ja[..., 1, 1] = ja[..., 2, 2] = 1.0
    ja[..., 0, 2] = -s * b[..., 0] - c * b[..., 1]
    ja[..., 1, 2] = c * b[..., 0] - s * b[..., 1]
    jb = np.zeros(shape + (3, 3))
    jb[..., 0, 0] = c
    jb[..., 0, 1] = -s
    jb[..., 1, 0] = s
    jb[..., 1, 1] = c
    jb[..., 2, 2] = 1.0
    return ja, jb


def compose_point_jacobians(a: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``d(a⊕p)/da`` ``(..., 2, 3)`` and ``d(a⊕p)/dp`` ``(..., 2, 2)``."""
    a = np.asarray(a, dtype=float)
    p = np.asarray(p, dtype=float)
    shape = np.broadcast_shapes(a.shape[:-1], p.shape[:-1])
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    ja = np.zeros(shape + (2, 3))
    ja[..., 0, 0] = ja[..., 1, 1] = 1.0
    ja[..., 0, 2] = -s * p[..., 0] - c * p[..., 1]
    ja[..., 1, 2] = c * p[..., 0] - s * p[..., 1]
    jp = np.zeros(shape + (2, 2))
    jp[..., 0, 0] = c
    jp[..., 0, 1] = -s
    jp[..., 1, 0] = s
    jp[..., 1, 1] = c
    return ja, jp


def inverse_pose(a: np.ndarray) -> np.ndarray:
    """``⊖a``: the pose of the parent frame expressed in the frame of ``a``."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            -c * a[..., 0] - s * a[..., 1],
            s * a[..., 0] - c * a[..., 1],
            wrap_angle(-a[..., 2]),
        ],
        axis=-1,
    )
