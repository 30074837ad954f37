"""How often a recorded detector reports a landmark in its footprint (detection probability).

A landmark filter's negative evidence (a landmark in view but not seen counts against it)
assumes a detection probability; a detector that misses most landmarks in view makes
that evidence delete real ones. :func:`detection_probability` measures it from a recorded
run, given a map and a track to look from (a surveyed map and the reference, or a
filter's map and its estimate): for every scan, the map's landmarks inside the laser's
footprint, and whether a detection of that scan falls within ``match_radius`` of each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uhs_gym.datasets import RecordedRun
from uhs_gym.geometry import wrap_angle


@dataclass(frozen=True)
class DetectionProbability:
    """Per range bin ``[edges[i], edges[i+1])`` [m]: ``visible`` landmark-scans in the
    footprint, ``detected`` of them, and ``p = detected / visible`` (NaN when empty)."""

    edges: np.ndarray
    visible: np.ndarray
    detected: np.ndarray

    @property
    def p(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.visible > 0, self.detected / np.maximum(self.visible, 1),
                            np.nan)

    @property
    def overall(self) -> float:
        """Detected share of every landmark-scan in the footprint."""
        n = int(self.visible.sum())
        return float(self.detected.sum() / n) if n else math.nan

    @property
    def miss_logodds(self) -> float:
        """The log-odds a missed scan is worth under this probability: ``-ln(1 - p)``."""
        return float(-math.log1p(-self.overall)) if self.overall < 1 else math.inf


def detection_probability(run: RecordedRun, track: np.ndarray, landmarks: np.ndarray, *,
                          max_range: float, fov_deg: float = 360.0, match_radius: float = 1.0,
                          bin_width: float = 2.0) -> DetectionProbability:
    """Detection probability of ``run``'s detector by range.

    Args:
        run: the recorded run (its scans and detections).
        track: ``(T, 4)`` rows ``time [s], x, y, heading [rad]`` to look from (poses
            interpolated to the scan times, heading unwrapped; scans outside the track's
            time span are not used).
        landmarks: ``(L, 2)`` map [m].
        max_range, fov_deg: the footprint [m], [deg] (centred on the heading).
        match_radius: a detection within this distance [m] of a landmark sees it.
        bin_width: range bins [m].
    """
    track = np.asarray(track, dtype=float)
    landmarks = np.asarray(landmarks, dtype=float).reshape(-1, 2)
    if track.ndim != 2 or track.shape[1] != 4 or len(track) < 2:
        raise ValueError(f"track must be (T >= 2, 4) rows of time, x, y, heading; got shape "
                         f"{track.shape}")
    for name, v in (("max_range", max_range), ("match_radius", match_radius),
                    ("bin_width", bin_width)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if not (0 < fov_deg <= 360):
        raise ValueError(f"fov_deg must be in (0, 360], got {fov_deg!r}")
    edges = np.arange(0.0, max_range + bin_width, bin_width)
    visible = np.zeros(len(edges) - 1, dtype=np.int64)
    detected = np.zeros(len(edges) - 1, dtype=np.int64)
    det = run.detections
    bounds = np.searchsorted(det[:, 0].astype(int), np.arange(len(run.scan_times) + 1))
    heading = np.unwrap(track[:, 3])
    half = math.radians(fov_deg) / 2
    for s, ts in enumerate(run.scan_times):  # scans: thousands, each vectorised
        if ts < track[0, 0] or ts > track[-1, 0]:
            continue
        x, y = np.interp(ts, track[:, 0], track[:, 1]), np.interp(ts, track[:, 0], track[:, 2])
        phi = np.interp(ts, track[:, 0], heading)
        dx, dy = landmarks[:, 0] - x, landmarks[:, 1] - y
        r = np.hypot(dx, dy)
        inside = (r < max_range) & (np.abs(wrap_angle(np.arctan2(dy, dx) - phi)) <= half)
        if not inside.any():
            continue
        rows = det[bounds[s]: bounds[s + 1]]
        seen = np.zeros(int(inside.sum()), dtype=bool)
        if len(rows):
            zx = x + rows[:, 2] * np.cos(rows[:, 3] + phi)
            zy = y + rows[:, 2] * np.sin(rows[:, 3] + phi)
            lm = landmarks[inside]
            d2 = (lm[:, None, 0] - zx) ** 2 + (lm[:, None, 1] - zy) ** 2
            seen = d2.min(axis=1) <= match_radius**2
        k = np.minimum(np.digitize(r[inside], edges) - 1, len(visible) - 1)
        np.add.at(visible, k, 1)
        np.add.at(detected, k, seen)
    return DetectionProbability(edges=edges, visible=visible, detected=detected)
