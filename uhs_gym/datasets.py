"""Real recorded datasets: loaders that validate the documented text formats, and a
replay driver that feeds a filter the recorded odometry and detections in time order.

The project does not ship the data: :func:`data_root` finds a dataset's folder (an
explicit directory, else ``$UHS_GYM_DATA``, else ``shared/data`` beside the project
checkout — never relative to the current directory). Malformed input raises
``ValueError`` naming the file and the line.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from uhs_gym.geometry import wrap_angle
from uhs_gym.models.vehicle import VehicleParams, motion

#: environment variable naming the folder that holds the dataset folders
DATA_ENV = "UHS_GYM_DATA"
#: the files each loader reads
DATASET_FILES = {
    "acfr_car_park": ("odometry.txt", "laser_scans.txt", "beacon_detections.txt", "gps.txt",
                      "beacons_groundtruth.txt", "groundtruth_pose_derived.txt"),
    "victoria_park": ("odometry.txt", "laser_scans.txt", "tree_detections.txt", "gps.txt"),
}


def default_data_dir() -> Path:
    """``$UHS_GYM_DATA`` if set, else ``<checkout>/../shared/data`` (resolved from this
    file, so the current directory does not matter)."""
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env).expanduser().resolve()
    return Path(__file__).resolve().parents[2] / "shared" / "data"


def data_root(name: str, data_dir: str | Path | None = None) -> Path:
    """Folder of dataset ``name`` under ``data_dir`` (default :func:`default_data_dir`).
    Raises ``FileNotFoundError`` naming the missing files, where it looked and how to get
    them."""
    if name not in DATASET_FILES:
        raise ValueError(f"dataset must be one of {sorted(DATASET_FILES)}, got {name!r}")
    base = Path(data_dir).expanduser().resolve() if data_dir is not None else \
        default_data_dir()
    folder = base / name
    for p in (base, folder):
        if p.exists() and not p.is_dir():
            raise FileNotFoundError(f"dataset {name!r}: {p} is a file, not the folder of the "
                                    "datasets (given data dir, or $UHS_GYM_DATA)")
    missing = [f for f in DATASET_FILES[name] if not (folder / f).is_file()]
    if missing:
        how = ("pass --data-dir DIR (or data_dir=) or set $UHS_GYM_DATA to the folder "
               f"holding {name}/; the README's 'Datasets' section says where the "
               "originals are published and how the derived files are made")
        raise FileNotFoundError(f"dataset {name!r}: missing {', '.join(missing)} in "
                                f"{folder} ({'given' if data_dir is not None else 'default'} "
                                f"data dir {base}); {how}")
    return folder


def load_table(path: str | Path, n_cols: int, *, min_rows: int = 1,
               with_lines: bool = False):
    """Whitespace-separated numeric table, ``#`` comments allowed; every row must have
    ``n_cols`` finite numbers and the file must be UTF-8 text. With ``with_lines`` also
    returns each row's line number in the file (for error messages)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    rows, lines = [], []
    with open(path, "rb") as fh:
        for lineno, raw in enumerate(fh, start=1):
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ValueError(f"{path}:{lineno}: not UTF-8 text (byte "
                                 f"{raw[exc.start]:#04x} at column {exc.start + 1})") from None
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
            lines.append(lineno)
    if len(rows) < min_rows:
        raise ValueError(f"{path}: expected at least {min_rows} data rows, got {len(rows)}")
    table = np.array(rows)
    return (table, np.array(lines)) if with_lines else table


class _Table:
    """A loaded table with its file and line numbers, for errors that name the line."""

    def __init__(self, path: Path, n_cols: int) -> None:
        self.path = path
        self.data, self.lines = load_table(path, n_cols, with_lines=True)

    def fail(self, row: int, rule: str) -> None:
        raise ValueError(f"{self.path}:{int(self.lines[row])}: {rule}")

    def increasing(self, col: int, what: str = "time") -> None:
        bad = np.flatnonzero(np.diff(self.data[:, col]) < 0)
        if bad.size:
            self.fail(int(bad[0]) + 1, f"{what} goes backwards ({self.data[bad[0] + 1, col]:g} "
                      f"after {self.data[bad[0], col]:g})")


def _check_integers(t: _Table, col: int, what: str) -> None:
    bad = np.flatnonzero(np.mod(t.data[:, col], 1) != 0)
    if bad.size:
        t.fail(int(bad[0]), f"{what} must be an integer, got {t.data[bad[0], col]:g}")


def _check_covers(t: _Table, col: int, odo: _Table, what: str, slack: float = 10.0) -> None:
    """``t``'s times must span the odometry's (within ``slack`` s): a file cut short at a
    line boundary parses cleanly and would otherwise load part of the run."""
    t0, t1 = t.data[0, col], t.data[-1, col]
    o0, o1 = odo.data[0, 0], odo.data[-1, 0]
    if t0 > o0 + slack or t1 < o1 - slack:
        raise ValueError(f"{t.path}: {what} span {t0:.2f}..{t1:.2f} s but the odometry runs "
                         f"{o0:.2f}..{o1:.2f} s: the file looks truncated")


@dataclass(frozen=True)
class RecordedRun:
    """A recorded run in one layout, whatever the dataset.

    Attributes:
        name: dataset label.
        odometry: ``(T, 3)`` ``time [s], u_0, u_1`` — ``(v_e, steer)`` for the car,
            ``(v, omega)`` for a unicycle robot; held between samples.
        scan_times: ``(S,)`` [s].
        detections: ``(D, 5)`` ``scan index, time, range [m], bearing [rad], id`` (id -1
            when the dataset has no correspondence for it).
        reference: ``(G, 3)`` ``time, x, y`` of the reference track (GPS, Vicon) [s, m].
        start_pose: ``(3,)`` initial pose in the reference frame.
        vehicle: the motion model to replay with.
        landmarks: ``(L, 2)`` surveyed landmarks (or ``None``), ids ``landmark_ids``.
        extras: dataset-specific arrays.
    """

    name: str
    odometry: np.ndarray
    scan_times: np.ndarray
    detections: np.ndarray
    reference: np.ndarray
    start_pose: np.ndarray
    vehicle: VehicleParams
    landmarks: np.ndarray | None = None
    landmark_ids: np.ndarray | None = None
    extras: dict = field(default_factory=dict)


def _car_files(d: Path, det_name: str, det_cols: int):
    """Odometry, scans and detections of the ACFR car datasets, checked against each
    other: scans numbered 0..S-1 in time order, every detection in a known scan at that
    scan's time with a non-negative range, as many detections per scan as the scan file
    lists, and the scans spanning the odometry."""
    odo = _Table(d / "odometry.txt", 3)
    scans = _Table(d / "laser_scans.txt", 3)
    det = _Table(d / det_name, det_cols)
    odo.increasing(0)
    scans.increasing(1)
    det.increasing(1)
    _check_integers(scans, 0, "scan_index")
    bad = np.flatnonzero(scans.data[:, 0] != np.arange(len(scans.data)))
    if bad.size:
        scans.fail(int(bad[0]), f"scan_index must count 0, 1, 2, ... in order, got "
                                f"{scans.data[bad[0], 0]:g} at position {int(bad[0])}")
    _check_integers(scans, 2, "the detection count")
    _check_integers(det, 0, "scan_index")
    det.increasing(0, "scan_index")
    idx = det.data[:, 0]
    bad = np.flatnonzero((idx < 0) | (idx >= len(scans.data)))
    if bad.size:
        det.fail(int(bad[0]), f"scan_index {idx[bad[0]]:g} outside 0..{len(scans.data) - 1}")
    bad = np.flatnonzero(det.data[:, 2] < 0)
    if bad.size:
        det.fail(int(bad[0]), f"range must be >= 0, got {det.data[bad[0], 2]:g}")
    bad = np.flatnonzero(np.abs(det.data[:, 1] - scans.data[idx.astype(int), 1]) > 1e-6)
    if bad.size:
        det.fail(int(bad[0]), f"time {det.data[bad[0], 1]:g} differs from scan "
                              f"{idx[bad[0]]:g}'s time {scans.data[int(idx[bad[0]]), 1]:g}")
    counts = np.bincount(idx.astype(int), minlength=len(scans.data))
    bad = np.flatnonzero(counts != scans.data[:, 2])
    if bad.size:
        scans.fail(int(bad[0]), f"scan {int(bad[0])} lists {scans.data[bad[0], 2]:g} "
                                f"detections but {det.path.name} holds {counts[bad[0]]}")
    _check_covers(scans, 1, odo, "scan times")
    return odo, scans.data, det.data


def load_acfr_car_park(directory: str | Path) -> RecordedRun:
    """ACFR car park (Nebot): utility car, 15 surveyed beacons, kinematic GPS of the laser
    point; ids are the GPS-derived beacon associations (for known-association runs)."""
    d = Path(directory)
    odo, scans, det = _car_files(d, "beacon_detections.txt", 9)
    gps_t = _Table(d / "gps.txt", 3)
    gps_t.increasing(0)
    _check_covers(gps_t, 0, odo, "GPS times")
    gps, odo = gps_t.data, odo.data
    beacons = load_table(d / "beacons_groundtruth.txt", 3)
    gt = load_table(d / "groundtruth_pose_derived.txt", 8)
    order = np.argsort(beacons[:, 0])
    return RecordedRun(
        name="acfr_car_park", odometry=odo, scan_times=scans[:, 1],
        detections=det[:, [0, 1, 2, 4, 7]], reference=gps, start_pose=gt[0, 1:4].copy(),
        vehicle=VehicleParams.acfr(), landmarks=beacons[order, 1:3],
        landmark_ids=beacons[order, 0].astype(np.int64),
        extras={"gt_pose": gt[:, :4], "start_time": float(gt[0, 0])})


def load_victoria_park(directory: str | Path, max_gps_speed: float = 15.0) -> RecordedRun:
    """Victoria Park (Guivant & Nebot): trees without ids, GPS with dropouts. GPS fixes
    implying a jump faster than ``max_gps_speed`` [m/s] are dropped from the reference.
    The start pose is the first GPS fix with heading 35.5 deg (SOURCE.md)."""
    d = Path(directory)
    odo, scans, det = _car_files(d, "tree_detections.txt", 6)
    gps_t = _Table(d / "gps.txt", 3)
    gps_t.increasing(0)
    _check_covers(gps_t, 0, odo, "GPS times")
    gps, odo = gps_t.data, odo.data
    keep = [0]
    for i in range(1, len(gps)):
        j = keep[-1]
        dt = max(gps[i, 0] - gps[j, 0], 1e-3)
        if math.hypot(*(gps[i, 1:] - gps[j, 1:])) / dt <= max_gps_speed:
            keep.append(i)
    det5 = np.column_stack([det[:, 0], det[:, 1], det[:, 2], det[:, 4], -np.ones(len(det))])
    return RecordedRun(
        name="victoria_park", odometry=odo, scan_times=scans[:, 1], detections=det5,
        reference=gps[keep], start_pose=np.array([gps[0, 1], gps[0, 2], math.radians(35.5)]),
        vehicle=VehicleParams.acfr(),
        extras={"gps_raw": gps, "start_time": float(odo[0, 0]), "diameters": det[:, 5]})


def load_utias(directory: str | Path, robot: int = 1) -> RecordedRun:
    """UTIAS MRCLAM (Leung et al.): a differential-drive robot, camera range/bearing to 15
    landmarks (barcodes mapped to subject ids 6-20; other robots and misreads dropped),
    Vicon ground truth. Times start at the first ground-truth stamp."""
    d = Path(directory)
    if robot not in range(1, 6):
        raise ValueError(f"robot must be in 1..5, got {robot!r}")
    bc_t = _Table(d / "Barcodes.dat", 2)
    lm = load_table(d / "Landmark_Groundtruth.dat", 5)
    tables = {k: _Table(d / f"Robot{robot}_{k}.dat", n)
              for k, n in (("Groundtruth", 4), ("Odometry", 3), ("Measurement", 4))}
    for t in tables.values():
        t.increasing(0)
    for k in ("Groundtruth", "Measurement"):
        _check_covers(tables[k], 0, tables["Odometry"], f"{k.lower()} times")
    gt, odo, ms = (tables[k].data for k in ("Groundtruth", "Odometry", "Measurement"))
    bc = bc_t.data
    _check_integers(bc_t, 0, "subject")
    # every robot (1-5) and every surveyed landmark needs its barcode, or its sightings
    # would be dropped as misreads without a word
    needed = set(range(1, 6)) | set(lm[:, 0].astype(int).tolist())
    missing = sorted(needed - set(bc[:, 0].astype(int).tolist()))
    if missing:
        raise ValueError(f"{bc_t.path}: no barcode for subjects {missing} (robots 1-5 and "
                         "the landmarks of Landmark_Groundtruth.dat need one each)")
    t0 = gt[0, 0]
    for arr in (gt, odo, ms):
        arr[:, 0] -= t0
    b2s = {int(b): int(s) for s, b in bc}
    sid = np.array([b2s.get(int(b), -1) for b in ms[:, 1]])
    ms, sid = ms[sid >= 6], sid[sid >= 6]
    times, scan = np.unique(ms[:, 0], return_inverse=True)
    det = np.column_stack([scan, ms[:, 0], ms[:, 2], ms[:, 3], sid])
    t_start = odo[0, 0]
    start = np.array([np.interp(t_start, gt[:, 0], gt[:, 1]), np.interp(t_start, gt[:, 0],
                                                                        gt[:, 2]),
                      gt[np.searchsorted(gt[:, 0], t_start).clip(0, len(gt) - 1), 3]])
    return RecordedRun(
        name=f"utias_{d.name}_robot{robot}", odometry=odo, scan_times=times, detections=det,
        reference=gt[:, :3], start_pose=start, vehicle=VehicleParams.unicycle(),
        landmarks=lm[:, 1:3], landmark_ids=lm[:, 0].astype(np.int64),
        extras={"groundtruth": gt, "start_time": float(t_start)})


@dataclass
class ReplayResult:
    """Estimated positions at the reference times and the errors."""

    times: np.ndarray
    est_xy: np.ndarray
    ref_xy: np.ndarray
    position_rmse: float
    landmark_rmse: float
    landmarks_mapped: int
    nis_per_dof: float
    #: estimated poses ``(T, 3)`` at the reference times (heading interpolated unwrapped)
    est_pose: np.ndarray | None = None
    #: every estimated pose of the replay: ``(t [s], x, y, phi)`` rows, one per step
    est_track: np.ndarray | None = None


def _landmark_rmse(run: RecordedRun, belief, association: str) -> float:
    """Map RMSE [m] against the surveyed landmarks: pairs by id under known association,
    by a one-to-one nearest assignment otherwise; NaN without survey or map."""
    if run.landmarks is None or not belief.n_landmarks:
        return math.nan
    if association == "known":
        index = {int(i): n for n, i in enumerate(run.landmark_ids.tolist())}
        pairs = [(m, index[int(i)]) for m, i in enumerate(belief.landmark_ids.tolist())
                 if int(i) in index]
        e = np.array([belief.landmark_means[m] - run.landmarks[n] for m, n in pairs])
    else:
        dist = np.hypot(*(belief.landmark_means[:, None] - run.landmarks[None]).transpose(
            2, 0, 1))
        r, c = linear_sum_assignment(dist)
        e = belief.landmark_means[r] - run.landmarks[c]
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if len(e) else math.nan


def _replay_span(run: RecordedRun, association: str, t_end, max_range, min_range
                 ) -> tuple[float, float]:
    """The checked arguments of :func:`replay`: its start and end times on the run's clock."""
    if association not in ("known", "unknown"):
        raise ValueError(f"association must be 'known' or 'unknown', got {association!r}")
    if max_range is not None and not (math.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be > 0 or None, got {max_range!r}")
    if not (math.isfinite(min_range) and 0 <= min_range < (max_range or math.inf)):
        raise ValueError(f"min_range must be in [0, max_range), got {min_range!r}")
    odo = run.odometry
    t0 = run.extras.get("start_time", float(odo[0, 0]))
    if t_end is None:
        return t0, float(odo[-1, 0])
    if isinstance(t_end, bool) or not isinstance(t_end, (int, float, np.integer, np.floating)):
        raise ValueError(f"t_end must be a time [s] on the run's clock or None, got {t_end!r}")
    if not (math.isfinite(t_end) and t_end > t0):
        raise ValueError(f"t_end must be finite and after the run's start ({t0:.3f} s on its "
                         f"clock), got {t_end!r}")
    return t0, float(t_end)


def replay(run: RecordedRun, filt=None, association: str = "known", update: bool = True,
           t_end: float | None = None, max_range: float | None = None,
           min_range: float = 0.0, seed: int = 0) -> ReplayResult:
    """Replay a recorded run through ``filt`` (``None`` or ``update=False``: dead
    reckoning with the run's motion model). Odometry drives ``predict`` with a zero-order
    hold; each scan's detections drive ``update`` (with the dataset's ids under
    ``association="known"``, detections without an id ignored). Detections outside
    ``[min_range, max_range]`` [m] are not used (a far tree is seen too rarely to be
    re-associated and would start a new landmark each time). Positions are interpolated
    to the reference times from the start on (until ``t_end``, on the dataset's clock).
    ``seed``: the filter's generator seed (its particles' draws)."""
    t0, t_end = _replay_span(run, association, t_end, max_range, min_range)
    odo, veh = run.odometry, run.vehicle
    start = int(np.searchsorted(odo[:, 0], t0))
    pose = run.start_pose.copy()
    if filt is not None:
        filt.reset(pose, seed=seed)
    det = run.detections
    if np.any(det[:, 2] < 0):
        raise ValueError(f"run.detections holds negative ranges (row "
                         f"{int(np.flatnonzero(det[:, 2] < 0)[0])}): a loader lets none through")
    in_range = det[:, 2] >= min_range
    if max_range is not None:
        in_range &= det[:, 2] <= max_range
    det = det[in_range]
    scan_of = det[:, 0].astype(int)
    bounds = np.searchsorted(scan_of, np.arange(len(run.scan_times) + 1))
    scan_idx = int(np.searchsorted(run.scan_times, t0))
    times, xy = [t0], [pose.copy()]
    t_prev = t0
    u = odo[max(start - 1, 0), 1:3]
    nis_sum, nis_dof = 0.0, 0
    for k in range(start, len(odo)):
        t = odo[k, 0]
        if t > t_end:
            break
        while scan_idx < len(run.scan_times) and run.scan_times[scan_idx] <= t:
            ts = run.scan_times[scan_idx]
            if ts > t_prev:
                pose = _advance(filt, pose, u, ts - t_prev, veh)
                t_prev = ts
            if filt is not None and update:
                rows = det[bounds[scan_idx]: bounds[scan_idx + 1]]
                z, ids = rows[:, 2:4], rows[:, 4].astype(int)
                if association == "known":
                    keep = ids >= 0
                    filt.update(z[keep], ids[keep])
                else:
                    filt.update(z, None)
                innov = getattr(filt, "last_innovation", None)
                if innov is not None and len(z):
                    nu, s = innov
                    nis_sum += float(nu @ np.linalg.solve(s, nu))
                    nis_dof += len(nu)
                pose = filt.belief(joint=False).pose_mean
            scan_idx += 1
        pose = _advance(filt, pose, u, t - t_prev, veh)
        t_prev = t
        u = odo[k, 1:3]
        times.append(t)
        xy.append(pose.copy())
    times, track = np.array(times), np.array(xy)
    ref = run.reference[(run.reference[:, 0] >= t0) & (run.reference[:, 0] <= times[-1])]
    est_pose = np.stack([np.interp(ref[:, 0], times, track[:, 0]),
                         np.interp(ref[:, 0], times, track[:, 1]),
                         wrap_angle(np.interp(ref[:, 0], times, np.unwrap(track[:, 2])))],
                        axis=1)
    est = est_pose[:, :2]
    err = np.hypot(*(est - ref[:, 1:3]).T)
    lm_rmse, mapped = math.nan, 0
    if filt is not None and update:
        b = filt.belief()
        mapped = int(b.n_landmarks)
        lm_rmse = _landmark_rmse(run, b, association)
    return ReplayResult(times=ref[:, 0], est_xy=est, ref_xy=ref[:, 1:3],
                        position_rmse=float(np.sqrt(np.mean(err**2))) if len(err) else math.nan,
                        landmark_rmse=lm_rmse, landmarks_mapped=mapped,
                        nis_per_dof=nis_sum / nis_dof if nis_dof else math.nan,
                        est_pose=est_pose, est_track=np.column_stack([times, track]))


def replay_acfr(data: RecordedRun, filt=None, association: str = "known",
                update: bool = True) -> ReplayResult:
    """:func:`replay` (kept for the ACFR examples)."""
    return replay(data, filt, association, update)


def _advance(filt, pose, u, dt, veh):
    if dt <= 0:
        return pose
    if filt is None:
        return motion(pose, u, dt, veh)
    filt.predict(u, dt)
    return filt.belief(joint=False).pose_mean
