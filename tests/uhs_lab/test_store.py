"""The results store and the sweep backends, with real processes: a runner killed by PID,
two concurrent runners on one folder, truncated entries, failed-run retry, stale code
versions, the CLI's exit status, and local vs Ray bit-identity."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tests.support import subprocess_env
from uhs_gym import datasets
from uhs_lab import cli
from uhs_lab.experiments import ResultsStore, RunSpec, code_version, read_table, run_specs, sweep
from uhs_lab.experiments import store as store_mod
from uhs_lab.experiments.store import TIMING_FIELDS

SPECS_SRC = """
from uhs_lab.experiments import RunSpec
def specs(n, steps):
    return [RunSpec(experiment="t", label="ekf", scenario="clusters", filter="ekf", seed=s,
                    max_steps=steps) for s in range(n)]
"""


def _specs(n=3, steps=150):
    ns: dict = {}
    exec(SPECS_SRC, ns)
    return ns["specs"](n, steps)


def _runner(tmp_path: Path, out: Path, n: int, steps: int, barrier: int = 1,
            backend: str = "local") -> list[str]:
    """A runner script; it starts its sweep once ``barrier`` runners have imported."""
    script = tmp_path / "runner.py"
    script.write_text(SPECS_SRC + textwrap.dedent(f"""
        import json, os, pathlib, sys, time
        from uhs_lab.experiments import run_specs
        ready = pathlib.Path({str(tmp_path)!r}) / f"ready.{{os.getpid()}}"
        ready.touch()
        while len(list(ready.parent.glob("ready.*"))) < {barrier}:
            time.sleep(0.01)
        rows = run_specs(specs({n}, {steps}), {str(out)!r}, jobs=2 if {backend!r} == "ray"
                         else 1, progress=False, backend={backend!r})
        print(json.dumps([r["position_rmse"] for r in rows]))
    """))
    return [sys.executable, str(script)]


def _popen(cmd: list[str], **kwargs) -> subprocess.Popen:
    """A runner process that imports this checkout (installed or not)."""
    return subprocess.Popen(cmd, env=subprocess_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, **kwargs)


def _comparable(row) -> str:
    """The row without its timings, as JSON (so NaN equals NaN)."""
    return json.dumps({k: v for k, v in row.items() if k not in TIMING_FIELDS},
                      sort_keys=True)


def test_entries_are_keyed_by_code_version_and_atomic(tmp_path):
    rows = run_specs(_specs(2), tmp_path, progress=False)
    store = ResultsStore(tmp_path)
    for spec, row in zip(_specs(2), rows, strict=True):
        path = store.entry(spec.key())
        assert path.name == f"{spec.key()}-{code_version()}.json" and path.exists()
        assert path.with_suffix(".npz").exists()
        assert row["code_version"] == code_version() and row["package_version"]
    assert not list((tmp_path / "runs").glob(".*.tmp"))  # no temporary file left behind
    assert len(store.journal_entries()) == 2


def test_truncated_entry_is_reported_with_its_path_and_recomputed(tmp_path):
    first = run_specs(_specs(2), tmp_path, progress=False)
    path = ResultsStore(tmp_path).entry(_specs(2)[1].key())
    path.write_text(path.read_text()[:40])  # a write cut short
    with pytest.warns(UserWarning, match=str(path)):
        second = run_specs(_specs(2), tmp_path, progress=False)
    assert [_comparable(r) for r in second] == [_comparable(r) for r in first]
    assert path.with_name(path.name + ".corrupt").exists()
    assert len(ResultsStore(tmp_path).journal_entries()) == 3  # only the corrupt one again


def test_failed_runs_are_retried_unless_no_retry(tmp_path, monkeypatch):
    real = sweep.execute

    def transient(spec, data_dir=None, checkpoint=None):
        return {**real(spec, data_dir, checkpoint)[0], "status": "error",
                "error": "OSError: flaky"}, {}

    monkeypatch.setattr(sweep, "execute", transient)
    assert all(r["status"] == "error" for r in run_specs(_specs(2), tmp_path, progress=False))
    monkeypatch.setattr(sweep, "execute", real)
    kept = run_specs(_specs(2), tmp_path, progress=False, retry=False)
    assert all(r["status"] == "error" and r["error"] == "OSError: flaky" for r in kept)
    retried = run_specs(_specs(2), tmp_path, progress=False)
    assert all(r["status"] == "ok" for r in retried)
    assert {r["status"] for r in read_table(tmp_path)} == {"ok"}


def test_other_code_versions_are_not_reused_unless_asked(tmp_path, monkeypatch):
    monkeypatch.setattr(store_mod, "code_version", lambda: "0ld0ld0ld0ld")
    old = run_specs(_specs(2), tmp_path, progress=False)
    monkeypatch.undo()
    journal = ResultsStore(tmp_path).journal_entries
    reused = run_specs(_specs(2), tmp_path, progress=False, reuse_stale=True)
    assert len(journal()) == 2 and [r["entry"] for r in reused] == [r["entry"] for r in old]
    fresh = run_specs(_specs(2), tmp_path, progress=False)
    assert len(journal()) == 4 and all(r["code_version"] == code_version() for r in fresh)
    # the table holds this code's runs only
    assert {r["code_version"] for r in read_table(tmp_path)} == {code_version()}


def test_stale_runs_taken_by_one_call_stay_in_the_table_of_the_next(tmp_path, monkeypatch):
    """Two experiments run one after the other with reuse_stale (as the CLI does for
    several names): the second call's table keeps the stale rows the first one took."""
    monkeypatch.setattr(store_mod, "code_version", lambda: "0ld0ld0ld0ld")
    first = run_specs(_specs(2), tmp_path, progress=False)
    monkeypatch.undo()
    run_specs(_specs(2), tmp_path, progress=False, reuse_stale=True)
    second = [RunSpec(experiment="other", label="ekf", scenario="loop", filter="ekf",
                      seed=0, max_steps=30)]
    run_specs(second, tmp_path, progress=False, reuse_stale=True)
    table = read_table(tmp_path)
    assert {r["entry"] for r in first} <= {r["entry"] for r in table}
    assert {r["experiment"] for r in table} == {first[0]["experiment"], "other"}


def test_a_key_stored_by_two_old_versions_has_one_row(tmp_path, monkeypatch):
    """The previous table holds one old version's entry, this call reuses another's: the
    table keeps one row per run, the entry this call used (it had both)."""
    for old in ("aaaaaaaaaaaa", "bbbbbbbbbbbb"):
        monkeypatch.setattr(store_mod, "code_version", lambda old=old: old)
        run_specs(_specs(2), tmp_path, progress=False)
    monkeypatch.undo()
    used = run_specs(_specs(2), tmp_path, progress=False, reuse_stale=True)
    table = read_table(tmp_path)
    assert sorted(r["entry"] for r in table) == sorted(r["entry"] for r in used)
    assert all(r["entry"].endswith("-aaaaaaaaaaaa") for r in used)  # the first stored


def test_a_changed_definition_replaces_the_rows_of_its_label(tmp_path):
    """A label whose spec changed (a new option) is computed again, and the table keeps
    only the new run of each seed, not the old configuration's beside it."""
    old = _specs(2)
    run_specs(old, tmp_path, progress=False)
    new = [replace(s, filter_options={**s.filter_options, "association": "known"})
           for s in old]
    assert all(a.key() != b.key() for a, b in zip(old, new, strict=True))
    run_specs(new, tmp_path, progress=False, reuse_stale=True)
    table = read_table(tmp_path)
    assert sorted(r["key"] for r in table) == sorted(s.key() for s in new)


def test_a_clone_without_the_store_restores_its_table_and_recomputes_nothing(
        tmp_path, monkeypatch, capsys):
    """A fresh clone has ``results.csv`` but not ``runs/`` (traces are not committed): the
    next call restores the table's runs as entries, computes none of them again and
    writes the same table byte for byte; the restored runs have no traces."""
    import shutil

    import uhs_lab.experiments.runner

    specs = _specs(2)
    stale = RunSpec(experiment="t", label="ukf", scenario="clusters", filter="ukf", seed=0,
                    max_steps=60)
    monkeypatch.setattr(store_mod, "code_version", lambda: "0ld0ld0ld0ld")
    run_specs([stale], tmp_path, progress=False)  # a row of older code, reused
    monkeypatch.undo()
    run_specs(specs + [stale], tmp_path, progress=False, reuse_stale=True)
    table = (tmp_path / "results.csv").read_bytes()
    shutil.rmtree(tmp_path / "runs")

    def boom(*args, **kwargs):
        raise AssertionError("a run of the committed table was computed again")

    monkeypatch.setattr(uhs_lab.experiments.runner, "run_episode", boom)
    rows = run_specs(specs + [stale], tmp_path, progress=False, reuse_stale=True)
    assert "3 runs of results.csv restored" in capsys.readouterr().err
    assert [r["key"] for r in rows] == [s.key() for s in specs + [stale]]
    assert (tmp_path / "results.csv").read_bytes() == table
    store = ResultsStore(tmp_path)
    assert not any(store.has_traces(r) for r in rows)
    assert isinstance(rows[0]["seed"], int) and isinstance(rows[0]["position_rmse"], float)
    assert sweep.restore_table(tmp_path) == 0  # nothing left to restore


def test_hex_keys_that_read_as_numbers_stay_text(tmp_path):
    """Spec keys and entries are hex: "11822e9376521138" must not become a float."""
    rows = [{"key": k, "entry": f"{k}-{k[:12]}", "code_version": k[:12], "label": "1",
             "seed": 0, "status": "ok"} for k in ("11822e9376521138", "5205749567188453")]
    sweep.write_table(rows, tmp_path)
    back = read_table(tmp_path)
    assert [(r["key"], r["code_version"], r["label"]) for r in back] == \
        [(r["key"], r["code_version"], r["label"]) for r in rows]
    assert back[0]["seed"] == 0.0


def test_only_computes_the_configurations_named_by_prefix(tmp_path, monkeypatch):
    specs = [RunSpec(experiment="t", label=f"{lab}/ekf", scenario="clusters", filter="ekf",
                     seed=s, max_steps=60) for lab in ("a", "b") for s in range(2)]
    rows = run_specs(specs, tmp_path, progress=False, only=("b/",))
    assert [r["label"] for r in rows] == ["b/ekf", "b/ekf"]
    cov = sweep.read_coverage(tmp_path)["t"]
    assert (cov["planned"], cov["stored"], set(cov["incomplete"])) == (4, 2, {"a/ekf"})
    with pytest.raises(ValueError, match=r"only must name label prefixes.*\['c/'\]"):
        run_specs(specs, tmp_path, progress=False, only=("c/",))
    # the stored runs are tabled, the named ones computed, through the CLI too
    assert cli.main(["experiment", "loop_closing", "--scale", "small", "--out",
                     str(tmp_path), "--quiet", "--only", "ukf"]) == 0
    labels = {r["label"] for r in read_table(tmp_path) if r["experiment"] == "loop_closing"}
    assert labels == {"ukf", "ukf/merwe"}  # a prefix names its variants too


def test_only_prefixes_match_whole_label_parts():
    # the gotcha this guards: "known/fastslam1/100" used to select ".../1000" too
    labels = ("known/fastslam1/100", "known/fastslam1/1000", "unknown/fastslam1/100",
              "uhs/60", "uhs/60/nospread", "uhsx/60")
    specs = [RunSpec(experiment="t", label=lab, scenario="clusters", filter="ekf", seed=0,
                     max_steps=60) for lab in labels]

    def picked(*only):
        return [labels[i] for i in sweep.selected(specs, only)]

    assert picked("known/fastslam1/100") == ["known/fastslam1/100"]
    assert picked("known") == ["known/fastslam1/100", "known/fastslam1/1000"]
    assert picked("uhs") == picked("uhs/") == ["uhs/60", "uhs/60/nospread"]
    assert picked("uhs/60/nospread", "uhsx") == ["uhs/60/nospread", "uhsx/60"]
    for bad in ("known/fastslam1/10", "uh", "/", ""):
        with pytest.raises(ValueError, match="only must name label prefixes"):
            picked(bad)


def test_code_version_hashes_the_result_sources():
    from uhs_lab.experiments import versions

    root = Path(store_mod.__file__).resolve().parents[2]
    for rel in versions.RESULT_SOURCES:
        assert (root / rel).exists(), rel
    assert len(code_version()) == 12 and code_version() == code_version()


@pytest.mark.integration
@pytest.mark.parametrize("backend", ["local", "ray"])
def test_killed_runner_resumes_with_only_the_missing_runs(tmp_path, backend):
    if backend == "ray":
        pytest.importorskip("ray", reason="the Ray backend needs the 'ray' extra")
    out, n = tmp_path / "out", 8
    proc = _popen(_runner(tmp_path, out, n, 3000, backend=backend))
    runs = out / "runs"
    # the loop ends at the second stored run; the deadline only bounds a loaded machine,
    # where Ray's start alone took over two minutes (the test failed at 120 s with none)
    deadline = time.time() + 600
    while time.time() < deadline and len(list(runs.glob("*.json"))) < 2:
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = len(list(runs.glob("*.json")))
    assert 2 <= done_before < n, "the runner must be killed mid-sweep"
    store = ResultsStore(out)
    before = len(store.journal_entries())
    rows = run_specs(_specs(n, 3000), out, progress=False)
    again = store.journal_entries()[before:]
    assert len(again) == n - done_before and {e["pid"] for e in again} == {os.getpid()}
    assert all(r["status"] == "ok" for r in rows)


@pytest.mark.integration
def test_two_concurrent_runners_compute_each_run_once(tmp_path):
    out, n = tmp_path / "out", 6
    procs = [_popen(_runner(tmp_path, out, n, 1500, barrier=2), text=True)
             for _ in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [r[1][-2000:] for r in results]
    a, b = (json.loads(r[0].strip().splitlines()[-1]) for r in results)
    assert a == b and len(a) == n
    journal = ResultsStore(out).journal_entries()
    keys = [e["key"] for e in journal]
    assert sorted(keys) == sorted(s.key() for s in _specs(n, 1500))  # each exactly once
    assert len({e["pid"] for e in journal}) == 2, "both runners should have taken work"


def test_cli_exits_nonzero_with_the_first_error(tmp_path, capsys, monkeypatch):
    from uhs_lab.experiments import claims, studies

    bad = RunSpec(experiment="t", label="bad", scenario="loop", filter="ekf", seed=0,
                  scenario_kwargs={"n_landmarks": -3})
    exp = claims.Experiment("t", "0", "a failing study", lambda runs, scale: [bad])
    monkeypatch.setitem(studies.EXPERIMENTS, "t", exp)
    code = cli.main(["experiment", "t", "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "1 of 1 runs of t failed" in err and "n_landmarks" in err


def test_ray_backend_without_ray_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["experiment", "loop_closing", "--backend", "ray", "--out", str(tmp_path),
                  "--scale", "small", "--runs", "1", "--quiet"])
    assert exit_.value.code == 2 and '".[ray]"' in capsys.readouterr().err


def test_bad_backend_options():
    with pytest.raises(ValueError, match="backend"):
        run_specs(_specs(1), "unused", backend="slurm")
    with pytest.raises(ValueError, match="address"):
        run_specs(_specs(1), "unused", address="auto")


def test_missing_dataset_says_what_where_and_how(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="beacon_detections.txt") as err:
        datasets.data_root("acfr_car_park", tmp_path)
    assert str(tmp_path) in str(err.value) and "UHS_GYM_DATA" in str(err.value)
    monkeypatch.setenv("UHS_GYM_DATA", str(tmp_path))
    assert datasets.default_data_dir() == tmp_path.resolve()
    monkeypatch.delenv("UHS_GYM_DATA")
    monkeypatch.chdir(tmp_path)  # never relative to the current directory
    assert datasets.default_data_dir().is_absolute()
    assert datasets.default_data_dir().parent.name == "shared"


@pytest.mark.integration
def test_ray_backend_is_bit_identical_to_the_process_pool(tmp_path):
    pytest.importorskip("ray", reason="the Ray backend needs the 'ray' extra")
    specs = _specs(2, 300) + [RunSpec(experiment="t", label="uhs", scenario="clusters",
                                      filter="uhs", n_particles=10, seed=0, max_steps=300)]
    local = run_specs(specs, tmp_path / "local", jobs=2, progress=False)
    ray_rows = run_specs(specs, tmp_path / "ray", jobs=2, progress=False, backend="ray")
    assert all(r["status"] == "ok" for r in local + ray_rows)
    assert [_comparable(r) for r in ray_rows] == [_comparable(r) for r in local]
    for a, b in zip(local, ray_rows, strict=True):
        with np.load(tmp_path / "local" / "runs" / f"{a['entry']}.npz") as da, \
                np.load(tmp_path / "ray" / "runs" / f"{b['entry']}.npz") as db:
            assert da.files == db.files
            for k in da.files:
                if k != "step_seconds":
                    np.testing.assert_array_equal(da[k], db[k], err_msg=k)


def test_report_names_the_code_versions_of_an_experiments_runs():
    from uhs_lab.experiments.report import code_versions_text

    assert "every run made by this code" in code_versions_text(
        [{"code_version": "abc"}] * 3, "abc")
    text = code_versions_text([{"code_version": "abc"}, {"code_version": "old1"},
                               {"code_version": "old1"}, {"code_version": "old2"}], "abc")
    assert "3 of 4 runs were made by earlier code versions" in text
    assert "`old1` 2, `old2` 1" in text and "`abc`, 1 runs" in text


def test_a_verdict_names_earlier_code_only_for_the_runs_its_claim_reads():
    from uhs_lab.experiments.claims import Claim
    from uhs_lab.experiments.report import claim_code_note
    from uhs_lab.experiments.verdicts import Judgement, Verdict

    rows = ([{"label": "a/ekf", "code_version": "new"}] * 2
            + [{"label": "a/uhs", "code_version": "old"}] * 2
            + [{"label": "b/uhs", "code_version": "new"}] * 3)

    def judge(rows):
        return Judgement("", Verdict.HOLDS)

    assert claim_code_note(Claim("b", judge, needs=("b/",)), rows, "new") == ""
    assert claim_code_note(Claim("a", judge, needs=("a/uhs",)), rows, "new") == \
        "on runs of earlier code: 2 of 2"
    # "a/" reads both a-labels; the whole experiment (no needs) reads all seven runs
    assert "mixed code: 2 of 4" in claim_code_note(Claim("a", judge, needs=("a",)), rows, "new")
    assert "mixed code: 2 of 7" in claim_code_note(Claim("all", judge), rows, "new")


def test_plan_counts_this_codes_missing_runs_and_estimates_them_from_earlier_ones(tmp_path):
    from uhs_lab.experiments.claims import Claim, all_of
    from uhs_lab.experiments.plan import plan_experiment, plan_text
    from uhs_lab.experiments.sweep import write_table

    specs = [RunSpec(experiment="t", label=lab, scenario="clusters", filter="ekf", seed=s,
                     max_steps=60) for lab in ("a/ekf", "b/ekf", "c/ekf") for s in range(3)]
    key = {(s.label, s.seed): s.key() for s in specs}
    runs = tmp_path / "runs"
    runs.mkdir()

    def entry(label, seed, code, seconds, status="ok"):
        k = key[(label, seed)]
        row = dict(key=k, entry=f"{k}-{code}", experiment="t", label=label, seed=seed,
                   status=status, code_version=code, run_seconds=seconds)
        (runs / f"{k}-{code}.json").write_text(json.dumps(row))
        return row

    entry("a/ekf", 0, "new", 4.0)      # stored by this code: not missing
    entry("a/ekf", 1, "old", 10.0)     # a recomputation: its own earlier time
    entry("b/ekf", 0, "new", 2.0, "error")  # a failed run is computed again
    # a fresh clone has the committed table and no runs/ entry for this one
    write_table([dict(key=key[("c/ekf", 0)], entry=f"{key[('c/ekf', 0)]}-new",
                      experiment="t", label="c/ekf", seed=0, status="ok",
                      code_version="new", run_seconds=1.0)], tmp_path)
    claims = (Claim("reads b", lambda rows: ("", ""), needs=("b",)),
              Claim("reads c", lambda rows: ("", ""), needs=("c",)))
    p = plan_experiment("t", specs, tmp_path, claims, code="new")
    got = {lp.label: (lp.planned, lp.missing, lp.seconds, lp.estimated) for lp in p.labels}
    # a/ekf seed 2: the mean of the label's stored run times, (4 + 10) / 2
    assert got["a/ekf"] == (3, 2, 10.0 + 7.0, 2)
    # b/ekf: the failed run's time for seed 0, that time for the others too
    assert got["b/ekf"] == (3, 3, 6.0, 3)
    assert got["c/ekf"] == (3, 2, 2.0, 2)
    assert p.missing == 7 and p.claims == {"reads b": ("b/ekf",), "reads c": ("c/ekf",)}
    assert p.claim_cost("reads b") == (3, 6.0)
    text = plan_text(p)
    assert "7 of 9 planned runs to compute with this code (new)" in text
    assert "waits for 3 runs of 1 configurations" in text
    parted = plan_experiment("t", specs, tmp_path, claims + (all_of(
        "reads a and b", Claim("part a", lambda rows: ("", ""), needs=("a",)),
        Claim("part b", lambda rows: ("", ""), needs=("b",))),), code="new")
    assert parted.parts == {"reads a and b": {"part a": ("a/ekf",), "part b": ("b/ekf",)}}
    assert ("decided as soon as a part whose runs are complete does not hold; by part:\n"
            "      part a: waits for 2 runs of 1 configurations, about 17 CPU-s\n"
            "      part b: waits for 3 runs of 1 configurations, about 6 CPU-s") in \
        plan_text(parted)
    done = plan_experiment("t", specs[:1], tmp_path, claims, code="new")
    assert done.missing == 0 and done.claims == {}
    assert "all 1 planned runs stored by this code" in plan_text(done)
    # --reuse-stale: a run of another code version counts as stored, a failed one not
    stale = plan_experiment("t", specs, tmp_path, claims, code="new", reuse_stale=True)
    got = {lp.label: lp.missing for lp in stale.labels}
    assert got == {"a/ekf": 1, "b/ekf": 3, "c/ekf": 2}
    assert "6 of 9 planned runs to compute with this code (new, runs of earlier code " \
           "reused)" in plan_text(stale)
    reused = plan_experiment("t", specs[:2], tmp_path, claims, code="new", reuse_stale=True)
    assert "all 2 planned runs stored by this code or reused from earlier code" in \
        plan_text(reused)


def test_plan_cli_runs_nothing_and_names_a_bad_prefix(tmp_path, capsys):
    assert cli.main(["experiment", "loop_closing", "double_loop", "--plan", "--out",
                     str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "loop_closing: 210 of 210 planned runs to compute" in out
    assert "total: 510 runs to compute, cost unknown" in out  # not "0.0 CPU-hours"
    assert "claim: §5.2.1" in out and not (tmp_path / "results.csv").exists()
    with pytest.raises(SystemExit) as exit_:
        cli.main(["experiment", "loop_closing", "--plan", "--only", "nope", "--out",
                  str(tmp_path)])
    assert exit_.value.code == 2
    assert "only must name label prefixes" in capsys.readouterr().err
