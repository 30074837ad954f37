"""Existence log-odds, one settings type for every filter that manages landmarks.

A landmark's log-odds of existence goes up by ``hit`` when it is associated and down by
``miss`` when it was inside the sensor footprint and not seen (negative evidence); it is
clamped at ``maximum`` — so a landmark that stops being seen (a duplicate, a moved
object) goes within a bounded number of scans — and the landmark is removed below
``minimum``. Used by the particle filters' per-particle existence
(:class:`filters.existence.Existence`) and the Gaussian filters' track management
(:class:`filters.tracks.TrackSettings`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LogOdds:
    """Existence evidence (dimensionless log-odds): ``hit``, ``miss`` >= 0 per scan,
    removal below ``minimum`` < 0, clamped at ``maximum`` > 0. The filters take them as
    ``logodds_hit``, ``logodds_miss``, ``logodds_min``, ``logodds_max``."""

    hit: float = 1.0
    miss: float = 0.6
    minimum: float = -1.5
    maximum: float = 4.0

    def __post_init__(self) -> None:
        values = (self.hit, self.miss, self.minimum, self.maximum)
        if not (all(isinstance(v, (int, float, np.floating, np.integer))
                    and not isinstance(v, bool) and math.isfinite(v) for v in values)
                and self.hit >= 0 and self.miss >= 0 and self.minimum < 0 < self.maximum):
            raise ValueError(
                "need finite logodds_hit, logodds_miss >= 0 and logodds_min < 0 < "
                f"logodds_max; got hit={self.hit!r}, miss={self.miss!r}, "
                f"min={self.minimum!r}, max={self.maximum!r}")

    def after_hit(self, logodds: np.ndarray) -> np.ndarray:
        """Log-odds after an association (clamped at ``maximum``)."""
        return np.minimum(logodds + self.hit, self.maximum)
