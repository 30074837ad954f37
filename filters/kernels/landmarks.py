"""Landmark kernels on a slot-major store: a scan's EKF updates and new landmarks
(:func:`update_landmarks`), FastSLAM 1.0's known-id weighting fused with its updates
(:func:`weigh_known`), and the slots' bounds (:func:`slot_bounds`)."""

from __future__ import annotations

import math

import numpy as np

from filters.kernels._common import (
    AVAILABLE,
    BLOCK,
    LOG_2PI,
    jit,
    landmark_terms,
    numba,
    posterior,
    use_parallel,
)


def _update_landmarks(means, covs, logodds, active, labels, z, slots, is_new, new_labels,
                      poses, r00, r01, r11, hit, maximum, new_only):
    """A scan's landmark updates in a slot-major store (``means (C, N, 2)``, ``covs (C,
    N, 2, 2)``, ``logodds``, ``active``, ``labels (C, N)``), written in place:
    observation ``z[k]`` went to slot ``slots[k, i]`` of particle ``i`` — an EKF update
    (:meth:`filters.landmark_ekf.RangeBearingEKF.posterior`, log-odds up by ``hit``,
    clamped at ``maximum``), or where ``is_new[k, i]`` a new landmark ``h^-1(x, z)`` with
    covariance ``G_z R G_z^T``, log-odds 0, label ``new_labels[k, i]``. A particle's
    slots are distinct, so the updates are independent. ``new_only``: the new landmarks
    only."""
    kk, n = slots.shape
    for i in numba.prange(n):
        px, py, ph = poses[i, 0], poses[i, 1], poses[i, 2]
        for k in range(kk):
            s = slots[k, i]
            z0, z1 = z[k, 0], z[k, 1]
            if is_new[k, i]:
                ang = ph + z1
                c, sn = math.cos(ang), math.sin(ang)
                means[s, i, 0] = px + z0 * c
                means[s, i, 1] = py + z0 * sn
                g00, g01, g10, g11 = c, -z0 * sn, sn, z0 * c
                m00 = g00 * r00 + g01 * r01
                m01 = g00 * r01 + g01 * r11
                m10 = g10 * r00 + g11 * r01
                m11 = g10 * r01 + g11 * r11
                s01 = 0.5 * ((m00 * g10 + m01 * g11) + (m10 * g00 + m11 * g01))
                covs[s, i, 0, 0] = m00 * g00 + m01 * g01
                covs[s, i, 0, 1] = s01
                covs[s, i, 1, 0] = s01
                covs[s, i, 1, 1] = m10 * g10 + m11 * g11
                logodds[s, i] = 0.0
                active[s, i] = True
                labels[s, i] = new_labels[k, i]
                continue
            if new_only:  # the associated ones are done (weigh_known's fused pass)
                continue
            mx, my = means[s, i, 0], means[s, i, 1]
            a, b, cc = covs[s, i, 0, 0], covs[s, i, 0, 1], covs[s, i, 1, 1]
            nu0, nu1, _, _, _, _, p00, p01, p10, p11, s00, s01, s11 = landmark_terms(
                mx - px, my - py, z0, z1, ph, a, b, cc, r00, r01, r11)
            m0, m1, c00, c01, c11 = posterior(mx, my, a, b, cc, nu0, nu1, p00, p01, p10,
                                              p11, s00, s01, s11)
            means[s, i, 0], means[s, i, 1] = m0, m1
            covs[s, i, 0, 0], covs[s, i, 0, 1], covs[s, i, 1, 0], covs[s, i, 1, 1] = \
                c00, c01, c01, c11
            logodds[s, i] = min(logodds[s, i] + hit, maximum)


def _weigh_known(z, slots, is_new, means, covs, logodds, poses, r00, r01, r11, log_p0,
                 hit, maximum, add, innov):
    """FastSLAM 1.0's known-id scan in one pass (store slot-major, written in place):
    observation ``z[k]`` of slot ``slots[k]`` adds ``log N(nu; 0, S)`` to ``add[i]`` — or
    ``log_p0`` where ``is_new[k, i]`` — its terms ``(nu_0, nu_1, S_00, S_01, S_11)`` go to
    ``innov[:, k, i]``, and the landmark takes its EKF update from the same terms (the
    formulas of :class:`~filters.landmark_ekf.RangeBearingEKF`; log-odds up by ``hit``,
    clamped at ``maximum``). New landmarks are left to :func:`_update_landmarks`."""
    kk = slots.shape[0]
    n = poses.shape[0]
    n_blocks = (n + BLOCK - 1) // BLOCK
    for blk in numba.prange(n_blocks):
        # a block of particles per observation: each slot's block is contiguous, and a
        # particle still sums its observations in order
        start = blk * BLOCK
        stop = min(start + BLOCK, n)
        for i in range(start, stop):
            add[i] = 0.0
        for k in range(kk):
            s = slots[k]
            for i in range(start, stop):
                if is_new[k, i]:
                    add[i] += log_p0
                    continue
                mx, my = means[s, i, 0], means[s, i, 1]
                a, b, cc = covs[s, i, 0, 0], covs[s, i, 0, 1], covs[s, i, 1, 1]
                nu0, nu1, _, _, _, _, p00, p01, p10, p11, s00, s01, s11 = landmark_terms(
                    mx - poses[i, 0], my - poses[i, 1], z[k, 0], z[k, 1], poses[i, 2], a, b,
                    cc, r00, r01, r11)
                det = s00 * s11 - s01 * s01
                m2 = (s11 * nu0 * nu0 - 2.0 * s01 * nu0 * nu1 + s00 * nu1 * nu1) / det
                innov[0, k, i], innov[1, k, i] = nu0, nu1
                innov[2, k, i], innov[3, k, i], innov[4, k, i] = s00, s01, s11
                add[i] += -0.5 * (m2 + math.log(det)) - LOG_2PI
                m0, m1, c00, c01, c11 = posterior(mx, my, a, b, cc, nu0, nu1, p00, p01, p10,
                                                  p11, s00, s01, s11)
                means[s, i, 0], means[s, i, 1] = m0, m1
                covs[s, i, 0, 0], covs[s, i, 0, 1], covs[s, i, 1, 0], covs[s, i, 1, 1] = \
                    c00, c01, c01, c11
                logodds[s, i] = min(logodds[s, i] + hit, maximum)


def _slot_bounds(means, covs, active, slots, lo, hi, trace):
    """:meth:`filters.slot_bounds.SlotBounds.refresh` for ``slots`` of a slot-major
    store: the box of the active means over the particles and their largest covariance
    trace (an empty box, ``-inf``, where none is active)."""
    n = means.shape[1]
    for j in range(slots.shape[0]):
        s = slots[j]
        lo0 = lo1 = np.inf
        hi0 = hi1 = -np.inf
        tr = -np.inf
        for i in range(n):
            if active[s, i]:
                x, y = means[s, i, 0], means[s, i, 1]
                lo0, lo1 = min(lo0, x), min(lo1, y)
                hi0, hi1 = max(hi0, x), max(hi1, y)
                tr = max(tr, covs[s, i, 0, 0] + covs[s, i, 1, 1])
        lo[s, 0], lo[s, 1], hi[s, 0], hi[s, 1], trace[s] = lo0, lo1, hi0, hi1, tr


if AVAILABLE:
    update_landmarks_serial = jit(_update_landmarks, parallel=False)
    update_landmarks_parallel = jit(_update_landmarks, parallel=True)
    weigh_known_serial = jit(_weigh_known, parallel=False)
    weigh_known_parallel = jit(_weigh_known, parallel=True)
    slot_bounds = jit(_slot_bounds, parallel=False)


def update_landmarks(data, z, slots, is_new, new_labels, poses, sensor_cov, hit,
                     maximum, new_only: bool = False) -> None:
    """:func:`_update_landmarks` on a slot-major store's block ``data`` (in place)."""
    n = poses.shape[0]
    fn = update_landmarks_parallel if use_parallel(n) else update_landmarks_serial
    fn(data.means, data.covs, data.logodds, data.active, data.labels,
       np.ascontiguousarray(z, dtype=np.float64), np.ascontiguousarray(slots, dtype=np.int64),
       np.ascontiguousarray(is_new), np.ascontiguousarray(new_labels, dtype=np.int64), poses,
       float(sensor_cov[0, 0]), float(sensor_cov[0, 1]), float(sensor_cov[1, 1]),
       float(hit), float(maximum), bool(new_only))


def weigh_known(z, slots, is_new, data, poses, sensor_cov, log_p0, hit: float,
                maximum: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_weigh_known` on a slot-major store's block ``data`` (updated in place):
    ``(add (N,), innov (5, K, N))`` (``innov`` undefined where ``is_new``)."""
    n = poses.shape[0]
    add = np.empty(n)
    innov = np.empty((5, len(slots), n))
    fn = weigh_known_parallel if use_parallel(n) else weigh_known_serial
    fn(np.ascontiguousarray(z, dtype=np.float64), np.ascontiguousarray(slots, dtype=np.int64),
       np.ascontiguousarray(is_new), data.means, data.covs, data.logodds, poses,
       float(sensor_cov[0, 0]), float(sensor_cov[0, 1]), float(sensor_cov[1, 1]),
       float(log_p0), float(hit), float(maximum), add, innov)
    return add, innov
