"""Golden files pinned before the study layer moved: every experiment's spec keys (the
results store finds its runs by them) and one seed of every small-scale spec (what the
runs compute). A failure here means stored results no longer describe this code: restore
the behaviour, or bump ``RESULTS_VERSION`` and regenerate (``golden/make_golden.py``)."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

from uhs_lab.experiments import EXPERIMENTS, execute, experiment_specs

GOLDEN = Path(__file__).resolve().parent / "golden"
_spec = importlib.util.spec_from_file_location("make_golden", GOLDEN / "make_golden.py")
make_golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_golden)

KEYS = json.loads((GOLDEN / "spec_keys.json").read_text())
RUNS = json.loads((GOLDEN / "runs.json").read_text())
#: one run per filter and per kind of run, in the default tier (the rest: integration)
QUICK = {("loop_closing", "uhs/200"), ("loop_closing", "ukf"), ("loop_closing", "isam2"),
         ("gaussian_vs_nongaussian", "ekf/mixture/true"),
         ("gaussian_vs_nongaussian", "fastslam1/mixture/true"),
         ("nearby_landmarks", "unknown/fastslam2/100"), ("nearby_landmarks", "known/hybrid/100"),
         ("landmark_distribution", "uniform/ekf"), ("real_acfr", "hybrid/unknown/raw"),
         ("real_victoria_park", "uhs/nn/100")}


def test_every_experiment_keeps_its_spec_keys():
    """The keys of every experiment's specs at both scales are those of the stored runs;
    iSAM2's specs exist only where gtsam is installed."""
    import filters

    assert sorted(KEYS) == sorted(EXPERIMENTS)
    for name, scales in KEYS.items():
        for scale, pinned in scales.items():
            keys = [s.key() for s in experiment_specs(name, scale=scale)]
            if "isam2" in filters.available():
                assert keys == pinned, (name, scale)
            else:
                assert set(keys) <= set(pinned), (name, scale)


def _params():
    out = []
    for name in EXPERIMENTS:
        for spec in experiment_specs(name, runs=1, scale="small"):
            marks = [] if (name, spec.label) in QUICK else [pytest.mark.integration]
            out.append(pytest.param(spec, marks=marks, id=f"{name}:{spec.label}"))
    return out


def _close(a, b) -> bool:
    if a is None or b is None:
        return a is b
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)


@pytest.mark.parametrize("spec", _params())
def test_a_run_computes_what_it_computed_before_the_move(spec):
    import filters
    from uhs_gym import datasets

    if spec.filter not in filters.available():
        pytest.skip(f"{spec.filter} needs its optional dependency (gtsam)")
    if spec.replay is not None:
        name = spec.replay.dataset
        try:
            datasets.data_root(name)
        except FileNotFoundError as exc:
            pytest.skip(f"dataset {name} is not here: {exc}")
    pinned = RUNS[spec.key()]
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        row, arrays = execute(spec)
    got = make_golden.summarise(row, arrays)
    assert got["status"] == pinned["status"] == "ok", row.get("error")
    for k, v in pinned.items():
        if k in ("experiment", "label", "status"):
            continue
        if k == "traces":
            assert set(got["traces"]) == set(v)
            for t, s in v.items():
                assert _close(got["traces"][t], s), (t, got["traces"][t], s)
        else:
            assert _close(got.get(k), v), (k, got.get(k), v)
