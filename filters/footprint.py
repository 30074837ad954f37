"""The laser's footprint, one type for every filter: how far and how wide it sees, and how
many detections a scan reports.

Filters use it for three things: which landmarks are association candidates (those
predicted within reach), where not being seen is evidence against a landmark (inside the
range and the field of view, and — when a scan holds as many detections as the laser
reports — no farther than the farthest of them), and what a fused submap may cover.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from filters.association import footprint_range, reach_distance
from uhs_gym.validation import check_int, check_positive, check_range


@dataclass(frozen=True)
class SensorFootprint:
    """``max_range`` [m] (in (0, 1e4]; ``None``: unlimited), ``fov_deg`` [deg] (in
    (0, 360]) centred ahead, ``max_detections`` (``K_max`` in [1, 10000]: a scan that
    holds this many reported only the nearest; ``None``: no limit). The filters take
    them as keyword arguments of those names."""

    max_range: float | None = None
    fov_deg: float = 360.0
    max_detections: int | None = None

    def __post_init__(self) -> None:
        if self.max_range is not None:
            check_positive("max_range", self.max_range, maximum=1e4)
        check_range("fov_deg", self.fov_deg, 0.0, 360.0, low_open=True)
        if self.max_detections is not None:
            check_int("max_detections", self.max_detections, minimum=1, maximum=10_000)

    @property
    def half_fov(self) -> float:
        """Half the field of view [rad]."""
        return math.radians(self.fov_deg) / 2.0

    def reach(self) -> float:
        """How far [m] a landmark may be predicted and still be an association candidate
        (:func:`filters.association.reach_distance`; ``inf`` without a range)."""
        return math.inf if self.max_range is None else reach_distance(self.max_range)

    def evidence_range(self, z: np.ndarray) -> float | None:
        """The range [m] inside which the scan ``z (K, 2)`` reported every landmark the
        laser could see (:func:`filters.association.footprint_range`)."""
        return footprint_range(self.max_range, z, self.max_detections)

    def options(self) -> dict:
        """The filters' keyword arguments for this footprint."""
        return {"max_range": self.max_range, "fov_deg": self.fov_deg,
                "max_detections": self.max_detections}
