"""The corruption matrix: every kind of file a user hands the project (or the project
leaves behind), each truncated, overwritten with random bytes, of the wrong type and
empty. A reader's error is one line naming the file; a derived file of the study store is
set aside with a warning naming it and rebuilt, and nothing else changes."""

from __future__ import annotations

import json
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from uhs_gym.mapfile import load_map, save_map
from uhs_gym.tum import read_tum, write_tum
from uhs_lab.experiments import RunSpec, read_table, run_specs
from uhs_lab.experiments.digest import read_digest
from uhs_lab.experiments.report import write_report
from uhs_lab.experiments.store import ResultsStore
from uhs_lab.experiments.sweep import read_coverage

CORRUPTIONS = ("truncated", "random", "wrong_type", "empty")


def corrupt(path: Path, how: str, wrong: bytes) -> None:
    """Damage ``path`` in place: cut to half, random bytes, another kind's content, or
    nothing."""
    raw = path.read_bytes()
    data = {"truncated": raw[: len(raw) // 2], "empty": b"", "wrong_type": wrong,
            "random": np.random.default_rng(7).bytes(max(len(raw), 64))}[how]
    path.write_bytes(data)


def _one_line_naming(exc: BaseException, path: Path) -> None:
    text = str(exc)
    assert "\n" not in text.strip(), text
    assert str(path) in text or path.name in text, text


# ------------------------------------------------------------------ readers: an error

def _map(tmp: Path) -> Path:
    return save_map(tmp / "map.npz", [1, 2], [[0.0, 1.0], [2.0, 3.0]],
                    np.tile(np.eye(2), (2, 1, 1)), meta={"filter": "ekf"})


def _tum(tmp: Path) -> Path:
    return write_tum(tmp / "est.tum", [0.0, 0.1, 0.2], [[0, 0, 0], [1, 0, 0.1], [2, 0, 0.2]])


def _model(tmp: Path) -> Path:
    path = tmp / "model.zip"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps({"policy_class": "x"}))
        z.writestr("policy.pth", b"\0" * 256)
    return path


def _config(tmp: Path) -> Path:
    (tmp / "model.zip").write_bytes(b"")
    path = tmp / "config.json"
    path.write_text(json.dumps({"algo": "ppo", "task": "CarLikeSLAM-Explore-v0"}))
    return path


def _read_model(path: Path):
    from agents.model_files import check_model

    return check_model(path)


def _read_config(path: Path):
    from agents.model_files import read_config

    return read_config(path.parent / "model.zip")


READERS = {  # kind: (make a valid file, read it, another kind's bytes)
    "map": (_map, load_map, b"0.0 1 2 0 0 0 0 1\n"),
    "tum": (_tum, read_tum, b"PK\x03\x04not a trajectory"),
    "model": (_model, _read_model, b'{"algo": "ppo"}'),
    "config": (_config, _read_config, b"[1, 2, 3]"),
}


@pytest.mark.parametrize("how", CORRUPTIONS)
@pytest.mark.parametrize("kind", sorted(READERS))
def test_a_damaged_file_is_a_one_line_error_naming_it(tmp_path, kind, how):
    make, read, wrong = READERS[kind]
    path = make(tmp_path)
    read(path)  # the valid file reads
    corrupt(path, how, wrong)
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(ValueError) as err:
        read(path)
    _one_line_naming(err.value, path)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing else changed


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_damaged_vecnormalize_statistics_are_an_error_naming_them(tmp_path, how):
    pytest.importorskip("stable_baselines3", reason="the 'rl' extra")
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from agents.model_files import read_vecnormalize

    venv = DummyVecEnv([lambda: gym.make("Pendulum-v1")])
    path = tmp_path / "vecnormalize.pkl"
    VecNormalize(venv).save(str(path))
    read_vecnormalize(path, venv)
    corrupt(path, how, b"\x80\x04K\x03.")  # a pickled int
    with pytest.raises(ValueError) as err:
        read_vecnormalize(path, venv)
    _one_line_naming(err.value, path)


# ------------------------------------------------------------------ the study store: repaired

def _study(tmp: Path) -> tuple[Path, list[RunSpec]]:
    specs = [RunSpec(experiment="t", label=f"ekf/{s}", scenario="clusters", filter="ekf",
                     seed=s, max_steps=60) for s in range(2)]
    run_specs(specs, tmp, progress=False)
    write_report(tmp)  # writes digest.json
    return tmp, specs


def _journal(out: Path) -> int:
    return len(ResultsStore(out).journal_entries())


@pytest.mark.parametrize("how", CORRUPTIONS)
@pytest.mark.parametrize("name", ["results.csv", "coverage.json", "digest.json"])
def test_a_damaged_derived_file_is_set_aside_and_rebuilt(tmp_path, name, how):
    out, specs = _study(tmp_path)
    table = read_table(out)
    corrupt(out / name, how, b'"a string, not the file\'s object"')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rows = run_specs(specs, out, progress=False)  # nothing to compute
        write_report(out)
    assert _journal(out) == len(specs)  # no run was computed again
    assert [r["position_rmse"] for r in rows] == [r["position_rmse"] for r in table]
    assert (out / f"{name}.corrupt").exists()  # kept for inspection
    assert any(name in str(w.message) for w in caught), [str(w.message) for w in caught]
    assert read_table(out) == table and read_coverage(out)["t"]["stored"] == len(specs)
    assert "t" in read_digest(out)


def test_a_damaged_results_table_alone_is_rebuilt_from_the_store_by_the_report(tmp_path):
    out, _ = _study(tmp_path)
    (out / "results.csv").write_bytes(b"\xff\xfe garbage")
    with pytest.warns(UserWarning, match="results.csv"):
        report = write_report(out).read_text()
    assert "The results table was unreadable" in report and "| ekf/0 |" in report


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_a_damaged_trace_is_set_aside_reported_and_recomputed(tmp_path, how):
    out, specs = _study(tmp_path)
    entry = read_table(out)[0]["entry"]
    trace = out / "runs" / f"{entry}.npz"
    corrupt(trace, how, b"0 1 2\n")
    with pytest.warns(UserWarning, match=trace.name):
        report = write_report(out).read_text()  # not blocked by one trace
    assert "**Traces absent** for 1 of 2 runs" in report
    assert (out / "runs" / f"{entry}.npz.corrupt").exists()
    run_specs(specs, out, progress=False)  # the next call computes that run again
    assert _journal(out) == len(specs) + 1 and trace.exists()
    np.load(trace).close()


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_a_damaged_store_entry_is_set_aside_and_recomputed(tmp_path, how):
    out, specs = _study(tmp_path)
    entry = read_table(out)[1]["entry"]
    (out / "results.csv").unlink()  # else the table would restore it
    corrupt(out / "runs" / f"{entry}.json", how, b"[1, 2]")
    with pytest.warns(UserWarning, match=entry):
        rows = run_specs(specs, out, progress=False)
    assert all(r["status"] == "ok" for r in rows) and _journal(out) == len(specs) + 1


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_a_damaged_checkpoint_is_set_aside_and_the_run_starts_again(tmp_path, how):
    from uhs_lab import make_slam_env, run_episode

    ckpt = tmp_path / "run.ckpt"
    ckpt.write_bytes(b"\x80\x04\x95" + b"x" * 200)
    corrupt(ckpt, how, b"\x80\x04K\x03.")  # a pickled int: not run_episode's state
    if how == "empty":
        ckpt.write_bytes(b"")
    with pytest.warns(UserWarning, match="run.ckpt"):
        rec = run_episode(make_slam_env("clusters", filter="ekf"), seed=0, max_steps=40,
                          checkpoint=ckpt)
    ref = run_episode(make_slam_env("clusters", filter="ekf"), seed=0, max_steps=40)
    assert rec.summary["position_rmse"] == ref.summary["position_rmse"]
    assert (tmp_path / "run.ckpt.corrupt").exists() and not ckpt.exists()


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_damaged_dataset_files_are_an_error_naming_file_and_line(tmp_path, how, acfr_run):
    from tests.support import dataset_or_skip
    from uhs_gym.datasets import load_acfr_car_park

    src = dataset_or_skip("acfr_car_park")
    for f in src.iterdir():
        if f.suffix == ".txt":
            (tmp_path / f.name).write_bytes(f.read_bytes())
    corrupt(tmp_path / "odometry.txt", how, b"\x89PNG\r\n\x1a\n")
    with pytest.raises(ValueError) as err:
        load_acfr_car_park(tmp_path)
    _one_line_naming(err.value, tmp_path / "odometry.txt")
