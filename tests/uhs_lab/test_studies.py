"""The studies: every experiment builds its filters, every claim reads only what its
experiment runs, and every experiment runs small and reports (integration)."""

import numpy as np
import pytest

from uhs_lab.experiments import (
    EXPERIMENTS,
    read_table,
    run_experiment,
)
from uhs_lab.experiments.report import write_report
from uhs_lab.experiments.verdicts import Verdict


def _has_data(name: str) -> bool:
    from uhs_gym import datasets

    try:
        datasets.data_root(name.removeprefix("real_").replace("acfr", "acfr_car_park"))
    except FileNotFoundError:
        return False
    return True


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_every_experiment_definition_builds_its_filters(name):
    """Each configuration of every experiment (full size) names a registered filter with
    options it takes, and labels are unique per seed — checked without running."""
    import filters

    specs = EXPERIMENTS[name].specs(2, "full")
    assert specs and {s.experiment for s in specs} == {name}
    keys = [(s.label, s.seed) for s in specs]
    assert len(keys) == len(set(keys))
    # Monte Carlo experiments run every seed (noise_mismatch's 200-particle runs, which
    # cost seconds, CHEAP_SEEDS); on a recorded dataset the deterministic Gaussian
    # filters run once and the particle filters ACFR_SEEDS (ACFR: runs of seconds) or, on
    # Victoria Park, CHEAP_SEEDS (runs under a CPU-minute)
    from uhs_lab.experiments.studies.options import ACFR_SEEDS, CHEAP_SEEDS

    for label in {s.label for s in specs}:
        seeds = {s.seed for s in specs if s.label == label}
        if name == "noise_mismatch":
            assert seeds == set(range(2 if label.endswith("/5000") else CHEAP_SEEDS)), label
        elif not name.startswith("real_"):
            assert seeds == {0, 1}
        elif label.split("/")[0] in ("ekf", "ukf", "isam2"):
            assert seeds == {0}
        else:
            n = ACFR_SEEDS if name == "real_acfr" else CHEAP_SEEDS
            assert seeds == set(range(n)), label
    for s in {s.label: s for s in specs}.values():
        options = dict(s.filter_options)
        if s.n_particles is not None:
            options["n_particles"] = s.n_particles
        assert s.filter in filters.available()
        filters.make(s.filter, **options)  # raises on an option the filter does not take


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_every_claim_reads_only_configurations_the_experiment_runs(name):
    """Each ``needs`` prefix of every claim and of its parts names some configuration of
    the full-size study: a claim waiting on a configuration that is never run would stay
    undecided (and a part on one dropped from the study would read as *not run*)."""
    from uhs_lab.experiments.sweep import label_matches

    labels = {s.label for s in EXPERIMENTS[name].specs(1, "full")}
    for claim in EXPERIMENTS[name].claims:
        for c in (claim, *claim.parts):
            for prefix in c.needs:
                assert any(label_matches(lab, prefix) for lab in labels), (c.text, prefix)


@pytest.mark.integration
@pytest.mark.timeout(600)  # every configuration of every study, small: about a minute
def test_every_experiment_runs_small_and_reports(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # datasets are found from the project, not the cwd
    names = [n for n in EXPERIMENTS if not n.startswith("real_") or _has_data(n)]
    rows_of = {}
    for name in names:
        rows = run_experiment(name, runs=2, out=str(tmp_path), scale="small", progress=False)
        assert rows and all(r["status"] == "ok" for r in rows), name
        rows_of[name] = rows
    report = write_report(tmp_path).read_text()
    for name in names:
        exp = EXPERIMENTS[name]
        assert f"## {name}" in report
        assert (tmp_path / f"{name}_rmse.png").exists()
        # a smoke test gives no verdicts; its judges still run on the small table
        assert f"* {name}: {exp.claims[0].text} — **smoke test, no verdict**" in report
        for claim in exp.claims:
            j = claim.judge(rows_of[name])
            assert j.measured and isinstance(j.verdict, Verdict), (name, j)
    assert "partly" not in report
    assert (tmp_path / "particle_sweep_particles.png").exists()
    assert (tmp_path / "loop_size_vs_area.png").exists()
    assert "Machine:" in report
    table = read_table(tmp_path)
    for name in (n for n in names if n.startswith("real_")):
        assert (tmp_path / f"{name}_paths.png").exists()
        for r in (r for r in table if r["experiment"] == name):
            with np.load(tmp_path / "runs" / f"{r['entry']}.npz") as d:
                # the reduced run covers its first tens of seconds of data at 5 Hz GPS
                assert len(d["time"]) > 50 and np.all(np.isfinite(d["position_error"]))
            assert r["dead_reckoning_rmse"] > 0 and r["steps"] > 1000


#: the thesis' simulated studies (not the project's real-data claims)
THESIS_STUDIES = sorted(n for n, e in EXPERIMENTS.items() if e.kind != "real_data")


def _rule(spec):
    """The sigma-point rule a UKF-SLAM / UHS spec sets (None: the package's default)."""
    opts = spec.filter_options
    return (opts.get("sigma_points") if spec.filter == "ukf"
            else opts.get("global_options", {}).get("sigma_points"))


@pytest.mark.parametrize("name", THESIS_STUDIES)
def test_the_thesis_filters_run_as_the_thesis_writes_them(name):
    """Second edition (#47): every UKF-SLAM and UHS configuration of a thesis study runs
    Stirling's interpolation (cdkf) unless it is the named ``merwe`` variant, which runs
    the package's default; a ``select`` variant closes loops by selection."""
    specs = [s for s in EXPERIMENTS[name].specs(1, "full") if s.filter in ("ukf", "uhs")]
    assert specs, name
    for s in specs:
        parts = s.label.split("/")
        if "merwe" in parts:
            assert _rule(s) is None, s.label
        else:
            assert _rule(s) == "cdkf", s.label
        assert (s.filter_options.get("loop_closure") == "select") == ("select" in parts)
    # every study's faithful UHS has its Merwe variant, except where a run costs
    # CPU-hours (the particle sweep; the corridor with unknown association)
    labels = {s.label for s in specs}
    if name != "particle_sweep":
        assert any(lab.endswith("/merwe") for lab in labels), name


def test_the_second_editions_noise_fields_and_particles():
    """Zero-mean mixture in §5.1.1 with the one-sided one as a named variant; the
    corridor's mixture on the motion only; 200 particles in §5.4.1; one field per seed
    where a claim is about a kind of field; the selection rule in the loop-closure
    studies."""
    def specs(name):
        return EXPERIMENTS[name].specs(2, "full")

    for s in specs("gaussian_vs_nongaussian"):
        if s.tags["noise"] == "gaussian":
            assert s.motion_noise is None and s.sensor_noise is None
        else:
            assert s.motion_noise.kind == s.sensor_noise.kind == "mixture"
            zero_mean = s.tags["noise"] == "mixture"
            assert s.motion_noise.symmetric is s.sensor_noise.symmetric is (zero_mean or None)
            assert np.allclose(s.motion_noise.build().mean, 0.0) is zero_mean
    for s in specs("nearby_landmarks"):
        assert s.motion_noise.symmetric is True and np.allclose(s.motion_noise.build().mean, 0)
        assert s.sensor_noise.kind == "gaussian"
    assert {s.n_particles for s in specs("landmark_distribution") if s.filter != "ekf"} == {200}
    for name in ("landmark_distribution", "loop_size", "loop_size_extension"):
        assert all(s.env_kwargs["scenario_seed"] == s.seed for s in specs(name)), name
    for name in ("double_loop", "loop_closing", "gaussian_vs_nongaussian"):
        assert all("scenario_seed" not in s.env_kwargs for s in specs(name)), name
    for name in ("loop_closing", "double_loop", "map_evolution"):
        assert any(s.label.endswith("/select") for s in specs(name)), name
