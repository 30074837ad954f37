"""Route geometry for the scenario presets (:mod:`uhs_gym.scenarios`): waypoint shapes
(rounded rectangles, serpentines), arc-length frames along a polyline, distances to it,
and landmarks scattered in a band on both sides of a route. Units: metres, radians."""

from __future__ import annotations

import math

import numpy as np


def rounded_rect(cx: float, cy: float, width: float, height: float, radius: float,
                  start_side_mid: bool = True, step: float = 8.0) -> np.ndarray:
    """Counter-clockwise rounded rectangle as waypoints, starting at the middle of the
    bottom side (heading east)."""
    hw, hh = width / 2 - radius, height / 2 - radius
    pts: list[tuple[float, float]] = []

    def line(p0, p1):
        n = max(1, int(math.ceil(math.dist(p0, p1) / step)))
        for k in range(1, n + 1):
            t = k / n
            pts.append((p0[0] + t * (p1[0] - p0[0]), p0[1] + t * (p1[1] - p0[1])))

    def arc(c, a0):
        for k in range(1, 7):
            a = a0 + k * (math.pi / 2) / 6
            pts.append((c[0] + radius * math.cos(a), c[1] + radius * math.sin(a)))

    y0 = cy - height / 2
    line((cx, y0), (cx + hw, y0))
    arc((cx + hw, cy - hh), -math.pi / 2)
    line((cx + width / 2, cy - hh), (cx + width / 2, cy + hh))
    arc((cx + hw, cy + hh), 0.0)
    line((cx + hw, cy + height / 2), (cx - hw, cy + height / 2))
    arc((cx - hw, cy + hh), math.pi / 2)
    line((cx - width / 2, cy + hh), (cx - width / 2, cy - hh))
    arc((cx - hw, cy - hh), math.pi)
    line((cx - hw, y0), (cx, y0))
    # the start point (cx, y0) closes the lap; drop the duplicate end
    return np.array([(cx, y0)] + pts[:-1])


def segment_distance(points: np.ndarray, poly: np.ndarray, closed: bool) -> np.ndarray:
    """Distance from each point ``(P, 2)`` to the polyline ``(W, 2)`` (vectorised)."""
    a = poly if not closed else np.vstack([poly, poly[:1]])
    p0, p1 = a[:-1], a[1:]
    d = p1 - p0
    len2 = np.maximum(np.sum(d * d, axis=1), 1e-12)
    rel = points[:, None, :] - p0[None, :, :]
    t = np.clip(np.sum(rel * d[None], axis=2) / len2[None], 0.0, 1.0)
    closest = p0[None] + t[..., None] * d[None]
    return np.min(np.hypot(*(points[:, None, :] - closest).transpose(2, 0, 1)), axis=1)


def arc_frame(poly: np.ndarray, closed: bool, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and unit left normals at arc lengths ``s`` along a polyline."""
    a = poly if not closed else np.vstack([poly, poly[:1]])
    seg = np.diff(a, axis=0)
    seg_len = np.hypot(*seg.T)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    s = np.mod(s, cum[-1]) if closed else np.clip(s, 0.0, cum[-1])
    idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    t = (s - cum[idx]) / np.maximum(seg_len[idx], 1e-12)
    pts = a[idx] + t[:, None] * seg[idx]
    tangent = seg[idx] / np.maximum(seg_len[idx], 1e-12)[:, None]
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    return pts, normal


def polyline_length(poly: np.ndarray, closed: bool) -> float:
    """Length [m] of a polyline ``(W, 2)`` (``closed``: back to its start)."""
    a = poly if not closed else np.vstack([poly, poly[:1]])
    return float(np.sum(np.hypot(*np.diff(a, axis=0).T)))


def band_landmarks(rng: np.random.Generator, route: np.ndarray, closed: bool, n: int,
                    min_offset: float, max_offset: float) -> np.ndarray:
    """``n`` landmarks scattered on both sides of a route, between ``min_offset`` and
    ``max_offset`` from it (rejection keeps corners clear of the route)."""
    length = polyline_length(route, closed)
    out = np.empty((0, 2))
    while len(out) < n:
        m = 2 * (n - len(out)) + 8
        s = rng.uniform(0.0, length, m)
        side = rng.choice(np.array([-1.0, 1.0]), m)
        off = rng.uniform(min_offset, max_offset, m)
        pts, normal = arc_frame(route, closed, s)
        cand = pts + (side * off)[:, None] * normal
        keep = segment_distance(cand, route, closed) >= min_offset * 0.999
        out = np.vstack([out, cand[keep]])
    return out[:n]


def heading(p0, p1) -> float:
    """Direction [rad] from ``p0`` to ``p1``."""
    return math.atan2(p1[1] - p0[1], p1[0] - p0[0])


def serpentine(width: float, lane_spacing: float, length: float, step: float = 0.5
                ) -> np.ndarray:
    """A boustrophedon centreline from the origin heading east: straight lanes
    ``width - lane_spacing`` long, ``lane_spacing`` apart, joined by half circles of radius
    ``lane_spacing / 2`` (so the centreline spans ``width`` in x), cut at arc length
    ``length``; a dense ``(P, 2)`` polyline, points ``step`` apart."""
    r = lane_spacing / 2
    straight = width - lane_spacing
    pts = [np.zeros((1, 2))]
    s, lane = 0.0, 0
    while s < length:
        y = lane * lane_spacing
        x0, x1 = (0.0, straight) if lane % 2 == 0 else (straight, 0.0)
        n = max(1, int(math.ceil(straight / step)))
        pts.append(np.stack([np.linspace(x0, x1, n + 1)[1:], np.full(n, y)], axis=1))
        sign = 1.0 if lane % 2 == 0 else -1.0  # east lanes turn left, west lanes right
        n = max(2, int(math.ceil(math.pi * r / step)))
        a = np.linspace(-math.pi / 2, math.pi / 2, n + 1)[1:]
        pts.append(np.stack([x1 + sign * r * np.cos(a), y + r + r * np.sin(a)], axis=1))
        s += straight + math.pi * r
        lane += 1
    poly = np.vstack(pts)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
    keep = int(np.searchsorted(cum, length, side="right"))
    end, _ = arc_frame(poly, False, np.array([length]))
    return np.vstack([poly[:keep], end])
