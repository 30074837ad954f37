"""Make the text files the dataset loaders read from the published ``.mat`` files.

ACFR car park
-------------

The ACFR car-park data (E. Nebot, University of Sydney) circulate as ``data_set.mat``
(odometry, kinematic GPS, SICK laser scans with intensities) and ``beac_juan3.mat`` (the
15 surveyed beacons). :func:`convert_acfr_car_park` writes, next to nothing else:

* ``odometry.txt`` — ``time_s speed_mps steering_rad`` (``Time_VS``, ``Velocity``,
  ``Steering``);
* ``gps.txt`` — ``time_s x_m y_m`` (``TimeGPS``, ``GPSLon``, ``GPSLat``: the laser point);
* ``beacons_groundtruth.txt`` — ``beacon_id x_m y_m`` (rows of ``estbeac``);
* ``groundtruth_pose_derived.txt`` — ``time_s x_laser y_laser heading_rad x_rear y_rear
  gps_speed heading_valid``: the heading is the GPS track direction (central differences)
  minus the laser point's slip angle ``atan2(a tan(delta) / L, 1 - b tan(delta) / L)``,
  interpolated where the GPS speed is below 0.5 m/s (``heading_valid = 0``);
* ``laser_scans.txt`` and ``beacon_detections.txt`` — beacons extracted from each scan
  by :func:`extract_beacons` (beams with intensity > 0 and range < 80 m, runs joined
  across gaps of up to 3 beams, the mean range and mean beam angle of each run), each
  associated with the nearest surveyed beacon within 1 m of its projection from the
  derived pose (``gt_beacon_id``, -1 if none) — for evaluation and known-association runs
  only, never sensor input.

The vehicle geometry is the car's (``L = 2.83, a = 3.78, b = 0.50`` m).

Victoria Park
-------------
:func:`convert_victoria_park` reads ACFR's ``aa3_dr.mat`` (dead reckoning: ``time`` [ms],
``speed``, ``steering``), ``aa3_gpsx.mat`` (``timeGps`` [ms], ``Lo_m``, ``La_m``) and the
tree detections of every scan of ``aa3_lsr2.mat`` as ``VictoriaParkSinSincronizar.mat``
carries them (``TLsr`` [s], ``zt``: per scan a 3xM array of range [m], laser bearing
[rad, 0 = right, pi/2 = ahead] and diameter [m], the output of ACFR's
``detectTreesI16.m``), and writes ``odometry.txt``, ``gps.txt``, ``laser_scans.txt`` and
``tree_detections.txt`` (units and layout change, the values do not).

The module needs only numpy and scipy (``scipy.io.loadmat``); ``python -m
uhs_gym.dataset_convert {acfr,victoria} RAW_DIR OUT_DIR`` runs either conversion.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from uhs_gym.geometry import wrap_angle

#: the car's wheelbase and the laser's position in the rear-axle frame [m]
ACFR_L, ACFR_A, ACFR_B = 2.83, 3.78, 0.50
#: beams per scan (0 to 180 deg in 0.5 deg steps)
BEAMS = 361


def extract_beacons(ranges: np.ndarray, intensity: np.ndarray, max_range: float = 80.0,
                    max_gap: int = 3) -> list[tuple[float, float, int, int]]:
    """Beacons in one scan: ``[(range [m], bearing_laser [rad], n_beams, max_intensity)]``
    for each run of reflective beams (intensity > 0, range < ``max_range``) whose beam
    indices are at most ``max_gap`` apart; bearing 0 = right, pi/2 = ahead."""
    ranges = np.asarray(ranges, dtype=float)
    intensity = np.asarray(intensity)
    if ranges.shape != intensity.shape or ranges.ndim != 1:
        raise ValueError(f"ranges and intensity must be equal 1-D arrays, got "
                         f"{ranges.shape} and {intensity.shape}")
    idx = np.flatnonzero((intensity > 0) & (ranges < max_range))
    if idx.size == 0:
        return []
    angles = np.linspace(0.0, math.pi, ranges.size)
    splits = np.flatnonzero(np.diff(idx) > max_gap) + 1
    out = []
    for run in np.split(idx, splits):
        out.append((float(ranges[run].mean()), float(angles[run].mean()), int(run.size),
                    int(intensity[run].max())))
    return out


def derived_pose(t_gps: np.ndarray, x: np.ndarray, y: np.ndarray, t_odo: np.ndarray,
                 steering: np.ndarray, min_speed: float = 0.5) -> np.ndarray:
    """``(G, 8)`` rows of ``groundtruth_pose_derived.txt`` from the GPS track and the
    steering (see the module docstring)."""
    vx, vy = np.gradient(x, t_gps), np.gradient(y, t_gps)
    speed = np.hypot(vx, vy)
    delta = np.interp(t_gps, t_odo, steering)
    tan_d = np.tan(delta)
    phi = np.arctan2(vy, vx) - np.arctan2(ACFR_A * tan_d / ACFR_L, 1.0 - ACFR_B * tan_d / ACFR_L)
    valid = speed >= min_speed
    if valid.sum() >= 2:
        phi = wrap_angle(np.interp(t_gps, t_gps[valid], np.unwrap(phi[valid])))
    c, s = np.cos(phi), np.sin(phi)
    xr = x - (c * ACFR_A - s * ACFR_B)
    yr = y - (s * ACFR_A + c * ACFR_B)
    return np.column_stack([t_gps, x, y, phi, xr, yr, speed, valid.astype(float)])


def _writer(out: Path, paths: dict[str, Path]):
    """``write(name, rows, fmt, header)``: one text table into ``out`` (created), its
    path recorded in ``paths``."""
    out.mkdir(parents=True, exist_ok=True)

    def write(name: str, rows, fmt: list[str], header: str) -> None:
        path = out / name
        np.savetxt(path, np.asarray(rows, dtype=float).reshape(-1, len(fmt)), fmt=fmt,
                   header=header)
        paths[name] = path

    return write


def convert_acfr_car_park(raw_dir: str | Path, out_dir: str | Path) -> dict[str, Path]:
    """Read ``raw_dir/data_set.mat`` and ``raw_dir/beac_juan3.mat``; write the six text
    files into ``out_dir`` (created). Returns ``{file name: path}``."""
    from scipy.io import loadmat

    raw, out = Path(raw_dir), Path(out_dir)
    missing = [f for f in ("data_set.mat", "beac_juan3.mat") if not (raw / f).is_file()]
    if missing:
        raise FileNotFoundError(f"{raw}: missing {', '.join(missing)} (the ACFR car-park "
                                "originals; see the README's Datasets section)")
    d = loadmat(raw / "data_set.mat")
    need = ("Time_VS", "Velocity", "Steering", "TimeGPS", "GPSLon", "GPSLat", "TimeLaser",
            "Laser", "Intensity")
    absent = [k for k in need if k not in d]
    if absent:
        raise ValueError(f"{raw / 'data_set.mat'}: variables {absent} missing")
    beacons = loadmat(raw / "beac_juan3.mat").get("estbeac")
    if beacons is None or beacons.ndim != 2 or beacons.shape[1] != 2:
        raise ValueError(f"{raw / 'beac_juan3.mat'}: needs estbeac, an (L, 2) array")
    t_odo, vel, steer = (d[k].ravel().astype(float) for k in ("Time_VS", "Velocity",
                                                               "Steering"))
    t_gps, gx, gy = (d[k].ravel().astype(float) for k in ("TimeGPS", "GPSLon", "GPSLat"))
    t_las = d["TimeLaser"].ravel().astype(float)
    laser, inten = np.asarray(d["Laser"], float), np.asarray(d["Intensity"])
    if laser.shape != (t_las.size, BEAMS) or inten.shape != laser.shape:
        raise ValueError(f"Laser and Intensity must be ({t_las.size}, {BEAMS}), got "
                         f"{laser.shape} and {inten.shape}")
    paths: dict[str, Path] = {}
    write = _writer(out, paths)

    write("odometry.txt", np.column_stack([t_odo, vel, steer]), ["%.3f", "%.7f", "%.8f"],
          "ACFR car park odometry from data_set.mat (Time_VS, Velocity, Steering)\n"
          "columns: time_s  speed_mps  steering_rad")
    write("gps.txt", np.column_stack([t_gps, gx, gy]), ["%.3f", "%.6f", "%.6f"],
          "ACFR car park kinematic GPS of the laser point (TimeGPS, GPSLon, GPSLat)\n"
          "columns: time_s  x_m  y_m")
    write("beacons_groundtruth.txt", np.column_stack([np.arange(len(beacons)), beacons]),
          ["%d", "%.6f", "%.6f"], "surveyed beacons (estbeac)\ncolumns: beacon_id  x_m  y_m")
    pose = derived_pose(t_gps, gx, gy, t_odo, steer)
    write("groundtruth_pose_derived.txt", pose,
          ["%.3f", "%.6f", "%.6f", "%.6f", "%.6f", "%.6f", "%.4f", "%d"],
          "DERIVED pose from the GPS track (uhs_gym.dataset_convert)\ncolumns: time_s  "
          "x_laser_m  y_laser_m  heading_rad  x_rear_axle_m  y_rear_axle_m  gps_speed_mps  "
          "heading_valid")
    phi_u = np.unwrap(pose[:, 3])
    dets, scans = [], []
    for k, t in enumerate(t_las):
        found = extract_beacons(laser[k], inten[k])
        scans.append((k, t, len(found)))
        px, py = np.interp(t, t_gps, gx), np.interp(t, t_gps, gy)
        phi = np.interp(t, t_gps, phi_u)
        for r, bl, nb, mi in found:
            b = bl - math.pi / 2.0
            p = np.array([px + r * math.cos(phi + b), py + r * math.sin(phi + b)])
            dist = np.hypot(*(beacons - p).T)
            j = int(np.argmin(dist))
            gid, res = (j, float(dist[j])) if dist[j] <= 1.0 else (-1, float(dist[j]))
            dets.append((k, t, r, bl, b, nb, mi, gid, res))
    write("laser_scans.txt", scans, ["%d", "%.3f", "%d"],
          "ACFR car park laser scan times (TimeLaser)\n"
          "columns: scan_index  time_s  n_beacon_detections")
    write("beacon_detections.txt", dets,
          ["%d", "%.3f", "%.4f", "%.6f", "%.6f", "%d", "%d", "%d", "%.4f"],
          "beacons extracted from the laser scans (uhs_gym.dataset_convert)\ncolumns: "
          "scan_index  time_s  range_m  bearing_laser_rad  bearing_rad  n_beams  "
          "max_intensity  gt_beacon_id  gt_residual_m")
    return paths


VICTORIA_FILES = ("aa3_dr.mat", "aa3_gpsx.mat", "VictoriaParkSinSincronizar.mat")


def _column(d: dict, key: str, path: Path) -> np.ndarray:
    if key not in d:
        raise ValueError(f"{path}: variable {key!r} missing")
    return np.asarray(d[key]).ravel()


def convert_victoria_park(raw_dir: str | Path, out_dir: str | Path) -> dict[str, Path]:
    """Read the three Victoria Park originals (:data:`VICTORIA_FILES`) in ``raw_dir``;
    write the four text files into ``out_dir`` (created). Returns ``{file name: path}``."""
    from scipy.io import loadmat

    raw, out = Path(raw_dir), Path(out_dir)
    missing = [f for f in VICTORIA_FILES if not (raw / f).is_file()]
    if missing:
        raise FileNotFoundError(f"{raw}: missing {', '.join(missing)} (the Victoria Park "
                                "originals; see the README's Datasets section)")
    dr_path, gps_path, det_path = (raw / f for f in VICTORIA_FILES)
    dr, gps, det = loadmat(dr_path), loadmat(gps_path), loadmat(det_path)
    t_odo = _column(dr, "time", dr_path).astype(float) / 1000.0
    speed = _column(dr, "speed", dr_path).astype(float)
    steer = _column(dr, "steering", dr_path).astype(float)
    t_gps = _column(gps, "timeGps", gps_path).astype(float) / 1000.0
    gx = _column(gps, "Lo_m", gps_path).astype(float)
    gy = _column(gps, "La_m", gps_path).astype(float)
    t_las = _column(det, "TLsr", det_path).astype(float)
    zt = _column(det, "zt", det_path)
    if not (t_odo.size == speed.size == steer.size and t_gps.size == gx.size == gy.size):
        raise ValueError(f"{raw}: time, speed and steering (and timeGps, Lo_m, La_m) must "
                         f"have equal lengths, got {t_odo.size}, {speed.size}, {steer.size} "
                         f"({t_gps.size}, {gx.size}, {gy.size})")
    if zt.size != t_las.size:
        raise ValueError(f"{det_path}: zt has {zt.size} scans, TLsr {t_las.size}")
    scans, dets = [], []
    for k, (t, z) in enumerate(zip(t_las, zt, strict=True)):
        z = np.asarray(z, dtype=float)
        if z.size == 0:
            z = np.zeros((3, 0))
        if z.ndim != 2 or z.shape[0] != 3:
            raise ValueError(f"{det_path}: zt[{k}] must be 3xM (range; bearing; diameter), "
                             f"got shape {z.shape}")
        scans.append((k, t, z.shape[1]))
        for r, bl, diam in z.T:
            dets.append((k, t, r, bl, bl - math.pi / 2.0, diam))
    paths: dict[str, Path] = {}
    write = _writer(out, paths)

    write("odometry.txt", np.column_stack([t_odo, speed, steer]), ["%.3f", "%.7f", "%.9f"],
          "Victoria Park (ACFR) dead reckoning, converted from aa3_dr.mat\n"
          "columns: time_s  speed_mps  steering_rad\n"
          "time_s = aa3_dr.time [ms] / 1000 (dataset clock); speed from rear-left wheel "
          "encoder; steering = front wheel angle")
    write("gps.txt", np.column_stack([t_gps, gx, gy]), ["%.3f", "%.6f", "%.6f"],
          "Victoria Park (ACFR) GPS, converted from aa3_gpsx.mat (unreliable: jumps and "
          "gaps, up to 58 s)\ncolumns: time_s  x_m (=Lo_m, east)  y_m (=La_m, north)")
    write("laser_scans.txt", scans, ["%d", "%.3f", "%d"],
          "Victoria Park laser scan times (from VictoriaParkSinSincronizar.mat: TLsr)\n"
          "columns: scan_index(0-based)  time_s  n_trees_detected")
    write("tree_detections.txt", dets, ["%d", "%.3f", "%.6f", "%.8f", "%.8f", "%.6f"],
          "Victoria Park tree detections (from VictoriaParkSinSincronizar.mat: zt, output "
          "of ACFR detectTreesI16 on aa3_lsr2.mat)\n"
          "columns: scan_index(0-based)  time_s  range_m  bearing_laser_rad  bearing_rad  "
          "diameter_m\n"
          "bearing_laser_rad: laser beam angle in [0, pi], 0 = vehicle right, pi/2 = "
          "straight ahead, counter-clockwise positive\n"
          "bearing_rad = bearing_laser_rad - pi/2 (vehicle frame, 0 ahead, left positive); "
          "range/bearing are from the laser, mounted a=3.78 m ahead of rear axle and b=0.5 m "
          "left")
    return paths


CONVERTERS = {"acfr": convert_acfr_car_park, "victoria": convert_victoria_park}


def main(argv: list[str] | None = None) -> int:
    """``python -m uhs_gym.dataset_convert {acfr,victoria} RAW_DIR OUT_DIR``."""

    from uhs_gym import commandline

    ap = commandline.ArgumentParser(prog="python -m uhs_gym.dataset_convert",
                                 description="write a dataset's text files from its "
                                 "published .mat files",
                                 formatter_class=commandline.HelpFormatter)
    ap.add_argument("dataset", choices=sorted(CONVERTERS),
                    help="acfr: data_set.mat + beac_juan3.mat; victoria: "
                         + " + ".join(VICTORIA_FILES))
    ap.add_argument("raw_dir", help="folder with the original .mat files")
    ap.add_argument("out_dir", help="folder for the text files (e.g. DATA/acfr_car_park)")
    commandline.add_debug(ap)

    def convert(args) -> int:
        commandline.input_dir("RAW_DIR", args.raw_dir)
        commandline.output_dir("OUT_DIR", args.out_dir)
        for path in CONVERTERS[args.dataset](args.raw_dir, args.out_dir).values():
            print(path)
        return 0

    return commandline.run(ap, convert, argv)


if __name__ == "__main__":
    raise SystemExit(main())
