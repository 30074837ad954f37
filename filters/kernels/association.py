"""The maximum-likelihood association's kernels: the slots' bounds over all particles
(:func:`slot_candidates`), the choice per particle (:func:`ml_choose`) and the first free
slot for a new landmark (:func:`first_free`)."""

from __future__ import annotations

import math

import numpy as np

from filters.kernels._common import (
    AVAILABLE,
    LOG_2PI,
    TWO_PI,
    jit,
    landmark_terms,
    numba,
    use_parallel,
)
from filters.kernels._common import wrap as _wrap


def _slot_candidates(z0, z1, poses, pose_covs, has_pose_cov, lo, hi, trace, r00, r11,
                     d2_limit, js):
    """The slots some particle might associate with the observation ``(z0, z1)``, from
    the slots' bounds alone — boxes ``lo, hi (K, 2)`` [m] of their means over the
    particles, largest covariance traces ``trace (K,)`` [m^2] — and the particles'
    box and heading spread: :meth:`filters.fastslam.FastSLAM._slot_candidates`'
    bounds. Writes their indices into ``js`` and returns how many."""
    n = poses.shape[0]
    p_lo0 = p_lo1 = np.inf
    p_hi0 = p_hi1 = -np.inf
    h_lo = h_hi = 0.0
    pose_tr = p3 = 0.0
    for i in range(n):
        p_lo0 = min(p_lo0, poses[i, 0])
        p_lo1 = min(p_lo1, poses[i, 1])
        p_hi0 = max(p_hi0, poses[i, 0])
        p_hi1 = max(p_hi1, poses[i, 1])
        dh = _wrap(poses[i, 2] - poses[0, 2])
        h_lo = min(h_lo, dh)
        h_hi = max(h_hi, dh)
        if has_pose_cov:
            t = pose_covs[i, 0, 0] + pose_covs[i, 1, 1]
            pose_tr = max(pose_tr, t)
            p3 = max(p3, t + pose_covs[i, 2, 2])
    p_diag = math.sqrt((p_hi0 - p_lo0) ** 2 + (p_hi1 - p_lo1) ** 2)
    p_c0, p_c1 = 0.5 * (p_lo0 + p_hi0), 0.5 * (p_lo1 + p_hi1)
    count = 0
    for j in range(lo.shape[0]):
        lo0, lo1, hi0, hi1 = lo[j, 0], lo[j, 1], hi[j, 0], hi[j, 1]
        if lo0 > hi0 or lo1 > hi1:  # no active entry
            continue
        g0 = max(max(lo0 - p_hi0, p_lo0 - hi0), 0.0)
        g1 = max(max(lo1 - p_hi1, p_lo1 - hi1), 0.0)
        f0 = max(abs(hi0 - p_lo0), abs(p_hi0 - lo0))
        f1 = max(abs(hi1 - p_lo1), abs(p_hi1 - lo1))
        d_min = math.sqrt(g0 * g0 + g1 * g1)
        d_max = math.sqrt(f0 * f0 + f1 * f1)
        margin = 1e-9 * (1.0 + z0 + d_max)  # rounding
        nu_r = max(max(d_min - z0, z0 - d_max) - margin, 0.0)
        bound = nu_r * nu_r / (trace[j] + r00 + pose_tr)
        rho = 0.5 * (math.sqrt((hi0 - lo0) ** 2 + (hi1 - lo1) ** 2) + p_diag)
        c0 = 0.5 * (lo0 + hi0) - p_c0
        c1 = 0.5 * (lo1 + hi1) - p_c1
        dist_c = math.sqrt(c0 * c0 + c1 * c1)
        rho_m = rho * (1.0 + 1e-9) + 1e-9
        if rho_m < dist_c and d_min > 0.0:
            spread = math.asin(rho_m / dist_c)
            width = h_hi - h_lo + 2.0 * spread
            if width < math.pi:
                a = _wrap(z1 + poses[0, 2] - math.atan2(c1, c0) + h_lo - spread)
                if a > 0.0:
                    nu_b = max(min(a, TWO_PI - a - width), 0.0)
                else:
                    nu_b = max(-(a + width), 0.0)
                nu_b = max(nu_b - 1e-9, 0.0)
                s_bb = (trace[j] + p3) / (d_min * d_min) + r11 + p3
                bound = max(bound, nu_b * nu_b / s_bb)
        if not bound > d2_limit * (1.0 + 1e-9):
            js[count] = j
            count += 1
    return count


def _ml_choose(z0, z1, poses, pose_covs, has_pose_cov, means, covs, active, used, cols, js,  # noqa: C901
               slot_trace, r00, r01, r11, reach, log_p0, gate_nis, gate, d2_limit, prune,
               block, choice, logw_add):
    """Maximum-likelihood association of one observation ``(z0, z1)`` in every particle,
    over candidate slots ``cols (K,)`` held slot-major — ``means (K, N, 2)``, ``covs
    (K, N, 2, 2)``, ``active (K, N)`` — of which only ``js`` (indices into ``cols``) are
    looked at; a candidate is closed when inactive, used this scan (``used (C, N)``,
    slot-major) or beyond ``reach`` [m]. The log-likelihood of the observation under
    each open candidate (the rule ``gate``: only candidates within NIS ``gate_nis``),
    the largest (the first of equals) against the new landmark's ``log_p0`` — as
    :meth:`filters.fastslam.FastSLAM._associate_numpy` and
    :func:`filters.association.max_likelihood`. Writes ``choice`` (an index into
    ``cols``, ``-1`` for a new landmark) and ``logw_add`` per particle. ``prune``: skip,
    by the exact range bound of :meth:`~filters.fastslam.FastSLAM._certain_losers`, the
    candidates that cannot be chosen: those whose normalised innovation is certainly
    above ``d2_limit`` (a bound on ``nu^T S^-1 nu`` from its range or bearing part
    alone), first by a ring: ``slot_trace (K,)`` bounds each slot's active covariance
    traces, so ``S_rr`` is at most ``slot_trace + R_rr + max tr P_xy`` for all its
    particles and a particle whose squared distance lies outside the ring of ranges
    within ``sqrt(d2_limit S_rr)`` of ``z0`` loses, without a square root or a division
    (``inf`` turns the ring off). Candidates in the outer loop, particles in blocks
    of ``block`` inside: each candidate's particles are contiguous in memory."""
    n = poses.shape[0]
    k = js.shape[0]
    n_blocks = (n + block - 1) // block
    for blk in numba.prange(n_blocks):
        start = blk * block
        stop = min(start + block, n)
        best = np.full(stop - start, -np.inf)
        best_j = np.full(stop - start, -1, dtype=np.int64)
        # the observation's direction from each particle, for the bearing bound
        ux = np.empty(stop - start)
        uy = np.empty(stop - start)
        max_txy = 0.0
        for i in range(start, stop):
            ux[i - start] = math.cos(poses[i, 2] + z1)
            uy[i - start] = math.sin(poses[i, 2] + z1)
            if has_pose_cov:
                max_txy = max(max_txy, pose_covs[i, 0, 0] + pose_covs[i, 1, 1])
        for jj in range(k):
            j = js[jj]
            c = cols[j]
            # the ring, its bounds widened by relative margins far above rounding
            w = math.sqrt(d2_limit * (slot_trace[j] + r00 + max_txy)) * (1.0 + 1e-9) + 1e-9
            ring_lo = (z0 - w) * (z0 - w) * (1.0 - 1e-9) if z0 > w else -1.0
            ring_hi = (z0 + w) * (z0 + w) * (1.0 + 1e-9)
            for i in range(start, stop):
                if not active[j, i] or used[c, i]:
                    continue
                dx = means[j, i, 0] - poses[i, 0]
                dy = means[j, i, 1] - poses[i, 1]
                q = dx * dx + dy * dy
                if prune and (q < ring_lo or q > ring_hi):
                    continue
                dist = math.sqrt(q)
                if dist > reach * (1.0 - 1e-12):
                    # the reach test on np.hypot's distance
                    # (filters.association.distances), which sqrt(q) can miss by an ulp
                    if math.hypot(dx, dy) > reach:
                        continue
                a, b, cc = covs[j, i, 0, 0], covs[j, i, 0, 1], covs[j, i, 1, 1]
                if has_pose_cov:
                    p00, p01, p02 = pose_covs[i, 0, 0], pose_covs[i, 0, 1], pose_covs[i, 0, 2]
                    p10, p11, p12 = pose_covs[i, 1, 0], pose_covs[i, 1, 1], pose_covs[i, 1, 2]
                    p20, p21, p22 = pose_covs[i, 2, 0], pose_covs[i, 2, 1], pose_covs[i, 2, 2]
                    trace_xy = p00 + p11
                    trace_p = trace_xy + p22
                else:
                    p00 = p01 = p02 = p10 = p11 = p12 = p20 = p21 = p22 = 0.0
                    trace_xy = trace_p = 0.0
                if prune:
                    # nu^T S^-1 nu >= nu_k^2 / S_kk (S positive definite): the range
                    # bound of _certain_losers, S_rr <= tr Sigma + R_rr + tr P_xy, and
                    # the bearing bound, |nu_b| >= |sin nu_b| = |u x d| / r (pi / 2
                    # behind), S_bb <= tr Sigma / q + R_bb + tr P (1 + 1 / q)
                    d2b = (z0 - dist) ** 2 / (a + cc + r00 + trace_xy)
                    if d2b > d2_limit:
                        continue
                    cross = ux[i - start] * dy - uy[i - start] * dx
                    s_bb = (a + cc + trace_p) / q + r11 + trace_p
                    if ux[i - start] * dx + uy[i - start] * dy <= 0.0:
                        sin2 = 1.0
                    else:
                        sin2 = cross * cross / q
                    if sin2 / s_bb > d2_limit:
                        continue
                nu0, nu1, h00, h01, h10, h11, _, _, _, _, s00, s01, s11 = landmark_terms(
                    dx, dy, z0, z1, poses[i, 2], a, b, cc, r00, r01, r11)
                if has_pose_cov:  # + H_x P_v H_x^T, as RangeBearingEKF
                    t00 = -(p00 * h00 + p01 * h01)
                    t01 = -(p10 * h00 + p11 * h01)
                    t10 = -(p00 * h10 + p01 * h11 + p02)
                    t11 = -(p10 * h10 + p11 * h11 + p12)
                    t12 = -(p20 * h10 + p21 * h11 + p22)
                    s00 = s00 - (h00 * t00 + h01 * t01)
                    s01 = s01 - (h00 * t10 + h01 * t11)
                    s11 = s11 - (h10 * t10 + h11 * t11 + t12)
                det = s00 * s11 - s01 * s01
                m2 = (s11 * nu0 * nu0 - 2.0 * s01 * nu0 * nu1 + s00 * nu1 * nu1) / det
                if gate and not m2 <= gate_nis:
                    continue
                ll = -0.5 * (m2 + math.log(det)) - LOG_2PI
                if not math.isfinite(ll):
                    continue
                # js ascending: the first of equals, as np.argmax
                if ll > best[i - start]:
                    best[i - start] = ll
                    best_j[i - start] = j
        for i in range(start, stop):
            bj, bl = best_j[i - start], best[i - start]
            if bj >= 0 and (gate or bl >= log_p0):
                choice[i] = bj
                logw_add[i] = bl
            else:
                choice[i] = -1
                logw_add[i] = log_p0


def _first_free(active, used, limit, rows, first):
    """For each particle ``rows[r]``: its first slot below ``limit`` that is neither
    active nor used this scan (``active (C, N)``, ``used (C', N)``, slot-major), or
    ``-1``. Slots in the outer loop (contiguous rows), stopping once every particle has
    one."""
    left = rows.shape[0]
    for r in range(left):
        first[r] = -1
    for s in range(limit):
        for r in range(rows.shape[0]):
            i = rows[r]
            if first[r] < 0 and not active[s, i] and not used[s, i]:
                first[r] = s
                left -= 1
        if left == 0:
            break


if AVAILABLE:
    slot_candidates_kernel = jit(_slot_candidates, parallel=False)
    ml_choose_serial = jit(_ml_choose, parallel=False)
    ml_choose_parallel = jit(_ml_choose, parallel=True)
    first_free_kernel = jit(_first_free, parallel=False)


def prune_limit(log_p0: float, gate_nis: float, gate: bool, log_det_r: float) -> float:
    """The pruning limit on ``nu^T S^-1 nu``: the gate (rule ``gate``), else the NIS at
    which the likelihood falls to ``log_p0`` with ``det S >= det R`` (``log_det_r``); a
    relative margin of 1e-9 keeps the pruning exact under rounding."""
    if gate:
        limit = gate_nis * (1.0 + 1e-9) + 1e-9
    else:
        limit = -2.0 * (log_p0 - 1e-9 * (1.0 + abs(log_p0)) + LOG_2PI) - log_det_r
    return limit * (1.0 + 1e-9)


def slot_candidates(zi, poses, pose_covs, lo, hi, trace, sensor_cov, d2_limit) -> np.ndarray:
    """:func:`_slot_candidates`: indices into the ``K`` slots' bounds."""
    js = np.empty(lo.shape[0], dtype=np.int64)
    has_cov = pose_covs is not None
    count = slot_candidates_kernel(float(zi[0]), float(zi[1]), poses,
                                   pose_covs if has_cov else np.zeros((1, 3, 3)), has_cov,
                                   lo, hi, trace, float(sensor_cov[0, 0]),
                                   float(sensor_cov[1, 1]), float(d2_limit), js)
    return js[:count]


def ml_choose(zi, poses, pose_covs, means, covs, active, used, cols, js, sensor_cov, reach,
              log_p0, gate_nis, gate, d2_limit, prune=True, slot_trace=None
              ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_ml_choose` over all particles (arrays slot-major, ``used (C, N)``;
    ``d2_limit`` from :func:`prune_limit`; ``slot_trace (K,)``: a bound on each slot's
    active covariance traces, such as :class:`filters.slot_bounds.SlotBounds`', or
    ``None``): ``(choice (N,), logw_add (N,))``."""
    n = poses.shape[0]
    choice = np.empty(n, dtype=np.int64)
    logw_add = np.empty(n)
    has_cov = pose_covs is not None
    pc = pose_covs if has_cov else np.zeros((1, 3, 3))
    parallel = use_parallel(n)
    fn = ml_choose_parallel if parallel else ml_choose_serial
    block = max(256, -(-n // numba.get_num_threads())) if parallel else n
    fn(float(zi[0]), float(zi[1]), poses, pc, has_cov, means, covs, active, used,
       cols.astype(np.int64), js.astype(np.int64),
       np.full(cols.size, np.inf) if slot_trace is None else
       np.ascontiguousarray(slot_trace, dtype=np.float64), float(sensor_cov[0, 0]),
       float(sensor_cov[0, 1]), float(sensor_cov[1, 1]), float(reach), float(log_p0),
       float(gate_nis), bool(gate), float(d2_limit), bool(prune), max(block, 1), choice,
       logw_add)
    return choice, logw_add


def first_free(active, used, limit: int, rows: np.ndarray) -> np.ndarray:
    """:func:`_first_free`: ``(len(rows),)`` first free slots, ``-1`` where none."""
    first = np.empty(rows.shape[0], dtype=np.int64)
    first_free_kernel(active, used, int(limit), rows.astype(np.int64), first)
    return first
