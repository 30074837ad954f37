"""Draws from FastSLAM 2.0's pose proposals ``N(x_hat, P_v)``, one per particle.

The square root is a Cholesky factor ``L`` with ``L L^T = P_v`` that also takes the
singular ``P_v`` the proposal often has (one prediction step from a sampled pose drives
three pose coordinates with a two-dimensional control noise: rank 2): a pivot at or
below :data:`PIVOT_TOL` times its diagonal entry (round-off of a zero) gets a zero
column. Any square root gives the same distribution; this one is a continuous function
of ``P_v`` (an eigen-decomposition's vectors turn when two eigenvalues cross, so a
last-bit change of ``P_v`` could change the draw), and it is written out over the 3x3
components, so the compiled kernel (:func:`filters.kernels.draw_poses`) computes it with
the same operations, and a batch costs a few dozen element-wise array operations.
"""

from __future__ import annotations

import numpy as np

from uhs_gym.geometry import wrap_angle

#: a Cholesky pivot ``d_j <= PIVOT_TOL * P_jj`` is a zero (the column is dropped)
PIVOT_TOL = 1e-12


def _root(d: np.ndarray, diag: np.ndarray) -> np.ndarray:
    """``sqrt(d)`` where the pivot ``d`` is above the tolerance, else 0."""
    ok = (d > PIVOT_TOL * diag) & (d > 0.0)
    return np.where(ok, np.sqrt(np.where(ok, d, 1.0)), 0.0)


def _div(a: np.ndarray, root: np.ndarray) -> np.ndarray:
    return np.divide(a, root, out=np.zeros_like(a), where=root > 0.0)


def psd_cholesky3(p: np.ndarray) -> np.ndarray:
    """Lower-triangular ``L (..., 3, 3)`` with ``L L^T = p`` for symmetric positive
    semi-definite ``p (..., 3, 3)`` (a zero column at each zero pivot)."""
    p = np.asarray(p, dtype=float)
    l00 = _root(p[..., 0, 0], p[..., 0, 0])
    l10, l20 = _div(p[..., 1, 0], l00), _div(p[..., 2, 0], l00)
    l11 = _root(p[..., 1, 1] - l10 * l10, p[..., 1, 1])
    l21 = _div(p[..., 2, 1] - l20 * l10, l11)
    l22 = _root(p[..., 2, 2] - l20 * l20 - l21 * l21, p[..., 2, 2])
    out = np.zeros(p.shape)
    out[..., 0, 0], out[..., 1, 0], out[..., 2, 0] = l00, l10, l20
    out[..., 1, 1], out[..., 2, 1], out[..., 2, 2] = l11, l21, l22
    return out


def draw_poses(poses: np.ndarray, pose_covs: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Samples ``x_hat + L eps`` of ``N(poses, pose_covs)`` (``(N, 3)``, ``(N, 3, 3)``)
    from standard normals ``eps (N, 3)``, the heading wrapped."""
    a = psd_cholesky3(pose_covs)
    e0, e1, e2 = eps[:, 0], eps[:, 1], eps[:, 2]
    out = np.empty_like(poses)
    out[:, 0] = poses[:, 0] + a[:, 0, 0] * e0
    out[:, 1] = poses[:, 1] + (a[:, 1, 0] * e0 + a[:, 1, 1] * e1)
    out[:, 2] = wrap_angle(poses[:, 2] + (a[:, 2, 0] * e0 + a[:, 2, 1] * e1
                                          + a[:, 2, 2] * e2))
    return out
