"""The duplicate merge's kernels: the boxes of a scan's touched landmarks
(:func:`touched_boxes`) and the pair tests per particle (:func:`merge_pairs`)."""

from __future__ import annotations

import math

import numpy as np

from filters.kernels._common import AVAILABLE, jit, numba, use_parallel


def _laser_cov(mx, my, px, py, r00, r01, r11):
    """``Sigma_z = G_z R G_z^T`` at the landmark ``(mx, my)`` seen from ``(px, py)``: the
    laser noise in Cartesian (:func:`uhs_gym.models.sensor.inverse_observe_jacobians`,
    ``G_z = [[c, -r s], [s, r c]]`` with ``(c, s)`` the direction, ``r`` the range) as
    ``(s00, s01, s11)``."""
    dx = mx - px
    dy = my - py
    r = math.sqrt(dx * dx + dy * dy)
    c = dx / r if r > 0.0 else 1.0
    sn = dy / r if r > 0.0 else 0.0
    g00, g01, g10, g11 = c, -r * sn, sn, r * c
    m00 = g00 * r00 + g01 * r01
    m01 = g00 * r01 + g01 * r11
    m10 = g10 * r00 + g11 * r01
    m11 = g10 * r01 + g11 * r11
    return m00 * g00 + m01 * g01, m00 * g10 + m01 * g11, m10 * g10 + m11 * g11


def _touched_boxes(means, covs, active, touched, poses, r00, r01, r11, lo, hi, tr_max):
    """Per observation ``t`` of a scan, over the particles where its landmark (slot
    ``touched[i, t]``) is active: the box ``lo, hi (k, 2)`` of the means and the largest
    trace ``tr_max (k,)`` of the pair covariance part ``Sigma + G_z R G_z^T``
    (``-inf`` where none is active). Store slot-major."""
    n, k = touched.shape
    for t in range(k):
        lo[t, 0] = lo[t, 1] = np.inf
        hi[t, 0] = hi[t, 1] = -np.inf
        tr_max[t] = -np.inf
    for i in range(n):
        for t in range(k):
            m = touched[i, t]
            if not active[m, i]:
                continue
            mx, my = means[m, i, 0], means[m, i, 1]
            lo[t, 0] = min(lo[t, 0], mx)
            lo[t, 1] = min(lo[t, 1], my)
            hi[t, 0] = max(hi[t, 0], mx)
            hi[t, 1] = max(hi[t, 1], my)
            z00, _, z11 = _laser_cov(mx, my, poses[i, 0], poses[i, 1], r00, r01, r11)
            tr = covs[m, i, 0, 0] + z00 + covs[m, i, 1, 1] + z11
            tr_max[t] = max(tr_max[t], tr)


def _merge_pairs(means, covs, active, labels, touched, poses, r00, r01, r11, ks, others,
                 merge_nis, victims):
    """The duplicate pairs of :meth:`filters.existence.Existence.merge_duplicates`, per
    particle, over the candidate pairs ``(ks[q], others[q])``: the landmark of
    observation ``ks[q]`` (slot ``touched[i, ks[q]]``, its covariance plus the laser's
    ``G_z R G_z^T``) against slot ``others[q]`` — a pair when both are active, not the
    same slot, within the cheap bound ``|d|^2 < nis tr(S)`` and the full test ``d^T
    S^-1 d < nis``. Marks the younger (larger label) of each pair in ``victims (N,
    C)``. Store slot-major: ``means (C, N, 2)``, ``covs (C, N, 2, 2)``, ``active``,
    ``labels (C, N)``. Particles outside: a particle's few hundred slots stay in cache
    while its pairs are tested, and the next particles' share their cache lines."""
    n = touched.shape[0]
    n_pairs = ks.shape[0]
    for i in numba.prange(n):
        px, py = poses[i, 0], poses[i, 1]
        for q in range(n_pairs):
            mine = touched[i, ks[q]]
            c = others[q]
            if c == mine or not active[mine, i] or not active[c, i]:
                continue
            mx, my = means[mine, i, 0], means[mine, i, 1]
            d0 = mx - means[c, i, 0]
            d1 = my - means[c, i, 1]
            # the cheap test first: tr(G_z R G_z^T) = R_rr + r^2 R_bb
            r2 = (mx - px) ** 2 + (my - py) ** 2
            tr = covs[mine, i, 0, 0] + covs[mine, i, 1, 1] + covs[c, i, 0, 0] \
                + covs[c, i, 1, 1] + r00 + r2 * r11
            if not d0 * d0 + d1 * d1 < merge_nis * tr * (1.0 + 1e-9):
                continue
            z00, z01, z11 = _laser_cov(mx, my, px, py, r00, r01, r11)
            a = covs[mine, i, 0, 0] + z00 + covs[c, i, 0, 0]
            b = covs[mine, i, 0, 1] + z01 + covs[c, i, 0, 1]
            dd = covs[mine, i, 1, 1] + z11 + covs[c, i, 1, 1]
            if not d0 * d0 + d1 * d1 < merge_nis * (a + dd):
                continue
            det = a * dd - b * b
            m2 = (dd * d0 * d0 - 2.0 * b * d0 * d1 + a * d1 * d1) / det
            if m2 < merge_nis:
                victims[i, c if labels[c, i] > labels[mine, i] else mine] = True


if AVAILABLE:
    _laser_cov = numba.njit(cache=True, inline="always")(_laser_cov)  # noqa: F811
    touched_boxes = jit(_touched_boxes, parallel=False)
    merge_pairs_serial = jit(_merge_pairs, parallel=False)
    merge_pairs_parallel = jit(_merge_pairs, parallel=True)


def merge_pairs(means, covs, active, labels, touched, poses, sensor_cov, ks, others,
                merge_nis, n_slots) -> np.ndarray:
    """:func:`_merge_pairs`: the ``(N, n_slots)`` mask of slots to remove."""
    n = touched.shape[0]
    victims = np.zeros((n, n_slots), dtype=np.bool_)
    fn = merge_pairs_parallel if use_parallel(n) else merge_pairs_serial
    fn(means, covs, active, labels, touched, poses, float(sensor_cov[0, 0]),
       float(sensor_cov[0, 1]), float(sensor_cov[1, 1]), ks.astype(np.int64),
       others.astype(np.int64), float(merge_nis), victims)
    return victims
