"""FastSLAM's update under known association: ids from the env, one slot per id in every
particle (:class:`KnownAssociation`, a part of :class:`filters.fastslam.FastSLAM`).

The scan's landmarks are distinct, so weighting and landmark updates run over all
observations at once (``(K, N)`` arrays); only FastSLAM 2.0's proposal conditions
observation by observation. The weighting's EKF terms are kept, so the mixture
innovation of the scan (:attr:`KnownAssociation.last_innovation`, for NIS) is made
only when asked for. On the compiled backend the scan is a few kernels of
:mod:`filters.kernels` (:meth:`KnownAssociation._update_known_compiled`; FastSLAM 2.0
overrides it with its proposal's), on the dense store's arrays in place or on the tree's
slots gathered from its leaf pool and put back.
"""

from __future__ import annotations

import numpy as np

from filters import kernels
from filters.landmark_ekf import RangeBearingEKF
from filters.landmark_store import DenseStore, LandmarkBlock
from filters.resampling import normalise_log_weights


class InnovationRows:
    """Observations' EKF terms over the ``N`` particles: a single observation's ``ekf``
    (``rows`` None) or rows ``rows`` of a ``(K, N)`` batch."""

    __slots__ = ("ekf", "rows")

    def __init__(self, ekf: RangeBearingEKF, rows: np.ndarray | None) -> None:
        self.ekf, self.rows = ekf, rows

    def components(self) -> list[np.ndarray]:
        """``nu_0, nu_1, S_00, S_01, S_11``, each ``(k, N)``."""
        e = self.ekf
        parts = [e.nu0, e.nu1, e.s00, e.s01, e.s11]
        if self.rows is None:
            return [np.reshape(a, (1, -1)) for a in parts]
        if len(self.rows) == len(parts[0]):  # every row (rows are distinct, sorted)
            return parts
        return [a[self.rows] for a in parts]


class KernelTerms:
    """EKF terms ``(5, K, N)`` from :func:`filters.kernels.weigh_known` in
    :class:`~filters.landmark_ekf.RangeBearingEKF`'s attribute names (each ``(K, N)``,
    contiguous)."""

    __slots__ = ("nu0", "nu1", "s00", "s01", "s11")

    def __init__(self, innov: np.ndarray) -> None:
        self.nu0, self.nu1, self.s00, self.s01, self.s11 = innov


def _mixture_innovation(terms: list[InnovationRows], logw: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Stacked mixture innovation ``(2K,)`` and block-diagonal ``S (2K, 2K)``."""
    w = normalise_log_weights(logw)[1]
    nu0, nu1, s00, s01, s11 = (c[0] if len(c) == 1 else np.concatenate(c) for c in
                               zip(*(t.components() for t in terms), strict=True))
    m0, m1 = nu0 @ w, nu1 @ w
    d0, d1 = nu0 - m0[:, None], nu1 - m1[:, None]
    b00, b01, b11 = (s00 + d0 * d0) @ w, (s01 + d0 * d1) @ w, (s11 + d1 * d1) @ w
    k = len(m0)
    s_full = np.zeros((2 * k, 2 * k))
    j = np.arange(k)
    s_full[2 * j, 2 * j], s_full[2 * j + 1, 2 * j + 1] = b00, b11
    s_full[2 * j, 2 * j + 1] = s_full[2 * j + 1, 2 * j] = b01
    return np.column_stack([m0, m1]).ravel(), s_full


class KnownAssociation:
    """Known-id update of :class:`filters.fastslam.FastSLAM` (a part of it: it reads
    and writes the filter's particles, store and weights)."""

    def _update_known(self, z: np.ndarray, ids: np.ndarray, used: np.ndarray
                      ) -> tuple[np.ndarray, int]:
        """Known association: the scan's landmarks are distinct, so weighting and
        landmark updates run over all observations at once (``(K, N)`` arrays); only
        FastSLAM 2.0's proposal conditions observation by observation."""
        keep = np.flatnonzero(ids >= 0)
        self.counters["rejected"] += len(ids) - keep.size
        z, lids = z[keep], ids[keep]
        slot_of = np.empty(keep.size, dtype=np.int64)
        n_new_obs = 0
        for j, lid in enumerate(lids.tolist()):  # the K ids: a dict lookup each
            slot = self._slot_of_id.get(lid)
            if slot is None:
                slot = self._slot_of_id[lid] = self.n_slots
                self.n_slots += 1
                n_new_obs += 1
            slot_of[j] = slot
        if keep.size:
            self.store.ensure(int(slot_of.max()))
        if self._compiled_known():
            self._update_known_compiled(z, lids, slot_of)
        else:
            lm = self.store.get_slots(slot_of)  # (K, N, ...)
            is_new = ~lm.active
            self._weigh_known(z, lm, is_new)
            self._finish_proposal()
            self._update_known_landmarks(z, lids, slot_of, lm, is_new)
        used[:, slot_of] = True
        self.last_association = lids.astype(np.int64)
        return np.broadcast_to(slot_of, (self.n_particles, keep.size)), n_new_obs

    def _compiled_known(self) -> bool:
        """Whether the scan runs on the compiled kernels: the numba backend and (FastSLAM
        1.0) the weights from the EKF's Gaussian likelihood."""
        return self.backend == "numba" and not self._weigh_sensor_model

    def _known_block(self, slot_of: np.ndarray
                     ) -> tuple[LandmarkBlock, np.ndarray, np.ndarray | None]:
        """The scan's landmarks for the kernels, slot-major, written in place: the dense
        store's own arrays and ``slot_of``; or the tree's ``K`` slots made each
        particle's own (:meth:`~filters.landmark_store.TreeStore.own_slots`) and
        gathered from its pool, slots ``0..K-1``, with their positions in the pool (for
        :meth:`_store_known_block`)."""
        if isinstance(self.store, DenseStore):
            return self.store.data, slot_of, None
        flat = self.store.own_slots(slot_of)
        return kernels.pool_take(self.store.pool(), flat), np.arange(slot_of.size), flat

    def _store_known_block(self, block: LandmarkBlock, flat: np.ndarray | None) -> None:
        """The tree's gathered block back into its pool (``flat``: where it came from)."""
        if flat is not None:
            kernels.pool_put(self.store.pool(), flat, block)

    def _update_known_compiled(self, z: np.ndarray, lids: np.ndarray, slot_of: np.ndarray
                               ) -> None:
        """:meth:`_update_known` by the compiled kernels (FastSLAM 1.0, which weighs and
        updates its landmarks from the same poses: one pass,
        :func:`filters.kernels.weigh_known`, does both; new landmarks after)."""
        data, slots, flat = self._known_block(slot_of)
        ex = self.existence_model
        is_new = ~data.active[slots]  # (K, N)
        prior = self.logw.copy()
        add, innov = kernels.weigh_known(z, slots, is_new, data, self.poses,
                                         self.sensor_noise_cov, self.log_p0,
                                         ex.logodds.hit, ex.logodds.maximum)
        old = np.flatnonzero(~is_new.any(axis=1))
        rows = [InnovationRows(KernelTerms(innov), old)] if old.size else []
        self._keep_innovation_terms(rows, prior)
        self.logw += add
        if is_new.any():
            kernels.update_landmarks(
                data, z, np.broadcast_to(slots[:, None], is_new.shape), is_new,
                np.broadcast_to(lids[:, None], is_new.shape), self.poses,
                self.sensor_noise_cov, ex.logodds.hit, ex.logodds.maximum, new_only=True)
        self._store_known_block(data, flat)

    @property
    def last_innovation(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The last scan's innovation under the particle mixture (known association),
        for NIS: per observation of a landmark every particle has, ``nu = sum_i w_i
        nu_i`` and ``S = sum_i w_i (S_i + (nu_i - nu)(nu_i - nu)^T)`` with the weights
        before the scan, stacked block-diagonally; ``None`` when there is none (ML
        association, or only new landmarks). FastSLAM 1.0: every observation at the
        particles' poses; FastSLAM 2.0: each at its proposal, conditioned on the scan's
        earlier observations (the innovations form of the scan's joint likelihood).
        Made on first access from the terms the weighting computed, so filtering does
        not pay for it."""
        if self._innov_terms is not None and self._innov is None:
            self._innov = _mixture_innovation(*self._innov_terms)
        return self._innov

    @last_innovation.setter
    def last_innovation(self, value) -> None:
        self._innov, self._innov_terms = value, None

    def _keep_innovation_terms(self, ekfs: list, logw: np.ndarray) -> None:
        """The weighting's EKF terms of the observations every particle has mapped
        (``RangeBearingEKF`` over the ``N`` particles each) and the prior log-weights."""
        self._innov, self._innov_terms = None, (ekfs, logw) if ekfs else None

    def _update_known_landmarks(self, z, lids, slot_of, lm, is_new) -> None:
        """Landmark EKF updates (associated) and initialisations (new), ``(K, N)``."""
        if not slot_of.size:
            return
        poses = self.poses[None]
        zb = z[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):  # new slots hold zeros
            mu, sig = RangeBearingEKF(poses, lm.means, lm.covs, zb,
                                      self.sensor_noise_cov).posterior()
        logodds = self.existence_model.hit_logodds(lm.logodds)
        if is_new.any():
            init_mu, init_cov = self._new_landmarks(poses, zb, is_new.shape)
            mu = np.where(is_new[..., None], init_mu, mu)
            sig = np.where(is_new[..., None, None], init_cov, sig)
            logodds = np.where(is_new, 0.0, logodds)
        self.store.set_slots(slot_of, means=mu, covs=sig, logodds=logodds,
                             active=np.ones(is_new.shape, dtype=bool),
                             labels=np.broadcast_to(lids[:, None], is_new.shape))

