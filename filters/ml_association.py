"""FastSLAM's maximum-likelihood association (thesis §3.6.1–3.6.2) with its exact pruning
(:class:`MLAssociation`, a part of :class:`filters.fastslam.FastSLAM`).

Per particle, each observation of a scan goes to the most likely of the particle's
landmarks within the sensor's reach that no earlier observation of the scan took, or
starts a new landmark when that likelihood is below ``p0`` (rule ``"likelihood"``) or
no landmark lies in the gate (rule ``"gate"``). Only candidates that can win are
evaluated: the scan's candidate columns come from the slots' bounds
(:class:`~filters.slot_bounds.SlotBounds`), and bounds on the normalised innovation
from its range part (numpy: per particle; compiled: per slot over all particles, and
per particle with the bearing part too) drop candidates certain to lose — exactly: the
tests compare every run with the association that evaluates every slot in reach.

The numpy implementation (``backend="numpy"``, and ``ml_sample``'s Gumbel draws) is the
reference; the compiled one (:func:`filters.kernels.ml_choose`) chooses in one pass
over the particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from filters import kernels
from filters.association import beyond_reach, distances, max_likelihood, reach_distance
from filters.landmark_store import DenseStore, LandmarkBlock

LOG_2PI = math.log(2.0 * math.pi)


@dataclass
class _Candidates:
    """A scan's candidate columns for the numpy association: their landmarks ``block
    (N, K, ...)`` and distances ``dist (N, K)`` [m] from the positions ``at (N, 2)``."""

    block: LandmarkBlock
    at: np.ndarray
    dist: np.ndarray


class MLAssociation:
    """Maximum-likelihood association of :class:`filters.fastslam.FastSLAM` (a part of
    it: it reads and writes the filter's particles, store, weights and labels)."""

    def _update_ml(self, z: np.ndarray, used: np.ndarray) -> tuple[np.ndarray, int]:
        """Maximum-likelihood association, one observation after the other (an
        observation's landmark is not a candidate for the next ones)."""
        n = self.n_particles
        rows = np.arange(n)
        plans = []  # per observation: (z, slots (N,), is_new (N,), labels (N,))
        n_new_obs = 0
        self._scan_columns = None  # the scan's candidate columns (see _candidate_columns)
        for zi in z:
            slots, is_new, labels = self._associate_ml(zi, used)
            n_new_obs += bool(is_new.any())
            used[rows, slots] = True
            plans.append((zi, slots, is_new, labels))
        self._finish_proposal()
        best = int(np.argmax(self.logw))
        self.last_association = np.array([p[3][best] for p in plans], dtype=np.int64)
        if not plans:
            return np.zeros((n, 0), dtype=np.int64), 0
        slots = np.stack([p[1] for p in plans])  # (K, N)
        self._update_landmarks(z, slots, np.stack([p[2] for p in plans]),
                               np.stack([p[3] for p in plans]))
        return slots.T, n_new_obs

    def _associate_ml(self, zi: np.ndarray, used: np.ndarray):
        """Maximum-likelihood association of one observation in every particle
        (:func:`filters.association.max_likelihood` over the particle's active landmarks
        in reach, not yet used this scan); returns ``(slots, is_new, labels)``."""
        n = self.n_particles
        c = self.n_slots
        if c:
            lm = self.store.get_all(c)
            if self.backend == "numba" and not self.ml_sample:
                slots, is_new, logw_add = self._associate_compiled(zi, c, used)
            else:
                cols, closed = self._open_candidates(zi, lm, c, used)
                slots, is_new, logw_add = self._associate_numpy(zi, lm, c, cols, closed)
            old = ~is_new
            if old.any():
                self._propose(zi, lm, slots, old)
        else:
            lm = None
            logw_add = np.full(n, self.log_p0)
            is_new = np.ones(n, dtype=bool)
            slots = np.full(n, -1, dtype=np.int64)
        self.logw += logw_add
        labels = np.full(n, -1, dtype=np.int64)
        if is_new.any():
            labels[is_new] = self._next_label
            self._next_label += 1
            slots = np.where(is_new, self._new_slots(lm, used, is_new), slots)
        if lm is not None:
            old = ~is_new
            labels[old] = lm.labels[np.arange(n)[old], slots[old]]
        return slots, is_new, labels

    def _open_candidates(self, zi, lm, c, used) -> tuple[np.ndarray, np.ndarray]:
        """The candidate columns of ``lm`` for ``zi`` and which of them are closed
        ``(N, K)`` (inactive, used this scan, out of reach, a certain loser)."""
        if self.ml_sample:  # the sampled association keeps every slot (its Gumbel
            cols = np.arange(c)  # draws stay as they were)
            closed = ~lm.active | used[:, :c]
            if self.max_range is not None:
                closed |= beyond_reach(lm.means, self._association_pose(), self.max_range)
            return cols, closed
        # only the slots some particle could associate with: out of reach, or certain to
        # lose to a new landmark, they would not be chosen, and the map may hold thousands
        cols, sub = self._candidate_columns(lm, c)
        pose = self._association_pose()
        if not np.array_equal(sub.at, pose[:, :2]):  # FastSLAM 2.0's moved
            sub.at, sub.dist = pose[:, :2].copy(), distances(sub.block.means, pose)
        dist = sub.dist
        closed = ~sub.block.active | used[:, cols]
        if self.max_range is not None:  # beyond_reach's test, on dist
            closed |= dist > reach_distance(self.max_range)
        closed |= self._certain_losers(zi, dist, sub.block.covs)
        keep = ~closed.all(axis=0)
        return cols[keep], closed[:, keep]

    def _associate_numpy(self, zi, lm, c, cols, closed):
        """The ML choice over candidate columns ``cols`` of ``lm`` (``closed (N, K)``
        ruled out): ``(slots, is_new, logw_add)``, numpy over ``(N, K)``."""
        cand = lm.map(lambda v: v[:, cols]) if cols.size < c else lm
        # empty slots hold zeros: their (discarded) likelihood may divide by zero
        with np.errstate(divide="ignore", invalid="ignore"):
            ekf = self._association_ekf(zi, cand)
            ll = ekf.loglik()
            if self.new_landmark == "gate":
                ll[~(ekf.mahalanobis2() <= self.new_landmark_nis)] = -np.inf
        ll[closed | ~np.isfinite(ll)] = -np.inf
        rng = self.rng if self.ml_sample else None
        if self.new_landmark == "gate":
            choice, logw_add = max_likelihood(ll, -np.inf, rng)
            none = ~np.isfinite(ll).any(axis=1)  # no candidate in the gate: new
            choice[none], logw_add[none] = cols.size, self.log_p0
        else:
            choice, logw_add = max_likelihood(ll, self.log_p0, rng)
        is_new = choice == cols.size
        choice = np.where(is_new, c, np.append(cols, c)[choice])
        return np.where(is_new, -1, choice), is_new, logw_add

    def _associate_compiled(self, zi, c, used):
        """The ML choice in one compiled pass over the particles
        (:func:`filters.kernels.ml_choose`): the same candidates, bounds and rules as
        :meth:`_associate_numpy` after the per-observation closing of
        :meth:`_associate_ml`, without its ``(N, K)`` temporaries."""
        cols, sub = self._compiled_columns(c)
        pose = self._association_pose()
        reach = math.inf if self.max_range is None else reach_distance(self.max_range)
        js = self._slot_candidates(zi, cols, pose) if self.prune_association else \
            np.arange(cols.size)
        choice, logw_add = kernels.ml_choose(
            zi, pose, self._association_pose_cov(), sub.means,
            sub.covs, sub.active, used.T, cols, js, self.sensor_noise_cov, reach,
            self.log_p0, self.new_landmark_nis, self.new_landmark == "gate",
            self._prune_limit, self.prune_association,
            slot_trace=self._bounds.trace[cols] if self.prune_association else None)
        is_new = choice < 0
        slots = np.full(choice.shape, -1, dtype=np.int64)
        slots[~is_new] = cols[choice[~is_new]]
        return slots, is_new, logw_add

    def _compiled_columns(self, c: int) -> tuple[np.ndarray, LandmarkBlock]:
        """The compiled association's candidate slots and their ``means``, ``covs``,
        ``active`` slot-major ``(K, N, ...)``: with a ``max_range``, the slots whose
        bounds lie within reach (``1.2 max_range + 5 + SCAN_SLACK`` m) of the particles'
        box, else every slot some particle holds. Gathered once per scan, again only if
        a particle moves more than ``SCAN_SLACK`` (as :meth:`_candidate_columns`)."""
        pose = self._association_pose()
        cached = self._scan_columns
        if cached is not None:
            start, cols, sub = cached
            moved = np.hypot(pose[:, 0] - start[:, 0], pose[:, 1] - start[:, 1])
            if moved.max(initial=0.0) <= self.SCAN_SLACK:
                return cols, sub
        if not self.prune_association:
            cols = np.arange(c)
        else:
            radius = math.inf if self.max_range is None else \
                reach_distance(self.max_range) + self.SCAN_SLACK
            cols = self._bounds.near(c, pose, radius)
        sub = self.store.get_slots(cols)
        self._scan_columns = (pose[:, :2].copy(), cols, sub)
        return cols, sub

    def _slot_candidates(self, zi: np.ndarray, cols: np.ndarray, pose: np.ndarray
                         ) -> np.ndarray:
        """Indices into ``cols`` of the slots some particle might associate with ``zi``,
        from the slots' bounds alone (``O(K + N)``, no ``(N, K)`` work;
        :func:`filters.kernels.slot_candidates`): the bounds of :meth:`_certain_losers`
        taken over all particles at once. For ``S`` positive definite ``nu^T S^-1 nu >=
        nu_k^2 / S_kk`` for each component ``k``:

        * range: every particle's distance to the slot lies between the distances of
          the particles' box and the slot's box, so ``|nu_r|`` is at least the gap
          between that interval and the observed range; ``S_rr <= tr Sigma + R_rr +
          tr P_xy``.
        * bearing: seen from any point of the particles' box, any point of the slot's
          box lies within ``asin(rho / D)`` of the direction between the boxes'
          centres (``rho``: the sum of their half-diagonals, ``D`` the centres'
          distance), and the headings within their spread, so ``|nu_b|`` is at least
          the distance of that interval of bearings from the observed one; ``S_bb <=
          tr Sigma / d_min^2 + R_bb + tr P (1 + 1 / d_min^2)``.

        A slot whose bound is past the pruning limit loses for every particle."""
        b = self._bounds
        return kernels.slot_candidates(zi, pose, self._association_pose_cov(), b.lo[cols],
                                       b.hi[cols], b.trace[cols], self.sensor_noise_cov,
                                       self._prune_limit)

    #: the ML association's exact pruning (per-scan candidate columns, the range bound
    #: of :meth:`_certain_losers`); ``False`` evaluates every active slot in reach, for
    #: benchmarks and for the test that the pruning changes nothing
    prune_association = True
    #: how far [m] a particle may move during one scan's associations (FastSLAM 2.0's
    #: proposal moves it) before the scan's candidate columns are recomputed
    SCAN_SLACK = 1.0

    def _candidate_columns(self, lm: LandmarkBlock, c: int
                           ) -> tuple[np.ndarray, _Candidates]:
        """Columns (slots) active in some particle and, with a ``max_range``, within
        reach of some particle (``1.2 max_range + 5 + SCAN_SLACK`` m), with their
        landmarks ``(N, K, ...)``: computed once per scan from
        the poses at its start — the landmarks do not change before the scan's updates
        — and again only if a particle has moved more than ``SCAN_SLACK`` since.
        Columns outside it are beyond reach of every particle at every observation of
        the scan, so the per-observation test on the rest is exact. Slots added during
        the scan are closed to it (``used``). Also ``dist``, the columns' distances from
        the poses ``at``."""
        pose = self._association_pose()
        cached = self._scan_columns
        if cached is not None and self.prune_association:
            start, cols, sub = cached
            moved = np.hypot(pose[:, 0] - start[:, 0], pose[:, 1] - start[:, 1])
            if moved.max(initial=0.0) <= self.SCAN_SLACK:
                return cols, sub
        if self.max_range is not None and self.prune_association:
            reach = reach_distance(self.max_range) + self.SCAN_SLACK
            # the slots some particle may hold in reach, from the slots' bounds: the
            # (N, C) distances then cover those only, not the whole map
            pre = self._bounds.near(c, pose, reach)
            open_ = lm.active[:, pre] & (distances(lm.means[:, pre], pose) <= reach)
            cols = pre[open_.any(axis=0)]
        else:
            cols = np.flatnonzero(lm.active.any(axis=0))
        block = lm.map(lambda v: v[:, cols])
        # the candidates' distances from the poses ``at`` (reused while they stay)
        sub = _Candidates(block, pose[:, :2].copy(), distances(block.means, pose))
        self._scan_columns = (pose[:, :2].copy(), cols, sub)
        return cols, sub

    def _certain_losers(self, zi: np.ndarray, dist: np.ndarray,
                        covs: np.ndarray) -> np.ndarray:
        """``(N, K)``: candidates at distances ``dist (N, K)`` [m] from the particles,
        with covariances ``covs (N, K, 2, 2)``, that cannot be chosen for ``zi`` — their
        log-likelihood is below the new-landmark one ``log_p0`` (likelihood rule), or
        their NIS above ``new_landmark_nis`` (gate rule) — by a bound from the range
        innovation alone: ``nu^T S^-1 nu >= nu_r^2 / S_rr`` with ``S_rr <= tr(Sigma) +
        R_rr (+ tr P_xy)`` (the range row of ``H`` is a unit vector) and ``det S >=
        det R``. Exact (a small relative margin absorbs rounding), and cheaper than the
        candidates' EKF terms."""
        if not self.prune_association:
            return np.zeros(dist.shape, dtype=bool)
        u = covs[..., 0, 0] + covs[..., 1, 1] + self.sensor_noise_cov[0, 0]
        u = u + self._pose_position_trace()[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            d2 = (zi[0] - dist) ** 2 / u
        if self.new_landmark == "gate":
            return d2 > self.new_landmark_nis * (1.0 + 1e-9) + 1e-9
        bound = -0.5 * (d2 + self._log_det_r) - LOG_2PI
        return bound < self.log_p0 - 1e-9 * (1.0 + abs(self.log_p0))


    def _new_slots(self, lm: LandmarkBlock | None, used: np.ndarray,
                   is_new: np.ndarray) -> np.ndarray:
        """Slot for a new landmark in every particle: its first free (inactive, unused
        this scan) slot, else a new slot at the end, grown once for all particles when a
        particle that starts the landmark (``is_new``) has no free one."""
        n, c = self.n_particles, self.n_slots
        if lm is None or not c:
            has_free = np.zeros(n, dtype=bool)
            first_free = np.zeros(n, dtype=np.int64)
        elif self.backend == "numba" and isinstance(self.store, DenseStore):
            # only the particles that start the landmark need a slot
            rows = np.flatnonzero(is_new)
            first_free = np.zeros(n, dtype=np.int64)
            first_free[rows] = kernels.first_free(self.store.data.active, used.T, c, rows)
            has_free = first_free >= 0
            first_free = np.maximum(first_free, 0)
        else:
            free = ~lm.active & ~used[:, :c]
            has_free = free.any(axis=1)
            first_free = np.argmax(free, axis=1)
        if np.any(is_new & ~has_free):
            self.n_slots = c + 1
            self.store.ensure(c)
        return np.where(has_free, first_free, c)

