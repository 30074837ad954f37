"""Real data: the loaders of the recorded datasets and their refusal of corrupted copies
(the data from ``$UHS_GYM_DATA`` or ``../shared/data``; each test skips, naming the
dataset, without it)."""

import numpy as np
import pytest

from tests.support import dataset_or_skip
from uhs_gym.datasets import load_acfr_car_park, load_table, load_utias, load_victoria_park


@pytest.fixture
def acfr_dir():
    return dataset_or_skip("acfr_car_park")


@pytest.fixture
def vp_dir():
    return dataset_or_skip("victoria_park")


@pytest.fixture
def utias_dir():
    return dataset_or_skip("utias_mrclam")


def test_acfr_loader_row_counts(acfr_run):
    d = acfr_run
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


def test_acfr_backwards_time_is_reported(tmp_path, acfr_dir):
    for f in acfr_dir.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes()) if f.suffix == ".txt" else None
    lines = (tmp_path / "gps.txt").read_text().splitlines()
    data_rows = [i for i, line in enumerate(lines) if line and not line.startswith("#")]
    i, j = data_rows[5], data_rows[6]
    lines[i], lines[j] = lines[j], lines[i]
    (tmp_path / "gps.txt").write_text("\n".join(lines) + "\n")
    # the error names the file line of the row that went back (data row 7)
    with pytest.raises(ValueError, match=rf"gps.txt:{j + 1}: time goes backwards"):
        load_acfr_car_park(tmp_path)


def test_victoria_park_loader(victoria_run):
    d = victoria_run
    assert d.odometry.shape == (61945, 3) and d.extras["gps_raw"].shape == (4466, 3)
    assert d.scan_times.shape == (7249,) and d.detections.shape == (52974, 5)
    assert np.all(d.detections[:, 4] == -1)  # trees carry no ids


def test_utias_loader_row_counts(utias_dir):
    d7 = load_utias(utias_dir / "MRCLAM_Dataset7", robot=1)
    assert d7.extras["groundtruth"].shape == (58389, 4) and d7.odometry.shape == (58598, 3)
    assert d7.detections.shape == (2578, 5)  # landmark measurements only
    assert set(np.unique(d7.detections[:, 4]).astype(int)) <= set(range(6, 21))
    d6 = load_utias(utias_dir / "MRCLAM_Dataset6", robot=3)
    assert d6.odometry.shape == (61158, 3) and d6.detections.shape == (4348, 5)
    assert d7.vehicle.model == "unicycle"
    with pytest.raises(ValueError, match="robot"):
        load_utias(utias_dir / "MRCLAM_Dataset7", robot=9)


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
def test_acfr_corruptions_name_file_line_and_rule(tmp_path, acfr_dir, case, file, edit, message):
    d = _copy(acfr_dir, tmp_path)
    line = _edit_row(d / file, 40, edit)
    with pytest.raises(ValueError, match=rf"{file}:{line}: {message}"):
        load_acfr_car_park(d)


def test_non_utf8_byte_even_in_a_comment_names_file_and_line(tmp_path, acfr_dir):
    d = _copy(acfr_dir, tmp_path)
    raw = (d / "odometry.txt").read_bytes().split(b"\n")
    raw.insert(3, b"# a comment with a Latin-1 \xe9")
    (d / "odometry.txt").write_bytes(b"\n".join(raw))
    with pytest.raises(ValueError, match=r"odometry.txt:4: not UTF-8 text \(byte 0xe9"):
        load_acfr_car_park(d)


def test_victoria_park_gps_cut_at_a_line_boundary_is_refused(tmp_path, vp_dir):
    d = _copy(vp_dir, tmp_path)
    lines = (d / "gps.txt").read_text().splitlines(keepends=True)
    (d / "gps.txt").write_text("".join(lines[: len(lines) // 2]))  # ends on a full line
    with pytest.raises(ValueError, match=r"gps.txt: GPS times span .* the file looks truncated"):
        load_victoria_park(d)


def test_utias_cut_down_barcodes_are_refused(tmp_path, utias_dir):
    d = _copy(utias_dir / "MRCLAM_Dataset7", tmp_path)
    lines = (d / "Barcodes.dat").read_text().splitlines(keepends=True)
    (d / "Barcodes.dat").write_text("".join(lines[:-8]))  # the last 8 subjects' barcodes
    with pytest.raises(ValueError, match=r"Barcodes.dat: no barcode for subjects \[13, "):
        load_utias(d, robot=1)


def test_replay_refuses_an_end_before_the_start_or_not_finite(acfr_run):
    from uhs_gym.datasets import replay

    t0 = acfr_run.extras["start_time"]
    for t_end in (0.0, t0, float("nan"), float("inf"), "30", True):
        with pytest.raises(ValueError, match="t_end"):
            replay(acfr_run, None, t_end=t_end)
    assert replay(acfr_run, None, t_end=t0 + 10.0).position_rmse > 0


def test_a_data_dir_that_is_a_file_is_named(tmp_path):
    from uhs_gym.datasets import data_root

    (tmp_path / "afile").write_text("x")
    with pytest.raises(FileNotFoundError, match="is a file, not the folder"):
        data_root("acfr_car_park", tmp_path / "afile")
