"""Track management for the Gaussian SLAM filters: tentative landmarks, confirmation and
deletion (the M-of-N logic and existence scores of multi-target tracking).

A new landmark enters the state *tentative*. It is *confirmed* once it has been
associated ``confirm_hits`` times within ``confirm_window`` scans of its creation, and
deleted when the window passes without that. Every landmark carries a log-odds of
existence: ``+hit`` when associated, ``-miss`` when it was predicted inside the sensor
footprint and nothing was observed near it (negative evidence), clamped at ``maximum``;
a landmark whose log-odds falls below ``minimum`` is deleted, so clutter and landmarks
that are no longer there leave the map. Only confirmed landmarks are part of the
estimate a filter reports.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from filters.logodds import LogOdds
from uhs_gym.validation import check_int


@dataclass(frozen=True)
class TrackSettings:
    """Confirmation (``confirm_hits`` associations within ``confirm_window`` scans) and
    the existence evidence ``logodds`` (:class:`~filters.logodds.LogOdds`)."""

    confirm_hits: int = 2
    confirm_window: int = 10
    logodds: LogOdds = LogOdds()

    def __post_init__(self) -> None:
        check_int("confirm_hits", self.confirm_hits, minimum=1)
        check_int("confirm_window", self.confirm_window, minimum=1)


class Tracks:
    """Per-landmark track state, in the filter's state order."""

    def __init__(self, settings: TrackSettings) -> None:
        self.settings = settings
        self.logodds = np.empty(0)
        self.hits = np.empty(0, dtype=np.int64)
        self.born = np.empty(0, dtype=np.int64)  # scan index of creation
        self.confirmed = np.empty(0, dtype=bool)
        self.scan = 0

    def __len__(self) -> int:
        return self.logodds.size

    def add(self, k: int, confirmed: bool = False) -> None:
        """``k`` new landmarks at the end (tentative, or confirmed for landmarks that come
        confirmed from elsewhere, e.g. a fused submap)."""
        self.logodds = np.concatenate([self.logodds, np.zeros(k)])
        self.hits = np.concatenate([self.hits, np.zeros(k, dtype=np.int64)])
        self.born = np.concatenate([self.born, np.full(k, self.scan, dtype=np.int64)])
        self.confirmed = np.concatenate([self.confirmed, np.full(k, confirmed)])

    def scan_done(self, associated: np.ndarray, missed: np.ndarray) -> np.ndarray:
        """Account one scan: ``associated`` and ``missed`` are ``(M,)`` masks (landmarks
        created by this scan are neither). Returns the ``(M,)`` mask of landmarks to
        delete; the caller removes them with :meth:`keep`."""
        st = self.settings
        ev = st.logodds
        self.hits = self.hits + associated
        lo = self.logodds + ev.hit * associated - ev.miss * missed
        self.logodds = np.minimum(lo, ev.maximum)
        age = self.scan - self.born
        self.confirmed |= (self.hits >= st.confirm_hits) & (age <= st.confirm_window)
        self.scan += 1
        expired = ~self.confirmed & (age >= st.confirm_window)
        return expired | (self.logodds < ev.minimum)

    def keep(self, mask: np.ndarray) -> None:
        """Keep the landmarks where ``mask`` is true (in order)."""
        for name in ("logodds", "hits", "born", "confirmed"):
            setattr(self, name, getattr(self, name)[mask])
