"""Landmark existence for particle filters: log-odds with negative evidence (thesis §3.6.3).

Each particle's landmark carries a log-odds of existence: ``+hit`` when associated,
``-miss`` when inside the sensor footprint and not seen; below ``minimum`` it is removed
from that particle, so clutter does not stay in the map. Log-odds are clamped at
``maximum`` so that a landmark that stops being seen (a duplicate, a moved object) goes
within a bounded number of scans, and only landmarks at or above ``confirm`` (seen again
after creation; a new one starts at 0) are part of the estimate. Two landmarks of one
particle that the laser cannot tell apart are duplicates: the younger goes.

The functions act on a :class:`~filters.landmark_store.LandmarkStore` over the particle
axis (no loop over particles or landmarks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from filters import kernels
from filters.association import distances
from filters.landmark_store import LandmarkBlock, LandmarkStore
from filters.logodds import LogOdds
from filters.slot_bounds import SlotBounds
from uhs_gym.geometry import wrap_angle
from uhs_gym.models.sensor import inverse_observe_jacobians, observe


def inv2(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse and determinant of ``(..., 2, 2)`` matrices (closed form)."""
    a, b, c, d = s[..., 0, 0], s[..., 0, 1], s[..., 1, 0], s[..., 1, 1]
    det = a * d - b * c
    inv = np.empty_like(s)
    inv[..., 0, 0] = d / det
    inv[..., 0, 1] = -b / det
    inv[..., 1, 0] = -c / det
    inv[..., 1, 1] = a / det
    return inv, det


def _bounding_circles(points: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column of ``points (N, K, 2)``: the centre (mean of the ``active (N, K)``
    entries) and the radius that holds them all, ``(K, 2)`` and ``(K,)`` (a column
    without active entries: radius 0, it pairs with nothing anyway)."""
    w = active[..., None]
    n = np.maximum(w.sum(axis=0), 1)
    ctr = np.where(w, points, 0.0).sum(axis=0) / n
    r = np.hypot(*np.moveaxis(points - ctr[None], -1, 0))
    return ctr, np.where(active, r, 0.0).max(axis=0, initial=0.0)


@dataclass(frozen=True)
class Existence:
    """Per-particle existence settings: the evidence ``logodds`` (:class:`LogOdds`),
    ``confirm`` (a landmark at or above it is reported; between ``logodds.minimum`` and
    ``logodds.maximum``) and ``merge_nis`` (a squared Mahalanobis distance; 0 turns
    merging off)."""

    logodds: LogOdds = LogOdds()
    confirm: float = 0.5
    merge_nis: float = 4.0

    def __post_init__(self) -> None:
        lo = self.logodds
        if not (isinstance(self.confirm, (int, float, np.floating, np.integer))
                and lo.minimum < self.confirm < lo.maximum):
            raise ValueError(f"logodds_confirm must be between logodds_min={lo.minimum!r} "
                             f"and logodds_max={lo.maximum!r}, got {self.confirm!r}")
        if not (math.isfinite(self.merge_nis) and self.merge_nis >= 0):
            raise ValueError(f"merge_nis must be >= 0, got {self.merge_nis!r}")

    def reported(self, lm: LandmarkBlock) -> np.ndarray:
        """Slots that are part of the estimate: active and confirmed."""
        return lm.active & (lm.logodds >= self.confirm)

    def hit_logodds(self, logodds: np.ndarray) -> np.ndarray:
        """Log-odds after an association (clamped at ``maximum``)."""
        return self.logodds.after_hit(logodds)

    def negative_evidence(self, store: LandmarkStore, n_slots: int, poses: np.ndarray,
                          used: np.ndarray, max_range: float | None,
                          half_fov: float, z: np.ndarray | None = None,
                          occlusion_radius: float = 0.0,
                          bounds: SlotBounds | None = None) -> None:
        """Log-odds down for landmarks in the footprint (``max_range`` [m], ``half_fov``
        [rad]) that were not seen this scan (``used (N, >= n_slots)``); the ones that fall
        below ``minimum`` are removed. With ``occlusion_radius`` [m] > 0 and the scan's
        detections ``z (K, 2)`` (range, bearing), a landmark behind a detection — farther
        than it, within ``atan(occlusion_radius / range)`` of its bearing — is in the
        detected object's shadow and gets no negative evidence (a laser beam stops at the
        first thing it hits). ``bounds``: the store's :class:`SlotBounds`, current; with
        them and a ``max_range``, only the slots some particle may hold in range are
        looked at (the same result)."""
        lm = store.get_all(n_slots)
        cols = None
        if bounds is not None and max_range is not None:
            cols = bounds.near(n_slots, poses, max_range)
            lm = lm.map(lambda v: v[:, cols])
            used = used[:, cols]
        else:
            used = used[:, :n_slots]
        dx = lm.means[..., 0] - poses[:, None, 0]
        dy = lm.means[..., 1] - poses[:, None, 1]
        inside = lm.active & ~used
        d2 = dx * dx + dy * dy
        if max_range is not None:
            inside &= d2 <= max_range**2
        bearing = wrap_angle(np.arctan2(dy, dx) - poses[:, None, 2])
        if half_fov < math.pi:
            inside &= np.abs(bearing) <= half_fov
        if occlusion_radius > 0 and z is not None and len(z):
            z = np.asarray(z, dtype=float)
            width = np.arctan2(occlusion_radius, z[:, 0])  # (K,) angular half-widths
            off = np.abs(wrap_angle(bearing[..., None] - z[:, 1]))  # (N, M, K)
            shadow = (off <= width) & (np.sqrt(d2)[..., None] > z[:, 0])
            inside &= ~shadow.any(axis=-1)
        r, s = np.nonzero(inside)
        if r.size == 0:
            return
        lo = lm.logodds[r, s] - self.logodds.miss
        store.set_many(r, s if cols is None else cols[s], logodds=lo,
                       active=lo >= self.logodds.minimum)

    def merge_duplicates(self, store: LandmarkStore, n_slots: int, poses: np.ndarray,
                         touched: np.ndarray, sensor_noise_cov: np.ndarray,
                         bounds: SlotBounds | None = None, compiled: bool = False) -> None:
        """Remove the younger of two landmarks of a particle that are statistically the
        same point; only pairs involving a landmark touched this scan (``(N, k)`` slots)
        are checked. The pair's covariance is the sum of theirs plus the laser noise in
        Cartesian at the landmark (``G_z R G_z^T``). ``bounds``: the store's
        :class:`SlotBounds`, current; with them only the slots some particle may hold
        near enough to pair are looked at (the same result). ``compiled`` (with
        ``bounds``): the pairs tested by :func:`filters.kernels.merge_pairs`, the
        candidates from the slots' boxes alone (the same pairs)."""
        if compiled and bounds is not None:
            self._merge_compiled(store, n_slots, poses, touched, sensor_noise_cov, bounds)
            return
        lm = store.get_all(n_slots)
        n, k = touched.shape
        r = np.arange(n)[:, None]
        mu_t, sig_t = lm.means[r, touched], lm.covs[r, touched]  # (N, k, ...)
        # the laser's own resolution at the touched landmark, in Cartesian: G_z R G_z^T
        z = observe(poses[:, None, :], mu_t)
        _, gz = inverse_observe_jacobians(poses[:, None, :], z)
        s_t = sig_t + gz @ sensor_noise_cov @ np.swapaxes(gz, -1, -2)  # (N, k, 2, 2)
        tr_t = np.trace(s_t, axis1=-2, axis2=-1)
        reach = distances(mu_t, poses).max(axis=1)
        cols = None
        if bounds is not None:
            # the near test below, bounded per slot: |m - x| >= the slot box's distance
            # from the particles' box, gap <= that - max reach, tr_t <= its maximum
            radius = reach.max() + np.sqrt(self.merge_nis * np.maximum(
                tr_t.max() + bounds.traces(n_slots), 0.0))
            cols = np.union1d(bounds.near(n_slots, poses, radius), touched.ravel())
            lm = lm.map(lambda v: v[:, cols])
            touched_in = np.searchsorted(cols, touched)  # touched slots as columns of lm
        else:
            touched_in = touched
        tr_c = lm.covs[..., 0, 0] + lm.covs[..., 1, 1]  # (N, C); np.trace is slower
        # Exact bounds, cheapest first (the pair test is needed for a handful of pairs
        # on maps of thousands): d^T S^-1 d >= |d|^2 / trace(S) for S positive definite,
        # and |d| >= |m - x| - max_k |mu_k - x| from the particle's position x.
        dist = distances(lm.means, poses)  # (N, C)
        gap = np.maximum(dist - reach[:, None], 0.0)
        near = lm.active & (gap * gap < self.merge_nis * (tr_t.max(axis=1)[:, None] + tr_c))
        cols_near = np.flatnonzero(near.any(axis=0))
        act_t = lm.active[r, touched_in]  # (N, k)
        # A touched landmark k and a column c pair up in no particle when their bounding
        # circles over the particles (centre, radius of the active entries) lie farther
        # apart than any pair's threshold allows: a (k, C') test instead of (N, k, C').
        ctr_t, rad_t = _bounding_circles(mu_t, act_t)
        ctr_c, rad_c = _bounding_circles(lm.means[:, cols_near], lm.active[:, cols_near])
        sep = np.hypot(*np.moveaxis(ctr_t[:, None] - ctr_c[None], -1, 0))
        sep = np.maximum(sep - rad_t[:, None] - rad_c[None] - 1e-9, 0.0)  # rounding
        tr_t_max = np.where(act_t, tr_t, 0.0).max(axis=0)
        tr_c_max = np.where(lm.active[:, cols_near], tr_c[:, cols_near], 0.0).max(axis=0)
        ks, cs = np.nonzero(sep * sep < self.merge_nis * (tr_t_max[:, None] + tr_c_max[None]))
        other_q = cols_near[cs]  # (Q,) candidate pairs (touched index, column)
        d = mu_t[:, ks] - lm.means[:, other_q]  # (N, Q, 2)
        cand = (np.einsum("nqi,nqi->nq", d, d)
                < self.merge_nis * (tr_t[:, ks] + tr_c[:, other_q]))
        cand &= lm.active[:, other_q] & act_t[:, ks]
        cand &= other_q[None, :] != touched_in[:, ks]  # not itself
        rows, q = np.nonzero(cand)
        if rows.size == 0:
            return
        obs, other, dd = ks[q], other_q[q], d[rows, q]
        s_inv, _ = inv2(s_t[rows, obs] + lm.covs[rows, other])
        same = np.einsum("pi,pij,pj->p", dd, s_inv, dd) < self.merge_nis
        if not same.any():
            return
        rows, obs, other = rows[same], obs[same], other[same]
        mine = touched_in[rows, obs]
        # the younger (larger label) of the pair goes
        lab = lm.labels
        victim = np.where(lab[rows, other] > lab[rows, mine], other, mine)
        if cols is not None:
            victim = cols[victim]
        pairs = np.unique(np.stack([rows, victim], axis=1), axis=0)
        store.set_many(pairs[:, 0], pairs[:, 1], active=np.zeros(len(pairs), bool))

    def _merge_compiled(self, store: LandmarkStore, n_slots: int, poses: np.ndarray,
                        touched: np.ndarray, sensor_noise_cov: np.ndarray,
                        bounds: SlotBounds) -> None:
        """:meth:`merge_duplicates` by the compiled kernels, the candidate pairs from
        boxes: observation ``t``'s landmarks lie in their box over the particles
        (:func:`filters.kernels.touched_boxes`), slot ``c``'s in its
        :class:`SlotBounds` box, so ``|d|`` is at least the boxes' gap and the pair's
        trace at most the two largest; only the ``(t, c)`` whose gap passes the cheap
        test for that trace go to :func:`filters.kernels.merge_pairs`, which tests each
        particle. ``G_z R G_z^T`` there is computed from the landmark's direction, not
        through ``observe`` and back: the same matrix to rounding."""
        nis = self.merge_nis
        lm = store.slot_major(n_slots)
        touched = np.ascontiguousarray(touched, dtype=np.int64)
        k = touched.shape[1]
        lo_t, hi_t = np.empty((k, 2)), np.empty((k, 2))
        tr_max = np.empty(k)
        kernels.touched_boxes(lm.means, lm.covs, lm.active, touched, poses,
                              float(sensor_noise_cov[0, 0]), float(sensor_noise_cov[0, 1]),
                              float(sensor_noise_cov[1, 1]), lo_t, hi_t, tr_max)
        live = np.flatnonzero(np.isfinite(tr_max))
        if not live.size:
            return
        slot_tr = bounds.traces(n_slots)
        radius = math.sqrt(nis * max(tr_max[live].max() + slot_tr.max(initial=0.0), 0.0))
        cols = bounds.near(n_slots, np.concatenate([lo_t[live], hi_t[live]]), radius)
        if not cols.size:
            return
        gap = np.maximum(np.maximum(bounds.lo[cols][None] - hi_t[live, None],
                                    lo_t[live, None] - bounds.hi[cols][None]), 0.0)
        d2 = gap[..., 0] ** 2 + gap[..., 1] ** 2  # (k', K)
        limit = nis * (tr_max[live, None] + slot_tr[cols][None])
        t_idx, c_idx = np.nonzero(d2 * (1.0 - 1e-9) - 1e-9 < limit)
        if not t_idx.size:
            return
        victims = kernels.merge_pairs(lm.means, lm.covs, lm.active, lm.labels,
                                      touched, poses, sensor_noise_cov, live[t_idx],
                                      cols[c_idx], nis, n_slots)
        rows, slots = np.nonzero(victims)
        if rows.size:
            store.set_many(rows, slots, active=np.zeros(rows.size, dtype=bool))
