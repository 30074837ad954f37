"""Per-slot bounds over the particles on what a landmark store holds (:class:`SlotBounds`):
the box of a slot's active means and its largest covariance trace, so questions about the
landmarks near the particles can drop, exactly, the slots no particle holds near enough."""

from __future__ import annotations

import numpy as np

from filters.landmark_store import DenseStore, LandmarkStore


class SlotBounds:
    """Per slot, a bound over the particles on what a store holds there: the box
    ``lo, hi (C, 2)`` [m] around the active landmark means and the largest trace
    ``trace (C,)`` [m^2] of their covariances — so that a question about the landmarks
    near the particles (association, negative evidence, duplicates) can drop, exactly and
    in ``O(C)``, the slots no particle holds near enough, before any ``(N, C)`` work.

    A slot's bound is exact after :meth:`refresh` and stays a valid (looser) bound while
    the slot is not written: resampling only drops particles and deactivation only drops
    entries. So whoever writes means or covariances must :meth:`refresh` those slots
    before asking. A slot with no active entry has an empty box (``lo > hi``).
    """

    def __init__(self) -> None:
        self.lo = np.full((0, 2), np.inf)
        self.hi = np.full((0, 2), -np.inf)
        self.trace = np.full(0, -np.inf)

    def refresh(self, store: LandmarkStore, slots: np.ndarray, compiled: bool = False
                ) -> None:
        """Recompute the bounds of ``slots`` (distinct) from ``store``; ``compiled``: by
        :func:`filters.kernels.slot_bounds` where the store is slot-major in memory (the
        same bounds)."""
        slots = np.asarray(slots, dtype=np.int64)
        if not slots.size:
            return
        top = int(slots.max()) + 1
        if top > len(self.lo):
            c = max(top, 2 * len(self.lo))
            grow = c - len(self.lo)
            self.lo = np.concatenate([self.lo, np.full((grow, 2), np.inf)])
            self.hi = np.concatenate([self.hi, np.full((grow, 2), -np.inf)])
            self.trace = np.concatenate([self.trace, np.full(grow, -np.inf)])
        if compiled and isinstance(store, DenseStore):
            from filters import kernels

            d = store.data
            kernels.slot_bounds(d.means, d.covs, d.active, slots, self.lo, self.hi,
                                self.trace)
            return
        got = store.get_slots(slots)  # (K, N, ...)
        act = got.active[..., None]
        self.lo[slots] = np.where(act, got.means, np.inf).min(axis=1)
        self.hi[slots] = np.where(act, got.means, -np.inf).max(axis=1)
        tr = got.covs[..., 0, 0] + got.covs[..., 1, 1]
        self.trace[slots] = np.where(got.active, tr, -np.inf).max(axis=1)

    def near(self, limit: int, points: np.ndarray, radius) -> np.ndarray:
        """Sorted slots among ``0..limit-1`` whose box lies within ``radius`` [m] (a
        scalar or one per slot, ``(limit,)``) of the bounding box of ``points (P, >=2)``:
        every slot some particle holds within ``radius`` of some point is among them."""
        lo = np.full((limit, 2), np.inf)
        hi = np.full((limit, 2), -np.inf)
        k = min(limit, len(self.lo))
        lo[:k], hi[:k] = self.lo[:k], self.hi[:k]
        p_lo, p_hi = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
        gap = np.maximum(np.maximum(lo - p_hi, p_lo - hi), 0.0)  # per axis, 0 inside
        empty = np.any(lo > hi, axis=1)
        dist = np.hypot(gap[:, 0], gap[:, 1])
        # a relative margin: the callers' own tests round differently
        return np.flatnonzero(~empty & (dist <= np.asarray(radius) * (1 + 1e-9) + 1e-9))

    def traces(self, limit: int) -> np.ndarray:
        """``trace`` of slots ``0..limit-1`` (``-inf`` where none is active)."""
        out = np.full(limit, -np.inf)
        k = min(limit, len(self.trace))
        out[:k] = self.trace[:k]
        return out
