"""Compiled (numba) kernels of the particle filters' hot loops, one pass over particles.

Each kernel computes what a numpy expression of :mod:`filters.fastslam` or
:mod:`filters.existence` computes — the same formulas, term by term (those of
:class:`filters.landmark_ekf.RangeBearingEKF`) — without the ``(N, C)`` temporaries: a
particle's candidates are scored, tested and chosen in registers. The numpy code stays
the reference (``backend="numpy"``); the tests run both on seeded episodes and require
the same results. Loops over particles are ``prange`` loops, each particle's work
independent of the others', so any thread count gives the same result; a kernel
compiled with ``parallel=True`` runs them on numba's threads
(``numba.set_num_threads``), the serial build on one. Compiled once per machine and
cached (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a core dependency
    numba = None

LOG_2PI = math.log(2.0 * math.pi)
#: particles per block in the kernels that loop observations or slots outside particles
BLOCK = 64
TWO_PI = 2.0 * math.pi

#: whether the compiled backend can run here
AVAILABLE = numba is not None


def _jit(fn, parallel: bool):
    return numba.njit(cache=True, parallel=parallel, fastmath=False, nogil=True)(fn)


def _wrap(a: float) -> float:
    """``uhs_gym.geometry.wrap_angle`` on a scalar: ``(a + pi) mod 2 pi - pi``."""
    return (a + math.pi) % TWO_PI - math.pi  # Python's float modulo, as numpy's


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
               r00, r01, r11, reach, log_p0, gate_nis, gate, d2_limit, prune, block,
               choice, logw_add):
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
    alone). Candidates in the outer loop, particles in blocks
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
        for i in range(start, stop):
            ux[i - start] = math.cos(poses[i, 2] + z1)
            uy[i - start] = math.sin(poses[i, 2] + z1)
        for jj in range(k):
            j = js[jj]
            c = cols[j]
            for i in range(start, stop):
                if not active[j, i] or used[c, i]:
                    continue
                dx = means[j, i, 0] - poses[i, 0]
                dy = means[j, i, 1] - poses[i, 1]
                q = dx * dx + dy * dy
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
                r = math.sqrt(q)
                nu0 = z0 - r
                nu1 = _wrap(z1 - math.atan2(dy, dx) + poses[i, 2])
                h00, h01 = dx / r, dy / r
                h10, h11 = -dy / q, dx / q
                q00 = a * h00 + b * h01
                q01 = a * h10 + b * h11
                q10 = b * h00 + cc * h01
                q11 = b * h10 + cc * h11
                s00 = h00 * q00 + h01 * q10 + r00
                s01 = h00 * q01 + h01 * q11 + r01
                s11 = h10 * q01 + h11 * q11 + r11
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


def _move(poses, controls, per_particle, dt, wheelbase, laser_a, laser_b, h_over_l,
          steer_limit, unicycle, out):
    """:func:`uhs_gym.models.vehicle.motion` of ``poses (N, 3)`` by ``controls`` (one
    ``(1, 2)`` for all, or ``(N, 2)`` with ``per_particle``) into ``out``."""
    for i in numba.prange(poses.shape[0]):
        j = i if per_particle else 0
        phi = poses[i, 2]
        c, s = math.cos(phi), math.sin(phi)
        if unicycle:
            v, w, fwd, lat = controls[j, 0], controls[j, 1], 0.0, 0.0
        else:
            tan_a = math.tan(min(max(controls[j, 1], -steer_limit), steer_limit))
            v = controls[j, 0] / (1.0 - tan_a * h_over_l)
            w = v * tan_a / wheelbase
            fwd, lat = laser_a, laser_b
        out[i, 0] = poses[i, 0] + dt * (v * c - w * (fwd * s + lat * c))
        out[i, 1] = poses[i, 1] + dt * (v * s + w * (fwd * c - lat * s))
        out[i, 2] = _wrap(phi + dt * w)


if AVAILABLE:
    _wrap = numba.njit(cache=True, inline="always")(_wrap)  # noqa: F811 (the kernels' own)
    slot_candidates_kernel = _jit(_slot_candidates, parallel=False)
    slot_bounds = _jit(_slot_bounds, parallel=False)
    first_free_kernel = _jit(_first_free, parallel=False)
    weigh_known_serial = _jit(_weigh_known, parallel=False)
    move_kernel = _jit(_move, parallel=False)
    weigh_known_parallel = _jit(_weigh_known, parallel=True)
    update_landmarks_serial = _jit(_update_landmarks, parallel=False)
    update_landmarks_parallel = _jit(_update_landmarks, parallel=True)
    ml_choose_serial = _jit(_ml_choose, parallel=False)
    ml_choose_parallel = _jit(_ml_choose, parallel=True)
    _laser_cov = numba.njit(cache=True, inline="always")(_laser_cov)  # noqa: F811
    touched_boxes = _jit(_touched_boxes, parallel=False)
    merge_pairs_serial = _jit(_merge_pairs, parallel=False)
    merge_pairs_parallel = _jit(_merge_pairs, parallel=True)


BACKENDS = ("numba", "numpy")


def check_backend(backend: str) -> str:
    """``backend`` checked: one of :data:`BACKENDS`, and numba importable for
    ``"numba"``."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if backend == "numba" and not AVAILABLE:
        raise ValueError("backend='numba' needs numba (pip install numba); "
                         "backend='numpy' runs without it")
    return backend


def set_threads(n: int) -> int:
    """Run the parallel kernels on ``n`` threads (at most numba's pool,
    ``NUMBA_NUM_THREADS``, fixed when numba starts); returns the number set. Results do
    not depend on it."""
    if not AVAILABLE:
        return 1
    n = max(1, min(int(n), numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n


def use_parallel(n: int) -> bool:
    """Whether a kernel over ``n`` particles runs on numba's threads: more than one is
    set (``numba.set_num_threads``) and ``n`` is large enough to pay for starting them."""
    return AVAILABLE and numba.get_num_threads() > 1 and n >= 2000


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
              log_p0, gate_nis, gate, d2_limit, prune=True) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_ml_choose` over all particles (arrays slot-major, ``used (C, N)``;
    ``d2_limit`` from :func:`prune_limit`): ``(choice (N,), logw_add (N,))``."""
    n = poses.shape[0]
    choice = np.empty(n, dtype=np.int64)
    logw_add = np.empty(n)
    has_cov = pose_covs is not None
    pc = pose_covs if has_cov else np.zeros((1, 3, 3))
    parallel = use_parallel(n)
    fn = ml_choose_parallel if parallel else ml_choose_serial
    block = max(256, -(-n // numba.get_num_threads())) if parallel else n
    fn(float(zi[0]), float(zi[1]), poses, pc, has_cov, means, covs, active, used,
       cols.astype(np.int64), js.astype(np.int64), float(sensor_cov[0, 0]),
       float(sensor_cov[0, 1]), float(sensor_cov[1, 1]), float(reach), float(log_p0),
       float(gate_nis), bool(gate), float(d2_limit), bool(prune), max(block, 1), choice,
       logw_add)
    return choice, logw_add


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


def first_free(active, used, limit: int, rows: np.ndarray) -> np.ndarray:
    """:func:`_first_free`: ``(len(rows),)`` first free slots, ``-1`` where none."""
    first = np.empty(rows.shape[0], dtype=np.int64)
    first_free_kernel(active, used, int(limit), rows.astype(np.int64), first)
    return first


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


def _vehicle_args(vehicle) -> tuple:
    return (float(vehicle.wheelbase), float(vehicle.laser_forward),
            float(vehicle.laser_lateral), float(vehicle.encoder_offset / vehicle.wheelbase),
            float(vehicle.model_steer_limit), vehicle.model == "unicycle")


def move(poses: np.ndarray, controls: np.ndarray, dt: float, vehicle) -> np.ndarray:
    """:func:`_move`: the poses after one step of ``controls`` (``(2,)`` or ``(N, 2)``)."""
    controls = np.ascontiguousarray(np.atleast_2d(controls), dtype=np.float64)
    out = np.empty_like(poses)
    move_kernel(poses, controls, controls.shape[0] > 1, float(dt), *_vehicle_args(vehicle),
                out)
    return out

