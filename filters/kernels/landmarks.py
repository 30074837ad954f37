"""Landmark kernels on a slot-major store: a scan's EKF updates and new landmarks
(:func:`update_landmarks`), FastSLAM 1.0's known-id weighting fused with its updates
(:func:`weigh_known`), and the slots' bounds (:func:`slot_bounds`)."""

from __future__ import annotations

import math

import numpy as np

from filters.kernels._common import AVAILABLE, BLOCK, LOG_2PI, jit, numba, use_parallel
from filters.kernels._common import wrap as _wrap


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
            dx = means[s, i, 0] - px
            dy = means[s, i, 1] - py
            q = dx * dx + dy * dy
            r = math.sqrt(q)
            nu0 = z0 - r
            nu1 = _wrap(z1 - math.atan2(dy, dx) + ph)
            h00, h01 = dx / r, dy / r
            h10, h11 = -dy / q, dx / q
            a, b, cc = covs[s, i, 0, 0], covs[s, i, 0, 1], covs[s, i, 1, 1]
            p00 = a * h00 + b * h01
            p01 = a * h10 + b * h11
            p10 = b * h00 + cc * h01
            p11 = b * h10 + cc * h11
            s00 = h00 * p00 + h01 * p10 + r00
            s01 = h00 * p01 + h01 * p11 + r01
            s11 = h10 * p01 + h11 * p11 + r11
            det = s00 * s11 - s01 * s01
            i00, i01, i11 = s11 / det, -s01 / det, s00 / det
            k00 = p00 * i00 + p01 * i01
            k01 = p00 * i01 + p01 * i11
            k10 = p10 * i00 + p11 * i01
            k11 = p10 * i01 + p11 * i11
            means[s, i, 0] = means[s, i, 0] + k00 * nu0 + k01 * nu1
            means[s, i, 1] = means[s, i, 1] + k10 * nu0 + k11 * nu1
            c01 = b - (k00 * p10 + k01 * p11)
            covs[s, i, 0, 0] = a - (k00 * p00 + k01 * p01)
            covs[s, i, 0, 1] = c01
            covs[s, i, 1, 0] = c01
            covs[s, i, 1, 1] = cc - (k10 * p10 + k11 * p11)
            logodds[s, i] = min(logodds[s, i] + hit, maximum)


def _weigh_known(z, slots, is_new, means, covs, logodds, poses, r00, r01, r11, log_p0,
                 hit, maximum, add, innov):
    """FastSLAM 1.0's known-id scan in one pass (store slot-major, written in place):
    observation ``z[k]`` of slot ``slots[k]`` adds ``log N(nu; 0, S)`` to ``add[i]`` — or
    ``log_p0`` where ``is_new[k, i]`` — its terms ``(nu_0, nu_1, S_00, S_01, S_11)`` go to
    ``innov[k, i]``, and the landmark takes its EKF update from the same terms (the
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
                dx = mx - poses[i, 0]
                dy = my - poses[i, 1]
                q = dx * dx + dy * dy
                r = math.sqrt(q)
                nu0 = z[k, 0] - r
                nu1 = _wrap(z[k, 1] - math.atan2(dy, dx) + poses[i, 2])
                h00, h01 = dx / r, dy / r
                h10, h11 = -dy / q, dx / q
                q00 = a * h00 + b * h01
                q01 = a * h10 + b * h11
                q10 = b * h00 + cc * h01
                q11 = b * h10 + cc * h11
                s00 = h00 * q00 + h01 * q10 + r00
                s01 = h00 * q01 + h01 * q11 + r01
                s11 = h10 * q01 + h11 * q11 + r11
                det = s00 * s11 - s01 * s01
                m2 = (s11 * nu0 * nu0 - 2.0 * s01 * nu0 * nu1 + s00 * nu1 * nu1) / det
                innov[k, i, 0], innov[k, i, 1] = nu0, nu1
                innov[k, i, 2], innov[k, i, 3], innov[k, i, 4] = s00, s01, s11
                add[i] += -0.5 * (m2 + math.log(det)) - LOG_2PI
                i00, i01, i11 = s11 / det, -s01 / det, s00 / det
                k00 = q00 * i00 + q01 * i01
                k01 = q00 * i01 + q01 * i11
                k10 = q10 * i00 + q11 * i01
                k11 = q10 * i01 + q11 * i11
                means[s, i, 0] = mx + k00 * nu0 + k01 * nu1
                means[s, i, 1] = my + k10 * nu0 + k11 * nu1
                c01 = b - (k00 * q10 + k01 * q11)
                covs[s, i, 0, 0] = a - (k00 * q00 + k01 * q01)
                covs[s, i, 0, 1] = c01
                covs[s, i, 1, 0] = c01
                covs[s, i, 1, 1] = cc - (k10 * q10 + k11 * q11)
                logodds[s, i] = min(logodds[s, i] + hit, maximum)


def _slot_bounds(means, covs, active, slots, lo, hi, trace):
    """:meth:`filters.landmark_store.SlotBounds.refresh` for ``slots`` of a slot-major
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
    ``(add (N,), innov (K, N, 5))`` (``innov`` undefined where ``is_new``)."""
    n = poses.shape[0]
    add = np.empty(n)
    innov = np.empty((len(slots), n, 5))
    fn = weigh_known_parallel if use_parallel(n) else weigh_known_serial
    fn(np.ascontiguousarray(z, dtype=np.float64), np.ascontiguousarray(slots, dtype=np.int64),
       np.ascontiguousarray(is_new), data.means, data.covs, data.logodds, poses,
       float(sensor_cov[0, 0]), float(sensor_cov[0, 1]), float(sensor_cov[1, 1]),
       float(log_p0), float(hit), float(maximum), add, innov)
    return add, innov
