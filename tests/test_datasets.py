"""Real data: the ACFR car-park loader and replay (data from ../shared/data)."""

import math
from pathlib import Path

import numpy as np
import pytest

from filters import EKFSLAM, UKFSLAM
from uhs_gym.datasets import (
    load_acfr_car_park,
    load_table,
    load_utias,
    load_victoria_park,
    replay,
    replay_acfr,
)

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
ACFR = DATA / "acfr_car_park"
VP = DATA / "victoria_park"
UTIAS = DATA / "utias_mrclam"
needs_acfr = pytest.mark.skipif(not ACFR.is_dir(),
                                reason=f"dataset directory {ACFR} not present")
needs_vp = pytest.mark.skipif(not VP.is_dir(), reason=f"dataset directory {VP} not present")
needs_utias = pytest.mark.skipif(not UTIAS.is_dir(),
                                 reason=f"dataset directory {UTIAS} not present")

Q = np.diag([0.3**2, math.radians(2.0) ** 2])
R = np.diag([0.1**2, math.radians(1.0) ** 2])


@needs_acfr
def test_acfr_loader_row_counts():
    d = load_acfr_car_park(ACFR)
    assert d.odometry.shape == (5001, 3) and d.reference.shape == (626, 3)
    assert d.landmarks.shape == (15, 2) and d.scan_times.shape == (586,)
    assert d.detections.shape == (892, 5) and d.extras["gt_pose"].shape == (626, 4)
    assert d.start_pose[2] == pytest.approx(-2.2, abs=0.01)  # about -126 deg


def test_malformed_files_name_file_and_line(tmp_path):
    bad = tmp_path / "odometry.txt"
    bad.write_text("# header\n1.0 2.0 3.0\n1.1 2.0\n")
    with pytest.raises(ValueError, match=r"odometry.txt:3: expected 3 columns"):
        load_table(bad, 3)
    bad.write_text("1.0 2.0 abc\n")
    with pytest.raises(ValueError, match=r"odometry.txt:1: non-numeric"):
        load_table(bad, 3)
    bad.write_text("1.0 2.0 nan\n")
    with pytest.raises(ValueError, match=r"odometry.txt:1: non-finite"):
        load_table(bad, 3)
    with pytest.raises(FileNotFoundError, match="nothere"):
        load_table(tmp_path / "nothere.txt", 3)


@needs_acfr
def test_acfr_backwards_time_is_reported(tmp_path):
    for f in ACFR.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes()) if f.suffix == ".txt" else None
    lines = (tmp_path / "gps.txt").read_text().splitlines()
    data_rows = [i for i, line in enumerate(lines) if line and not line.startswith("#")]
    i, j = data_rows[5], data_rows[6]
    lines[i], lines[j] = lines[j], lines[i]
    (tmp_path / "gps.txt").write_text("\n".join(lines) + "\n")
    # the error names the file line of the row that went back (data row 7)
    with pytest.raises(ValueError, match=rf"gps.txt:{j + 1}: time goes backwards"):
        load_acfr_car_park(tmp_path)


@needs_acfr
def test_ukf_slam_on_acfr_known_association_beats_dead_reckoning():
    d = load_acfr_car_park(ACFR)
    dr = replay_acfr(d, None)
    ukf = replay_acfr(d, UKFSLAM(vehicle=d.vehicle, motion_noise_cov=Q, sensor_noise_cov=R))
    assert ukf.position_rmse < 1.0
    assert ukf.position_rmse < 0.3 * dr.position_rmse
    assert ukf.landmarks_mapped == 15 and ukf.landmark_rmse < 1.0


@needs_acfr
def test_ekf_slam_on_acfr_unknown_association_with_jcbb():
    # measured: JCBB 0.72 m RMSE, 25 landmarks mapped (15 beacons + near-range clutter);
    # gated NN 1.08 m with 34
    d = load_acfr_car_park(ACFR)
    res = replay_acfr(d, EKFSLAM(vehicle=d.vehicle, motion_noise_cov=Q, sensor_noise_cov=R,
                                 association="jcbb", max_range=30.0, track_management=False),
                      association="unknown")
    assert res.position_rmse < 1.0
    assert 15 <= res.landmarks_mapped <= 30 and res.landmark_rmse < 1.0


@needs_vp
def test_victoria_park_loader_and_short_replay():
    d = load_victoria_park(VP)
    assert d.odometry.shape == (61945, 3) and d.extras["gps_raw"].shape == (4466, 3)
    assert d.scan_times.shape == (7249,) and d.detections.shape == (52974, 5)
    assert np.all(d.detections[:, 4] == -1)  # trees carry no ids
    dr = replay(d, None, t_end=150.0)
    q = np.diag([0.5**2, math.radians(3.0) ** 2])
    r = np.diag([0.2**2, math.radians(1.5) ** 2])

    def ekf(max_range, **kw):
        f = EKFSLAM(vehicle=d.vehicle, motion_noise_cov=q, sensor_noise_cov=r,
                    association="nn", gate_accept=9.21, max_range=30.0, **kw)
        return replay(d, f, association="unknown", t_end=150.0, max_range=max_range)

    near, every = ekf(30.0, track_management=False), ekf(None, track_management=False)
    # measured: 1.57 m against GPS, dead reckoning 11.8 m over the first 128 s
    assert near.position_rmse < 2.5 and near.position_rmse < 0.2 * dr.position_rmse
    # trees beyond 30 m are rarely re-associated: using them maps ~4x as many "trees"
    assert 50 < near.landmarks_mapped < 0.5 * every.landmarks_mapped
    # track management with the laser's real 180-deg footprint: as accurate (measured
    # 1.56 m), about half the "trees" (56 of 107: single sightings are not kept); with
    # the default 360 deg every tree behind the car is "missed" and the map is deleted
    tracked = ekf(30.0, fov_deg=180.0)
    assert tracked.position_rmse < 1.05 * near.position_rmse
    assert 40 < tracked.landmarks_mapped < 0.7 * near.landmarks_mapped
    assert ekf(30.0, fov_deg=360.0).landmarks_mapped < 0.3 * near.landmarks_mapped
    with pytest.raises(ValueError, match="max_range"):
        replay(d, None, t_end=30.0, max_range=-1.0)
    with pytest.raises(ValueError, match="min_range"):
        replay(d, None, t_end=30.0, max_range=10.0, min_range=20.0)


@needs_utias
def test_utias_loader_row_counts_and_unicycle_replay():
    d7 = load_utias(UTIAS / "MRCLAM_Dataset7", robot=1)
    assert d7.extras["groundtruth"].shape == (58389, 4) and d7.odometry.shape == (58598, 3)
    assert d7.detections.shape == (2578, 5)  # landmark measurements only
    assert set(np.unique(d7.detections[:, 4]).astype(int)) <= set(range(6, 21))
    d6 = load_utias(UTIAS / "MRCLAM_Dataset6", robot=3)
    assert d6.odometry.shape == (61158, 3) and d6.detections.shape == (4348, 5)
    assert d7.vehicle.model == "unicycle"
    dr = replay(d7, None)
    q = np.diag([0.05**2, 0.1**2])
    r = np.diag([0.15**2, 0.1**2])
    ekf = replay(d7, EKFSLAM(vehicle=d7.vehicle, motion_noise_cov=q, sensor_noise_cov=r))
    # measured: EKF-SLAM 2.3 m against Vicon, dead reckoning 4.1 m over 900 s
    assert ekf.position_rmse < 0.7 * dr.position_rmse and ekf.landmarks_mapped == 15
    with pytest.raises(ValueError, match="robot"):
        load_utias(UTIAS / "MRCLAM_Dataset7", robot=9)


# ------------------------------------------------------------ corrupted copies of the data


def _copy(src, dst):
    for f in src.iterdir():
        if f.suffix in (".txt", ".dat"):
            (dst / f.name).write_bytes(f.read_bytes())
    return dst


def _edit_row(path, k, edit):
    """Apply ``edit(fields) -> fields`` to data row ``k`` (0-based) of a table file;
    returns that row's 1-based line number."""
    lines = path.read_text().splitlines()
    rows = [i for i, line in enumerate(lines) if line.strip() and not line.startswith("#")]
    i = rows[k]
    lines[i] = " ".join(edit(lines[i].split()))
    path.write_text("\n".join(lines) + "\n")
    return i + 1


@needs_acfr
@pytest.mark.parametrize("case, file, edit, message", [
    ("negative range", "beacon_detections.txt",
     lambda f: f[:2] + ["-" + f[2]] + f[3:], r"range must be >= 0"),
    ("fractional scan index", "beacon_detections.txt",
     lambda f: [f[0] + ".5"] + f[1:], r"scan_index must be an integer"),
    ("scan index out of order", "beacon_detections.txt",
     lambda f: ["0"] + f[1:], r"scan_index goes backwards"),
    ("detection at another scan's time", "beacon_detections.txt",
     lambda f: f[:1] + [str(float(f[1]) + 0.05)] + f[2:], r"time [\d.]+ differs from scan"),
    ("scan count mismatch", "laser_scans.txt",
     lambda f: f[:2] + [str(int(float(f[2])) + 1)], r"scan 40 lists \d+ detections but"),
])
def test_acfr_corruptions_name_file_line_and_rule(tmp_path, case, file, edit, message):
    d = _copy(ACFR, tmp_path)
    line = _edit_row(d / file, 40, edit)
    with pytest.raises(ValueError, match=rf"{file}:{line}: {message}"):
        load_acfr_car_park(d)


@needs_acfr
def test_non_utf8_byte_even_in_a_comment_names_file_and_line(tmp_path):
    d = _copy(ACFR, tmp_path)
    raw = (d / "odometry.txt").read_bytes().split(b"\n")
    raw.insert(3, b"# a comment with a Latin-1 \xe9")
    (d / "odometry.txt").write_bytes(b"\n".join(raw))
    with pytest.raises(ValueError, match=r"odometry.txt:4: not UTF-8 text \(byte 0xe9"):
        load_acfr_car_park(d)


@needs_vp
def test_victoria_park_gps_cut_at_a_line_boundary_is_refused(tmp_path):
    d = _copy(VP, tmp_path)
    lines = (d / "gps.txt").read_text().splitlines(keepends=True)
    (d / "gps.txt").write_text("".join(lines[: len(lines) // 2]))  # ends on a full line
    with pytest.raises(ValueError, match=r"gps.txt: GPS times span .* the file looks truncated"):
        load_victoria_park(d)


@needs_utias
def test_utias_cut_down_barcodes_are_refused(tmp_path):
    d = _copy(UTIAS / "MRCLAM_Dataset7", tmp_path)
    lines = (d / "Barcodes.dat").read_text().splitlines(keepends=True)
    (d / "Barcodes.dat").write_text("".join(lines[:-8]))  # the last 8 subjects' barcodes
    with pytest.raises(ValueError, match=r"Barcodes.dat: no barcode for subjects \[13, "):
        load_utias(d, robot=1)


@needs_acfr
def test_acfr_replay_exports_tum_and_evo_agrees_with_the_replay_rmse(tmp_path):
    pytest.importorskip("evo", reason="APE/RPE are computed by evo (extra 'eval')")
    from evo.tools import file_interface

    from uhs_gym.datasets import load_acfr_car_park, replay
    from uhs_lab.trajectory import evaluate_replay, export_replay

    run = load_acfr_car_park(ACFR)
    res = replay(run, UKFSLAM(vehicle=run.vehicle), t_end=run.extras["start_time"] + 30.0)
    est, ref = export_replay(res, run, tmp_path)
    assert file_interface.read_tum_trajectory_file(str(est)).num_poses == len(res.est_track)
    e = evaluate_replay(res, run)
    # evo's APE against the GPS-derived poses and the replay's RMSE against GPS: one
    # quantity, sampled at the estimate's steps vs at the GPS times
    assert e["ape_rmse"] == pytest.approx(res.position_rmse, rel=0.15)
    assert np.isfinite(e["rpe_trans_rmse"]) and np.isfinite(e["rpe_rot_rmse"])


@pytest.fixture(scope="module")
def acfr_calibrated():
    """ACFR with the one shared odometry calibration: (run, filter kwargs, UKF-SLAM's
    RMSE with known ids)."""
    from uhs_gym.calibration import calibrate_odometry

    d = load_acfr_car_park(ACFR)
    cal = calibrate_odometry(d)
    run = cal.apply(d)
    common = dict(vehicle=run.vehicle, motion_noise_cov=cal.motion_noise_cov,
                  sensor_noise_cov=R)
    return run, common, replay(run, UKFSLAM(**common)).position_rmse


@needs_acfr
def test_hybrids_on_acfr_known_ids_within_5_percent_of_ukf_slam(acfr_calibrated):
    """#14's target on the shared ACFR data: with the one shared odometry calibration
    (the same model for every filter) UHS and HybridSLAM end within 1.05x UKF-SLAM's
    RMSE against the reference, and no true identity constraint is rejected. With the raw
    odometry and a white Q the hybrids reject loop closures and lose (0.9-1.0 m)."""
    from filters import HybridSLAM, UnscentedHybridSLAM

    run, common, ukf = acfr_calibrated
    for cls in (UnscentedHybridSLAM, HybridSLAM):
        filt = cls(n_particles=100, fov_deg=180.0, **common)
        rmse = replay(run, filt).position_rmse
        assert rmse <= 1.05 * ukf, (cls.__name__, rmse, ukf)
        assert filt.counters["fusion_rejected"] == 0


def _hybrid_on_acfr_unknown_association(acfr_calibrated, cls_name: str):
    from filters import HybridSLAM, UnscentedHybridSLAM

    cls = {"UnscentedHybridSLAM": UnscentedHybridSLAM, "HybridSLAM": HybridSLAM}[cls_name]
    run, common, _ = acfr_calibrated
    ekf = replay(run, EKFSLAM(**common, association="jcbb", max_range=30.0,
                              track_management=False), association="unknown", max_range=30.0)
    filt = cls(n_particles=100, fov_deg=180.0, association="nn", max_range=30.0,
               local_options={"existence": False}, global_options={"gate_accept": 9.21},
               **common)
    res = replay(run, filt, association="unknown", max_range=30.0, seed=0)
    assert res.landmarks_mapped <= ekf.landmarks_mapped, (cls_name, res.landmarks_mapped)
    assert res.position_rmse <= 1.05 * ekf.position_rmse, (
        cls_name, res.position_rmse, ekf.position_rmse)


@needs_acfr
def test_uhs_on_acfr_unknown_association_closes_the_last_loop(acfr_calibrated):
    """#14's unknown-association target on one seed: with the fusion's nearest-neighbour
    gate at the 99 % of EKF-SLAM's JCBB individual test (9.21), UHS pairs the revisited
    beacons at the last loop closure (t ≈ 115 s, NIS 4.2-4.8 on seed 0), maps no more
    landmarks than EKF-SLAM and ends within 1.05x its RMSE. With the default gate 4.0
    seed 0 left them unpaired, mapped them again (23 landmarks) and reached 0.63 m."""
    _hybrid_on_acfr_unknown_association(acfr_calibrated, "UnscentedHybridSLAM")


@needs_acfr
def test_hybridslam_on_acfr_unknown_association_closes_the_last_loop(acfr_calibrated):
    """The same target for HybridSLAM. (While the model was held at the car's 40°, its
    FastSLAM 1.0 submaps' 4.5° steering draws past 40° acted as 40° and it missed: seed 0
    1.075x EKF-SLAM. The model is now held only where it breaks, 61.8° for this car.)"""
    _hybrid_on_acfr_unknown_association(acfr_calibrated, "HybridSLAM")


@needs_acfr
def test_isam2_replays_the_whole_acfr_run_with_known_ids(acfr_calibrated):
    """The smoother yardstick on real data: iSAM2 takes every scan of the ACFR run (with
    GTSAM's Cholesky it stopped where the car stands still for many scans) and is at least
    as accurate as UKF-SLAM, within 5 %."""
    pytest.importorskip("gtsam", reason="gtsam is not installed (extra 'gtsam')")
    from filters.smoothing import ISAM2SLAM

    run, common, ukf = acfr_calibrated
    filt = ISAM2SLAM(**common)
    res = replay(run, filt)
    assert res.position_rmse <= 1.05 * ukf, (res.position_rmse, ukf)
    with pytest.raises(ValueError, match="factorization"):
        ISAM2SLAM(factorization="LU")
