"""Real recorded datasets: loaders that validate the documented text formats, and a
replay driver that feeds a filter the recorded odometry and detections in time order.

The project does not ship the data; pass the directory (e.g. ``../shared/data/
acfr_car_park``). Malformed input raises ``ValueError`` naming the file and the line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uhs_gym.models.vehicle import VehicleParams, motion


def load_table(path: str | Path, n_cols: int, *, min_rows: int = 1) -> np.ndarray:
    """Whitespace-separated numeric table, ``#`` comments allowed; every row must have
    ``n_cols`` finite numbers."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    rows = []
    with open(path) as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            parts = text.split()
            if len(parts) != n_cols:
                raise ValueError(f"{path}:{lineno}: expected {n_cols} columns, got "
                                 f"{len(parts)}: {line.strip()!r}")
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                raise ValueError(f"{path}:{lineno}: non-numeric value in {line.strip()!r}"
                                 ) from None
            if not all(math.isfinite(v) for v in vals):
                raise ValueError(f"{path}:{lineno}: non-finite value in {line.strip()!r}")
            rows.append(vals)
    if len(rows) < min_rows:
        raise ValueError(f"{path}: expected at least {min_rows} data rows, got {len(rows)}")
    return np.array(rows)


def _check_increasing(path: Path, t: np.ndarray) -> None:
    bad = np.flatnonzero(np.diff(t) < 0)
    if bad.size:
        raise ValueError(f"{path}: time goes backwards at data row {int(bad[0]) + 2}")


@dataclass(frozen=True)
class ACFRCarPark:
    """The ACFR car-park set (Nebot): utility car, 15 surveyed beacons, kinematic GPS.

    Attributes (see the dataset's SOURCE.md): ``odometry`` (T, 3) ``time, v_e, steer``;
    ``gps`` (G, 3) ``time, x, y`` of the laser point; ``beacons`` (15, 2); ``scan_times``
    (S,); ``detections`` (D, 5) ``scan, time, range, bearing, gt_beacon_id``;
    ``gt_pose`` (G, 4) ``time, x_laser, y_laser, heading``.
    """

    odometry: np.ndarray
    gps: np.ndarray
    beacons: np.ndarray
    scan_times: np.ndarray
    detections: np.ndarray
    gt_pose: np.ndarray
    vehicle: VehicleParams = VehicleParams.acfr()

    @property
    def start_pose(self) -> np.ndarray:
        return self.gt_pose[0, 1:4].copy()


def load_acfr_car_park(directory: str | Path) -> ACFRCarPark:
    """Load and validate ``acfr_car_park`` from its directory."""
    d = Path(directory)
    odo = load_table(d / "odometry.txt", 3)
    gps = load_table(d / "gps.txt", 3)
    beacons = load_table(d / "beacons_groundtruth.txt", 3)
    scans = load_table(d / "laser_scans.txt", 3)
    det = load_table(d / "beacon_detections.txt", 9)
    gt = load_table(d / "groundtruth_pose_derived.txt", 8)
    for name, t in (("odometry.txt", odo[:, 0]), ("gps.txt", gps[:, 0]),
                    ("laser_scans.txt", scans[:, 1]), ("beacon_detections.txt", det[:, 1])):
        _check_increasing(d / name, t)
    n_scans = scans.shape[0]
    if np.any(det[:, 0] < 0) or np.any(det[:, 0] >= n_scans):
        raise ValueError(f"{d / 'beacon_detections.txt'}: scan_index outside 0..{n_scans - 1}")
    return ACFRCarPark(
        odometry=odo, gps=gps, beacons=beacons[np.argsort(beacons[:, 0]), 1:3],
        scan_times=scans[:, 1], detections=det[:, [0, 1, 2, 4, 7]], gt_pose=gt[:, :4])


@dataclass
class ReplayResult:
    """Estimated laser-point positions at the GPS times and the errors."""

    times: np.ndarray
    est_xy: np.ndarray
    gps_xy: np.ndarray
    position_rmse: float
    beacon_rmse: float
    beacons_mapped: int
    nis_per_dof: float


def replay_acfr(data: ACFRCarPark, filt=None, association: str = "known",
                update: bool = True) -> ReplayResult:
    """Replay the recorded run through ``filt`` (``None`` or ``update=False``: dead
    reckoning with the car model). Odometry drives ``predict`` with a zero-order hold;
    each laser scan's detections drive ``update`` (with the GPS-derived beacon ids under
    ``association="known"``; detections without an id are ignored then). Positions are
    interpolated to the GPS times from the start on."""
    if association not in ("known", "unknown"):
        raise ValueError(f"association must be 'known' or 'unknown', got {association!r}")
    odo, veh = data.odometry, data.vehicle
    t0 = data.gt_pose[0, 0]
    start = int(np.searchsorted(odo[:, 0], t0))
    pose = data.start_pose
    if filt is not None:
        filt.reset(pose, seed=0)
    det = data.detections
    scan_of = det[:, 0].astype(int)
    scan_idx = 0
    n_scans = len(data.scan_times)
    times, xy = [t0], [pose[:2].copy()]
    t_prev = t0
    u = odo[max(start - 1, 0), 1:3]
    nis_sum, nis_dof = 0.0, 0
    for k in range(start, len(odo)):
        t = odo[k, 0]
        # scans that happened before this odometry sample
        while scan_idx < n_scans and data.scan_times[scan_idx] <= t:
            ts = data.scan_times[scan_idx]
            if ts > t_prev:
                pose = _advance(filt, pose, u, ts - t_prev, veh)
                t_prev = ts
            if filt is not None and update:
                rows = det[scan_of == scan_idx]
                z = rows[:, 2:4]
                ids = rows[:, 4].astype(int)
                if association == "known":
                    keep = ids >= 0
                    z, ids = z[keep], ids[keep]
                    filt.update(z, ids)
                else:
                    filt.update(z, None)
                innov = getattr(filt, "last_innovation", None)
                if innov is not None and len(z):
                    nu, s = innov
                    nis_sum += float(nu @ np.linalg.solve(s, nu))
                    nis_dof += len(nu)
                pose = filt.belief().pose_mean
            scan_idx += 1
        pose = _advance(filt, pose, u, t - t_prev, veh)
        t_prev = t
        u = odo[k, 1:3]
        times.append(t)
        xy.append(pose[:2].copy())
    times, xy = np.array(times), np.array(xy)
    g = data.gps[data.gps[:, 0] >= t0]
    g = g[g[:, 0] <= times[-1]]
    est = np.stack([np.interp(g[:, 0], times, xy[:, 0]), np.interp(g[:, 0], times, xy[:, 1])], 1)
    err = np.hypot(*(est - g[:, 1:3]).T)
    beacon_rmse, mapped = math.nan, 0
    if filt is not None and update:
        b = filt.belief()
        if association == "known":
            ok = (b.landmark_ids >= 0) & (b.landmark_ids < len(data.beacons))
            e = b.landmark_means[ok] - data.beacons[b.landmark_ids[ok]]
        else:
            from scipy.optimize import linear_sum_assignment

            dist = np.hypot(*(b.landmark_means[:, None] - data.beacons[None]).transpose(2, 0, 1))
            r, c = linear_sum_assignment(dist)
            e = b.landmark_means[r] - data.beacons[c]
        mapped = int(b.n_landmarks)
        beacon_rmse = float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if len(e) else math.nan
    return ReplayResult(times=g[:, 0], est_xy=est, gps_xy=g[:, 1:3],
                        position_rmse=float(np.sqrt(np.mean(err**2))), beacon_rmse=beacon_rmse,
                        beacons_mapped=mapped,
                        nis_per_dof=nis_sum / nis_dof if nis_dof else math.nan)


def _advance(filt, pose, u, dt, veh):
    if dt <= 0:
        return pose
    if filt is None:
        return motion(pose, u, dt, veh)
    filt.predict(u, dt)
    return filt.belief().pose_mean
