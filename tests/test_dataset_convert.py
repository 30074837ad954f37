"""The ACFR raw-file conversion: a synthetic sample in the published .mat layout, and (with
the data present) the shipped derived files regenerated exactly."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.io import savemat

from uhs_gym.dataset_convert import BEAMS, convert_acfr_car_park, extract_beacons
from uhs_gym.datasets import DATASET_FILES, load_acfr_car_park

ACFR = Path(__file__).resolve().parents[2] / "shared" / "data" / "acfr_car_park"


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
                    reason=f"dataset directory {ACFR} not present")
def test_the_shipped_derived_files_are_regenerated(tmp_path):
    paths = convert_acfr_car_park(ACFR, tmp_path)
    for name, path in paths.items():
        np.testing.assert_allclose(np.loadtxt(path, ndmin=2),
                                   np.loadtxt(ACFR / name, ndmin=2), atol=1e-9, err_msg=name)
