"""The runner: determinism, the store as a cache, failed runs as results."""

import json

import pytest

from uhs_lab.experiments import (
    ResultsStore,
    RunSpec,
    read_table,
    run_experiment,
    run_specs,
)


def _specs():
    return [RunSpec(experiment="t", label=f"ekf/{s}", scenario="clusters", filter="ekf",
                    seed=s, max_steps=150) for s in range(2)] + \
           [RunSpec(experiment="t", label="uhs", scenario="clusters", filter="uhs",
                    n_particles=10, seed=0, max_steps=150)]


def test_runner_is_deterministic_and_parallel_equals_serial(tmp_path):
    a = run_specs(_specs(), tmp_path / "a", jobs=1, progress=False)
    b = run_specs(_specs(), tmp_path / "b", jobs=2, progress=False)
    for ra, rb in zip(a, b, strict=True):
        assert ra["status"] == rb["status"] == "ok"
        assert ra["position_rmse"] == rb["position_rmse"]
        assert ra["mean_nees"] == rb["mean_nees"]


def test_cached_runs_perform_no_episode(tmp_path, monkeypatch):
    first = run_specs(_specs(), tmp_path, progress=False)
    import uhs_lab.experiments.runner

    def boom(*args, **kwargs):
        raise AssertionError("an episode ran although it was cached")

    monkeypatch.setattr(uhs_lab.experiments.runner, "run_episode", boom)
    second = run_specs(_specs(), tmp_path, progress=False)
    assert [r["position_rmse"] for r in first] == [r["position_rmse"] for r in second]
    assert all(r["status"] == "ok" for r in second)


def test_failed_run_is_recorded(tmp_path):
    bad = RunSpec(experiment="t", label="bad", scenario="loop", filter="ekf", seed=0,
                  scenario_kwargs={"n_landmarks": -3})
    rows = run_specs([bad] + _specs()[:1], tmp_path, progress=False)
    assert rows[0]["status"] == "error" and "n_landmarks" in rows[0]["error"]
    assert rows[1]["status"] == "ok"
    table = read_table(tmp_path)
    assert {r["status"] for r in table} == {"error", "ok"}
    cached = json.loads(ResultsStore(tmp_path).entry(bad.key()).read_text())
    assert cached["status"] == "error"


def test_bad_arguments():
    with pytest.raises(ValueError, match="experiment"):
        run_experiment("nope")
    with pytest.raises(ValueError, match="scale"):
        run_experiment("loop_closing", scale="huge")
