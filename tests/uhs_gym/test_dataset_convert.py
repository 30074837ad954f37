"""The ACFR raw-file conversion: a synthetic sample in the published .mat layout, and (with
the data present) the shipped derived files regenerated exactly."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.io import savemat

from uhs_gym.dataset_convert import (
    BEAMS,
    convert_acfr_car_park,
    convert_victoria_park,
    extract_beacons,
)
from uhs_gym.dataset_convert import main as convert_main
from uhs_gym.datasets import DATASET_FILES, default_data_dir, load_acfr_car_park, load_victoria_park

ACFR = default_data_dir() / "acfr_car_park"


def _synthetic_raw(folder: Path) -> np.ndarray:
    """A car driving along +x at 2 m/s (heading 0, no steering) past two beacons; scans
    hold each beacon as 3 reflective beams around its true bearing."""
    beacons = np.array([[12.0, 5.0], [25.0, -4.0]])
    t_odo = np.arange(0.0, 12.0, 0.025)
    t_gps = np.arange(0.0, 12.0, 0.2)
    t_las = np.arange(0.1, 11.5, 0.214)
    laser = np.full((t_las.size, BEAMS), 81.9)
    inten = np.zeros((t_las.size, BEAMS), dtype=np.uint16)
    for k, t in enumerate(t_las):
        px = 2.0 * t
        for bx, by in beacons:
            r = math.hypot(bx - px, by)
            bl = math.atan2(by, bx - px) + math.pi / 2  # laser frame: 0 = right
            j = int(round(math.degrees(bl) / 0.5))
            if 1 <= j < BEAMS - 1 and r < 80:
                laser[k, j - 1: j + 2] = r
                inten[k, j - 1: j + 2] = 32768
    savemat(folder / "data_set.mat", {
        "Time_VS": t_odo[None], "Velocity": np.full((1, t_odo.size), 2.0),
        "Steering": np.zeros((1, t_odo.size)), "TimeGPS": t_gps[None],
        "GPSLon": 2.0 * t_gps[None], "GPSLat": np.zeros((1, t_gps.size)),
        "TimeLaser": t_las[None], "Laser": laser, "Intensity": inten})
    savemat(folder / "beac_juan3.mat", {"estbeac": beacons})
    return beacons


def test_synthetic_raw_files_convert_and_load(tmp_path):
    beacons = _synthetic_raw(tmp_path)
    paths = convert_acfr_car_park(tmp_path, tmp_path / "out")
    assert set(paths) == set(DATASET_FILES["acfr_car_park"])
    det = np.loadtxt(paths["beacon_detections.txt"], ndmin=2)
    assert len(det) > 20 and np.all(det[:, 7] >= 0)  # every detection is a beacon
    pose = np.loadtxt(paths["groundtruth_pose_derived.txt"])
    np.testing.assert_allclose(pose[:, 3], 0.0, atol=1e-9)  # straight ahead
    for row in det:
        px = 2.0 * row[1]
        bx, by = beacons[int(row[7])]
        assert row[2] == pytest.approx(math.hypot(bx - px, by), abs=1e-3)
        true_b = math.atan2(by, bx - px)
        assert row[4] == pytest.approx(true_b, abs=math.radians(0.25) + 1e-6)
    run = load_acfr_car_park(tmp_path / "out")
    assert len(run.scan_times) == len(np.loadtxt(paths["laser_scans.txt"]))


def test_extract_beacons_joins_runs_across_small_gaps():
    r = np.full(BEAMS, 81.9)
    i = np.zeros(BEAMS)
    r[[100, 101, 104]] = [5.0, 5.2, 5.4]  # a gap of 2 beams: one beacon
    i[[100, 101, 104]] = 8192
    r[[200, 205]] = 9.0  # a gap of 4: two beacons
    i[[200, 205]] = 16384
    found = extract_beacons(r, i)
    assert [f[2] for f in found] == [3, 1, 1]
    assert found[0][0] == pytest.approx(5.2)
    assert found[0][1] == pytest.approx(math.radians(0.5) * np.mean([100, 101, 104]))
    with pytest.raises(ValueError, match="1-D"):
        extract_beacons(r[:10], i)


def test_missing_raw_files_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="data_set.mat, beac_juan3.mat"):
        convert_acfr_car_park(tmp_path, tmp_path / "out")


@pytest.mark.skipif(not (ACFR / "data_set.mat").is_file(),
                    reason=f"dataset acfr_car_park's originals are not in {ACFR}")
def test_the_shipped_derived_files_are_regenerated(tmp_path):
    paths = convert_acfr_car_park(ACFR, tmp_path)
    for name, path in paths.items():
        np.testing.assert_allclose(np.loadtxt(path, ndmin=2),
                                   np.loadtxt(ACFR / name, ndmin=2), atol=1e-9, err_msg=name)


# ---------------------------------------------------------------------- Victoria Park

VICTORIA = ACFR.parent / "victoria_park"


def _synthetic_victoria(folder: Path) -> np.ndarray:
    """A car at 2 m/s along +x past two trees; every scan holds both trees (range and
    laser bearing from the laser at (3.78, 0.5) in the rear-axle frame)."""
    trees = np.array([[30.0, 6.0], [45.0, -5.0]])
    t_odo = np.arange(20.0, 30.0, 0.025)
    t_gps = np.arange(20.0, 30.0, 0.2)
    t_las = np.arange(20.1, 29.5, 0.214)
    zt = np.empty((1, t_las.size), dtype=object)
    for k, t in enumerate(t_las):
        lx, ly = 2.0 * (t - 20.0) + 3.78, 0.5
        r = np.hypot(trees[:, 0] - lx, trees[:, 1] - ly)
        b = np.arctan2(trees[:, 1] - ly, trees[:, 0] - lx) + math.pi / 2
        zt[0, k] = np.vstack([r, b, [0.3, 0.5]]) if k != 3 else np.zeros((3, 0))
    savemat(folder / "aa3_dr.mat", {"time": np.round(t_odo * 1000).astype(np.int32)[:, None],
                                    "speed": np.full((t_odo.size, 1), 2.0),
                                    "steering": np.zeros((t_odo.size, 1))})
    savemat(folder / "aa3_gpsx.mat", {
        "timeGps": np.round(t_gps * 1000).astype(np.int32)[:, None],
        "Lo_m": 2.0 * (t_gps - 20.0)[:, None], "La_m": np.zeros((t_gps.size, 1))})
    savemat(folder / "VictoriaParkSinSincronizar.mat", {"TLsr": t_las[None], "zt": zt})
    return trees


def test_synthetic_victoria_files_convert_and_load(tmp_path):
    trees = _synthetic_victoria(tmp_path)
    paths = convert_victoria_park(tmp_path, tmp_path / "out")
    assert set(paths) == set(DATASET_FILES["victoria_park"])
    scans = np.loadtxt(paths["laser_scans.txt"], ndmin=2)
    assert scans[3, 2] == 0 and np.all(np.delete(scans[:, 2], 3) == 2)
    det = np.loadtxt(paths["tree_detections.txt"], ndmin=2)
    assert len(det) == 2 * (len(scans) - 1)
    np.testing.assert_allclose(det[:, 4], det[:, 3] - math.pi / 2, atol=1e-7)
    # each detection, projected from the laser, lands on its tree
    lx = 2.0 * (det[:, 1] - 20.0) + 3.78
    p = np.column_stack([lx + det[:, 2] * np.cos(det[:, 4]), 0.5 + det[:, 2] * np.sin(det[:, 4])])
    d = np.min(np.hypot(*(p[:, None, :] - trees[None]).transpose(2, 0, 1)), axis=1)
    assert d.max() < 2e-4
    run = load_victoria_park(tmp_path / "out")
    assert len(run.scan_times) == len(scans)
    odo = np.loadtxt(paths["odometry.txt"])
    np.testing.assert_allclose(odo[:, 0], np.arange(20.0, 30.0, 0.025), atol=1e-9)


def test_victoria_missing_and_malformed_files_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="aa3_dr.mat, aa3_gpsx.mat, "
                                                "VictoriaParkSinSincronizar.mat"):
        convert_victoria_park(tmp_path, tmp_path / "out")
    _synthetic_victoria(tmp_path)
    zt = np.empty((1, 2), dtype=object)
    zt[0, 0], zt[0, 1] = np.zeros((3, 1)), np.zeros((2, 1))
    savemat(tmp_path / "VictoriaParkSinSincronizar.mat", {"TLsr": np.array([[20.1, 20.3]]),
                                                          "zt": zt})
    with pytest.raises(ValueError, match=r"zt\[1\] must be 3xM"):
        convert_victoria_park(tmp_path, tmp_path / "out")
    assert not (tmp_path / "out").exists()  # nothing written on error


def test_convert_cli_names_the_dataset(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        convert_main(["victoria", str(tmp_path), str(tmp_path / "out")])
    assert exc.value.code == 2
    assert "missing aa3_dr.mat" in capsys.readouterr().err


@pytest.mark.skipif(not (VICTORIA / "VictoriaParkSinSincronizar.mat").is_file(),
                    reason=f"dataset victoria_park's originals are not in {VICTORIA}")
def test_the_shipped_victoria_files_are_regenerated_byte_for_byte(tmp_path):
    paths = convert_victoria_park(VICTORIA, tmp_path)
    for name, path in paths.items():
        assert path.read_bytes() == (VICTORIA / name).read_bytes(), name
