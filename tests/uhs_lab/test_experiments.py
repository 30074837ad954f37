"""Experiment runner (determinism, cache, failures, parallel) and the report."""

import json

import numpy as np
import pytest

from uhs_lab.experiments import (
    EXPERIMENTS,
    ResultsStore,
    RunSpec,
    read_table,
    run_experiment,
    run_specs,
)
from uhs_lab.experiments.report import write_report
from uhs_lab.experiments.verdicts import Judgement, Verdict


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


def test_one_experiment_runs_small_and_reports(tmp_path):
    rows = run_experiment("loop_closing", runs=1, out=str(tmp_path), scale="small",
                          progress=False)
    assert rows and all(r["status"] == "ok" for r in rows)
    report = write_report(tmp_path).read_text()
    assert "## loop_closing" in report and (tmp_path / "loop_closing_rmse.png").exists()
    assert "**Smoke test**" in report and "smoke test, no verdict" in report
    # the same table read as a full-size one gets a verdict per claim
    from uhs_lab.experiments.sweep import read_table, write_table

    write_table([{k: v for k, v in r.items() if k != "scale"} for r in read_table(tmp_path)],
                tmp_path)
    report = write_report(tmp_path).read_text()
    assert "**Smoke test**" not in report
    for claim in EXPERIMENTS["loop_closing"].claims:
        line = next(line for line in report.splitlines() if line.startswith(f"| {claim.text}"))
        assert any(v in line for v in ("**holds**", "**does not hold**",
                                            "**inconclusive", "**not run**"))


@pytest.mark.integration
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


def test_bad_arguments():
    with pytest.raises(ValueError, match="experiment"):
        run_experiment("nope")
    with pytest.raises(ValueError, match="scale"):
        run_experiment("loop_closing", scale="huge")


def test_claim_comparisons_are_paired_and_need_significance():
    from uhs_lab.experiments.verdicts import is_less, paired_difference

    rng = np.random.default_rng(0)
    base = rng.normal(1.0, 0.5, 10)  # large seed-to-seed spread, shared by both labels
    rows = [dict(label=lab, seed=s, status="ok", position_rmse=float(base[s] + off))
            for s in range(10) for lab, off in (("a", 0.0), ("b", 0.05))]
    m, h = paired_difference(rows, "a", "b")
    assert m == pytest.approx(-0.05) and h == pytest.approx(0.0, abs=1e-12)
    assert is_less(rows, "a", "b")[1:] == (True, True)   # paired: significant
    assert is_less(rows, "b", "a")[1:] == (False, False)
    # +-0.5 alternating on a: the mean difference is still -0.05, now within the noise
    noisy = [dict(r, position_rmse=r["position_rmse"] + (0.5 * (-1) ** r["seed"]
                                                         if r["label"] == "a" else 0.0))
             for r in rows]
    assert is_less(noisy, "a", "b")[1:] == (False, True)


def test_ellipse_points_lie_on_the_k_sigma_contour():
    from uhs_gym.rendering import ellipse_points
    from uhs_lab.experiments.figures import ellipse_polyline

    means = np.array([[1.0, -2.0], [10.0, 5.0]])
    covs = np.array([[[4.0, 1.5], [1.5, 1.0]], [[0.25, 0.0], [0.0, 9.0]]])
    pts = ellipse_points(means, covs, nsigma=2.0, n=50)
    for m, c, p in zip(means, covs, pts, strict=True):
        d = p - m
        d2 = np.einsum("ni,ij,nj->n", d, np.linalg.inv(c), d)
        np.testing.assert_allclose(d2, 4.0, rtol=1e-9)
        # the outline reaches the 2-sigma extent along each axis
        np.testing.assert_allclose(np.abs(d).max(axis=0), 2 * np.sqrt(np.diag(c)), rtol=5e-3)
    line = ellipse_polyline(means, covs, 2.0).reshape(2, 33, 2)
    assert np.all(np.isnan(line[:, -1]))  # separators between outlines
    np.testing.assert_allclose(line[:, :-1], ellipse_points(means, covs, 2.0, n=32))


def test_ellipse_gain_is_a_stated_round_enlargement():
    from uhs_lab.experiments.figures import ellipse_gain

    cov = np.tile(np.diag([0.01, 0.0025]), (5, 1, 1))  # 0.1 m major sd: 2 sigma = 0.2 m
    assert ellipse_gain(cov, 100.0) == 5.0             # 0.5 m wanted on a 100 m plot
    assert ellipse_gain(cov, 300.0) == 10.0
    assert ellipse_gain(cov, 1e4) == 10.0              # capped
    assert ellipse_gain(np.tile(np.eye(2), (3, 1, 1)), 100.0) == 1.0  # visible: as is
    assert ellipse_gain(np.zeros((0, 2, 2)), 100.0) == 1.0


def test_smoother_ratio_is_taken_within_the_same_world():
    from uhs_lab.experiments.report import smoother_reference
    from uhs_lab.experiments.traces import world_key

    rows = [dict(filter="isam2", scenario="loop_size", side=60.0, status="ok", position_rmse=0.1),
            dict(filter="isam2", scenario="loop_size", side=60.0, status="ok", position_rmse=0.3),
            dict(filter="isam2", scenario="loop_size", side=200.0, status="ok",
                 position_rmse=1.0),
            dict(filter="isam2", scenario="loop_size", side=200.0, status="error",
                 position_rmse=9.0),
            dict(filter="uhs", scenario="loop_size", side=200.0, status="ok", position_rmse=2.0)]
    ref = smoother_reference(rows)
    assert ref == {world_key(rows[0]): pytest.approx(0.2), world_key(rows[2]): 1.0}
    assert ref[world_key(rows[4])] == 1.0  # UHS at 200 m is compared with iSAM2 at 200 m


def test_compare_says_holds_does_not_hold_or_inconclusive_with_seeds_needed():
    from uhs_lab.experiments.verdicts import Judgement, Verdict, combine, compare

    rng = np.random.default_rng(1)
    base = rng.normal(1.0, 0.5, 10)
    noise = 0.1 * (-1.0) ** np.arange(10)  # paired differences offset +- 0.1

    def rows(offset, spread=1.0):
        return [dict(label=lab, seed=s, status="ok",
                     position_rmse=float(base[s] + (offset + spread * noise[s]
                                                    if lab == "a" else 0.0)))
                for s in range(10) for lab in ("a", "b")]

    assert compare(rows(-0.5), "a", "b").text == "holds"
    assert compare(rows(+0.5), "a", "b").text == "does not hold"
    verdict = compare(rows(-0.02), "a", "b").text
    assert verdict.startswith("inconclusive (") and "seeds would be needed" in verdict
    m = float(np.mean(-0.02 + noise))
    need = int(verdict.split("(")[1].split()[0])
    assert need == pytest.approx((1.96 * np.std(noise, ddof=1) / abs(m)) ** 2, rel=0.3)
    assert need > 10  # not significant with the 10 seeds we have
    holds, fails = Judgement("", Verdict.HOLDS), Judgement("", Verdict.DOES_NOT_HOLD)
    unsure = Judgement("", Verdict.INCONCLUSIVE, "40 seeds would be needed")
    assert combine([holds, holds]).text == "holds"
    assert combine([holds, fails]).text == "does not hold"
    assert combine([holds, unsure]).text == "inconclusive (40 seeds would be needed)"
    assert combine([]).verdict is Verdict.INCONCLUSIVE  # nothing compared holds nothing


def _pair_rows(diff, base_mean=1.0, n=12, spread=0.02, seed=2):
    rng = np.random.default_rng(seed)
    base = rng.normal(base_mean, 0.3, n)
    noise = spread * (-1.0) ** np.arange(n)
    return [dict(label=lab, seed=s, status="ok",
                 position_rmse=float(base[s] + (diff + noise[s] if lab == "a" else 0.0)))
            for s in range(n) for lab in ("a", "b")]


def test_equivalence_by_two_one_sided_tests():
    from uhs_lab.experiments.verdicts import equivalent

    mean_b = np.mean([r["position_rmse"] for r in _pair_rows(0.0) if r["label"] == "b"])
    assert equivalent(_pair_rows(0.01), "a", "b", 0.10).text == "holds"
    assert equivalent(_pair_rows(0.5 * mean_b), "a", "b", 0.10).text == "does not hold"
    # a small difference but a spread too wide to show it within the margin
    verdict = equivalent(_pair_rows(0.02, spread=0.3), "a", "b", 0.10).text
    assert verdict.startswith("inconclusive (") and "seeds would be needed" in verdict


def test_failed_or_nan_configurations_are_not_run():
    from uhs_lab.experiments.verdicts import Judgement, Verdict, combine, compare, equivalent

    rows = _pair_rows(-0.5)
    rows[0] = dict(rows[0], status="error", position_rmse=None)
    j = compare(rows, "a", "b")
    assert j.text == "not run" and "failed" in j.measured
    nan = _pair_rows(-0.5)
    nan[2] = dict(nan[2], position_rmse=float("nan"))
    assert compare(nan, "a", "b").text == "not run"
    assert equivalent(nan, "a", "b").text == "not run"
    assert compare(_pair_rows(-0.5), "a", "missing").text == "not run"
    assert combine([Judgement("", Verdict.HOLDS), Judgement("", Verdict.NOT_RUN)]).text == \
        "not run"


def test_within_factor_judges_each_hybrid_by_its_interval():
    from uhs_lab.experiments.verdicts import within_factor

    rng = np.random.default_rng(1)

    def table(mean, sd, n=10, status="ok"):
        rows = [dict(label="ekf", seed=0, status="ok", position_rmse=1.0),
                dict(label="ukf", seed=0, status="ok", position_rmse=1.2)]
        rows += [dict(label="hs", seed=k, status=status,
                      position_rmse=float(mean + sd * rng.standard_normal()))
                 for k in range(n)]
        return rows

    def judge(rows):
        return within_factor(rows, ("hs",), ("ekf", "ukf"), 1.05)

    assert judge(table(0.98, 0.01)).text == "holds"            # the best Gaussian is ekf
    assert judge(table(1.15, 0.01)).text == "does not hold"
    assert judge(table(1.05, 0.20)).text.startswith("inconclusive")
    assert judge(table(1.0, 0.01, status="failed")).text == "not run"
    assert "limit 1.05 x ekf 1.000 m" in judge(table(0.98, 0.01)).measured


def test_consistency_is_the_nees_band_share():
    from uhs_lab.experiments.verdicts import consistent

    def rows(share, status="ok", mean=3.1):
        return [dict(label="uhs", seed=k, status=status, mean_nees=mean, nees_in_band=share)
                for k in range(10)]

    assert consistent(rows(0.95), "uhs").text == "holds"
    assert consistent(rows(0.85), "uhs").text == "does not hold"  # a mean near 3 is not enough
    assert consistent(rows(0.95, status="failed"), "uhs").text == "not run"
    assert consistent(rows(None), "uhs").text == "not run"
    assert consistent(rows(0.95, mean=float("nan")), "uhs").text == "not run"
    assert "10-run band on 95.0 %" in consistent(rows(0.95), "uhs").measured


def test_matches_value_is_a_one_sample_equivalence_test():
    from uhs_lab.experiments.verdicts import matches_value

    def rows(mean, sd, n=12, key="position_rmse"):
        rng = np.random.default_rng(3)
        return [dict(label="u", seed=k, status="ok", **{key: float(mean + sd * z)})
                for k, z in enumerate(rng.standard_normal(n))]

    assert matches_value(rows(0.31, 0.01), "u", 0.30).text == "holds"
    assert matches_value(rows(0.60, 0.01), "u", 0.30).text == "does not hold"
    assert matches_value(rows(0.15, 0.01), "u", 0.30).text == "does not hold"
    verdict = matches_value(rows(0.32, 0.2), "u", 0.30).text
    assert verdict.startswith("inconclusive (") and "seeds would be needed" in verdict
    assert matches_value(rows(0.02, 0.001, key="orientation_rmse"), "u", 0.02,
                         key="orientation_rmse", unit="rad").text == "holds"
    bad = rows(0.31, 0.01)
    bad[0] = dict(bad[0], status="error")
    assert matches_value(bad, "u", 0.30).text == "not run"


def _sweep_rows(knee_at, n_seeds=10, sd=0.01, label="f", seed=0):
    """RMSE 1 m from ``knee_at`` particles up, growing tenfold per decade below it."""
    rng = np.random.default_rng(seed)
    out = []
    for n in (1, 10, 100, 1000, 5000):
        for s in range(n_seeds):
            grow = (knee_at / n) if n < knee_at else 1.0
            out.append(dict(label=f"{label}/{n}", seed=s, status="ok", n_particles=n,
                            position_rmse=float(grow + sd * rng.standard_normal())))
    return out


def test_knee_is_the_smallest_count_within_ten_percent_from_there_on():
    from uhs_lab.experiments.verdicts import knee, knee_interval

    labels = {n: f"f/{n}" for n in (1, 10, 100, 1000, 5000)}
    assert knee(_sweep_rows(100), labels) == 100
    assert knee(_sweep_rows(1000), labels) == 1000
    assert knee(_sweep_rows(1), labels) == 1
    k, lo, hi = knee_interval(_sweep_rows(100), labels)
    assert (k, lo, hi) == (100, 100, 100)
    # a count whose RMSE dips inside the band but rises above it at a larger count is no
    # knee: the band must hold from the knee on
    rows = _sweep_rows(10)
    for r in rows:
        if r["n_particles"] == 100:
            r["position_rmse"] += 0.5
    assert knee(rows, labels) == 1000


def test_knee_below_is_paired_and_says_each_verdict():
    from uhs_lab.experiments.verdicts import knee_below

    counts = (1, 10, 100, 1000, 5000)
    a = {n: f"a/{n}" for n in counts}
    b = {n: f"b/{n}" for n in counts}
    rows = _sweep_rows(10, label="a") + _sweep_rows(1000, label="b", seed=1)
    assert knee_below(rows, a, b).text == "holds"
    assert knee_below(rows, b, a).text == "does not hold"
    same = _sweep_rows(100, label="a") + _sweep_rows(100, label="b", seed=1)
    assert knee_below(same, a, b).text == "does not hold"  # equal knees: not below
    # at 10 particles half the seeds are 30 % off: the full sample's knee ties with b's,
    # but about one bootstrap sample in six puts it at 10, so "below" is neither shown
    # nor refuted
    split = _sweep_rows(100, label="a", sd=0.0) + _sweep_rows(100, label="b", sd=0.0)
    for r in split:
        if r["label"] == "a/10":
            r["position_rmse"] = 1.0 if r["seed"] < 5 else 1.3
    assert knee_below(split, a, b).text.startswith("inconclusive")
    broken = [dict(r, status="error") if r["label"] == "a/10" else r for r in rows]
    assert knee_below(broken, a, b).text == "not run"


def test_smoother_ratio_is_per_seed_within_the_same_world():
    from uhs_lab.experiments.report import smoother_ratio

    rows = []
    for s, (f_rmse, s_rmse) in enumerate([(2.0, 1.0), (3.0, 1.0), (1.0, 1.0)]):
        rows += [dict(label="uhs", filter="uhs", scenario="loop", seed=s, status="ok",
                      position_rmse=f_rmse),
                 dict(label="isam2", filter="isam2", scenario="loop", seed=s, status="ok",
                      position_rmse=s_rmse),
                 dict(label="isam2", filter="isam2", scenario="other", seed=s, status="ok",
                      position_rmse=100.0)]
    m, h = smoother_ratio(rows, "uhs")
    assert m == pytest.approx(2.0) and np.isfinite(h)  # mean of 2, 3, 1; the other world unused
    assert np.isnan(smoother_ratio(rows, "missing")[0])


def test_the_smoother_reference_shares_what_the_filter_is_told():
    """Told the nominal noise, a filter's ratio is to the smoother told the nominal noise,
    not to the one told the true noise in the same world; two smoother runs under one key
    give no ratio (the key would not say which is the reference)."""
    from uhs_lab.experiments.report import smoother_ratio

    rows = []
    for s in range(3):
        for model, smoother in (("nominal", 2.0), ("true", 1.0)):
            rows += [dict(label=f"ekf/{model}", filter="ekf", scenario="loop", noise="mixture",
                          model=model, seed=s, status="ok", position_rmse=4.0),
                     dict(label=f"isam2/{model}", filter="isam2", scenario="loop",
                          noise="mixture", model=model, seed=s, status="ok",
                          position_rmse=smoother)]
    assert smoother_ratio(rows, "ekf/nominal", ("noise", "model"))[0] == pytest.approx(2.0)
    assert smoother_ratio(rows, "ekf/true", ("noise", "model"))[0] == pytest.approx(4.0)
    assert np.isnan(smoother_ratio(rows, "ekf/nominal", ("noise",))[0])  # ambiguous


def test_infinite_nees_is_never_dropped_from_the_reported_mean():
    from uhs_lab.experiments.report import _nees_cell

    rows = [dict(mean_nees=3.0, nees_nonfinite_share=0.0), dict(mean_nees=3.2,
                                                                nees_nonfinite_share=0.0)]
    assert _nees_cell(rows).startswith("3.10")
    rows[1]["nees_nonfinite_share"] = 0.02
    cell = _nees_cell(rows)
    assert cell.startswith("∞ (1 % of steps ∞") and "finite steps 3.10" in cell
    rows[1]["nees_nonfinite_share"] = 0.0004  # one step in 5000 (a rank-2 first step)
    assert _nees_cell(rows).startswith("∞ (0.02 % of steps ∞")


def test_stored_only_reports_an_unfinished_study_as_interim(tmp_path, capsys):
    from uhs_lab import cli
    from uhs_lab.experiments.report import INTERIM
    from uhs_lab.experiments.sweep import read_coverage

    # the small study's short runs, read as a full-size table (no "scale" parameter)
    specs = EXPERIMENTS["loop_closing"].specs(1, "small")
    first = [s for s in specs if s.label == specs[0].label]
    run_specs(first, tmp_path, progress=False)  # what a runner elsewhere has stored so far
    rows = run_specs(specs, tmp_path, progress=False, compute=False)
    assert [r["key"] for r in rows] == [s.key() for s in first]
    assert len(ResultsStore(tmp_path).journal_entries()) == len(first)  # nothing computed
    cov = read_coverage(tmp_path)["loop_closing"]
    assert (cov["planned"], cov["stored"]) == (len(specs), len(first))
    assert set(cov["incomplete"]) == {s.label for s in specs} - {specs[0].label}
    # an experiment planned with nothing stored, through the CLI
    assert cli.main(["experiment", "double_loop", "--scale", "small", "--stored-only",
                     "--out", str(tmp_path), "--quiet"]) == 0
    assert "0 stored runs" in capsys.readouterr().out
    report = write_report(tmp_path).read_text()
    assert f"**Interim** (`--stored-only`): {len(first)} of {len(specs)} planned runs" in report
    assert "## double_loop" in report and "**Not run**: none of its" in report
    for name in ("loop_closing", "double_loop"):
        for claim in EXPERIMENTS[name].claims:
            assert f"* {name}: {claim.text} — **{INTERIM.text}**" in report
    # the rest computed: complete, and judged
    run_specs(specs, tmp_path, progress=False)
    assert read_coverage(tmp_path)["loop_closing"]["incomplete"] == {}
    report = write_report(tmp_path).read_text()
    assert "**Interim**" not in report.split("## double_loop")[0]
    for claim in EXPERIMENTS["loop_closing"].claims:
        line = next(x for x in report.splitlines() if x.startswith(f"* loop_closing: {claim.text}"))
        assert INTERIM.text not in line and "smoke test" not in line


def test_an_interim_report_judges_the_claims_whose_configurations_are_complete(
        tmp_path, monkeypatch):
    from uhs_lab.experiments import claims, studies
    from uhs_lab.experiments.report import INTERIM

    def specs(runs, scale):
        return [RunSpec(experiment="t", label=f"{lab}/ekf", scenario="clusters", filter="ekf",
                        seed=s, max_steps=150) for lab in ("a", "b") for s in range(2)]

    def judge(rows):
        return Judgement(f"{len(rows)} rows", Verdict.HOLDS)

    exp = claims.Experiment("t", "0", "a study", specs, claims=(
        claims.Claim("claim on a", judge, needs=("a/",)),
        claims.Claim("claim on b", judge, needs=("b/",)),
        claims.Claim("claim on all", judge)))
    monkeypatch.setitem(studies.EXPERIMENTS, "t", exp)
    all_specs = specs(2, "full")
    run_specs([s for s in all_specs if s.label == "a/ekf"] + all_specs[2:3], tmp_path,
              progress=False)  # a complete, b one seed of two
    run_specs(all_specs, tmp_path, progress=False, compute=False)
    report = write_report(tmp_path).read_text()
    assert "| claim on a | 3 rows | **holds** |" in report
    assert f"| claim on b | waits for b/ekf | **{INTERIM.text}** |" in report
    assert f"| claim on all | waits for b/ekf | **{INTERIM.text}** |" in report
    assert exp.claims[0].reads({"b/ekf": {}}) == [] and exp.claims[2].reads(["b/ekf"])


def test_a_claim_of_parts_is_decided_once_a_complete_part_does_not_hold():
    """All of three comparisons on a synthetic table with known differences: a part on
    complete configurations that does not hold decides the claim before the rest are
    run; a complete part that holds or is inconclusive, or one with failed runs, does
    not; with everything complete the verdict is :func:`combine`'s."""
    from uhs_lab.experiments.claims import Claim, all_of
    from uhs_lab.experiments.verdicts import compare

    def table(diff_ab, diff_ac, n=12):
        rng = np.random.default_rng(3)
        base = rng.normal(1.0, 0.3, n)
        noise = 0.02 * (-1.0) ** np.arange(n)
        off = {"a": 0.0, "b": -diff_ab, "c": -diff_ac, "d": 0.5}  # a - b = diff_ab + noise
        return [dict(label=lab, seed=s, status="ok",
                     position_rmse=float(base[s] + off[lab] + (noise[s] if lab == "a" else 0)))
                for s in range(n) for lab in ("a", "b", "c", "d")]

    claim = all_of("a beats b, c and d",
                   *(Claim(f"beats {o}", lambda rows, o=o: compare(rows, "a", o), needs=("a", o))
                     for o in ("b", "c", "d")))
    assert claim.needs == ("a", "b", "c", "d") and [p.text for p in claim.parts] == \
        ["beats b", "beats c", "beats d"]
    rows = table(+0.5, -0.5)  # a is worse than b, better than c
    early = claim.judge_early(rows, ["d"])
    text, verdict = early.measured, early.text
    assert verdict == "does not hold"
    assert text.startswith("beats b: a − b") and "(does not hold)" in text and "beats c:" in text
    assert "decided without beats d (waits for d" in text
    assert claim.judge_early(table(-0.5, -0.5), ["d"]) is None  # every complete part holds
    assert claim.judge_early(table(-0.001, -0.5), ["d"]) is None  # inconclusive
    assert claim.judge_early(rows, ["a"]) is None  # no part is complete
    assert claim.judge_early(rows, []) is None  # nothing waits: judge() decides
    failed = [dict(r, status="error") if r["label"] == "c" else r for r in rows]
    assert claim.judge_early(failed, ["d"]) is None  # a complete part is not run
    assert claim.judge(table(-0.5, -0.5)).text == "holds"
    assert claim.judge(rows).text == "does not hold"
    assert Claim("plain", compare).judge_early(rows, ["d"]) is None
    with pytest.raises(ValueError, match="parts"):
        all_of("no parts")
    with pytest.raises(ValueError, match="without needs"):
        all_of("a part reading every label", Claim("beats b", compare))


def test_an_interim_report_shows_a_claim_decided_by_a_complete_part(tmp_path, monkeypatch):
    from uhs_lab.experiments import claims, studies

    def specs(runs, scale):
        return [RunSpec(experiment="t", label=f"{lab}/ekf", scenario="clusters", filter="ekf",
                        seed=s, max_steps=150) for lab in ("a", "b") for s in range(2)]

    def fails(rows):
        return Judgement("a fails", Verdict.DOES_NOT_HOLD)

    def unknown(rows):
        raise AssertionError("a part still waiting is not judged")

    exp = claims.Experiment("t", "0", "a study", specs, claims=(
        claims.all_of("claim on a and b", claims.Claim("part a", fails, ("a/",)),
                           claims.Claim("part b", unknown, ("b/",))),))
    monkeypatch.setitem(studies.EXPERIMENTS, "t", exp)
    all_specs = specs(2, "full")
    run_specs(all_specs[:3], tmp_path, progress=False)  # a complete, b one seed of two
    run_specs(all_specs, tmp_path, progress=False, compute=False)
    report = write_report(tmp_path).read_text()
    assert ("| claim on a and b | part a: a fails (does not hold); decided without part b "
            "(waits for b/ekf, which cannot make the claim hold) | **does not hold** |") in report
    # a complete part that holds does not decide the claim: the report shows it, interim
    exp = claims.Experiment("t", "0", "a study", specs, claims=(
        claims.all_of("claim on a and b",
                      claims.Claim("part a", lambda rows: Judgement("a wins", Verdict.HOLDS),
                                   ("a/",)),
                      claims.Claim("part b", unknown, ("b/",))),))
    monkeypatch.setitem(studies.EXPERIMENTS, "t", exp)
    report = write_report(tmp_path).read_text()
    assert ("| claim on a and b | waits for b/ekf; its complete parts so far: part a: a wins "
            "(holds) | **not run (interim: runs missing)** |") in report
    assert exp.claims[0].judged_parts([], []) == ""  # nothing waits: judge() decides


def test_a_report_without_traces_keeps_what_it_drew_from_them(tmp_path):
    """A clone has the table, the figures and ``digest.json``, not the traces: the report
    is the same (NEES-band shares from the digest, trace figures kept) with the absence
    said; a share recorded for other runs is not reused."""
    import shutil

    from uhs_lab.experiments.digest import read_digest, write_digest
    from uhs_lab.experiments.sweep import write_table

    run_experiment("loop_closing", runs=2, out=str(tmp_path), scale="small", progress=False)
    write_table([{k: v for k, v in r.items() if k != "scale"} for r in read_table(tmp_path)],
                tmp_path)  # judged as a full-size table
    first = write_report(tmp_path).read_text()
    digest = read_digest(tmp_path)["loop_closing"]
    assert digest["nees_in_band"] and digest["trace_figures"]
    shutil.rmtree(tmp_path / "runs")
    run_experiment("loop_closing", runs=2, out=str(tmp_path), scale="small", progress=False,
                   compute=False)  # restores the table's runs, without traces
    second = write_report(tmp_path).read_text()
    absent = [line for line in second.splitlines() if line.startswith("**Traces absent**")]
    assert len(absent) == 1 and "from `digest.json`" in absent[0]
    assert second.replace(absent[0] + "\n\n", "") == first
    assert all((tmp_path / f).exists() for f in digest["trace_figures"])
    # a share recorded for other runs (the runs' hash differs) is shown as missing
    lab = sorted(digest["nees_in_band"])[0]
    changed = read_digest(tmp_path)
    changed["loop_closing"]["nees_in_band"][lab]["runs"] = "0" * 16
    write_digest(tmp_path, changed)
    third = write_report(tmp_path).read_text()
    row = next(line for line in third.splitlines() if line.startswith(f"| {lab} |"))
    assert row.split("|")[7].strip() == "—"
    assert lab not in read_digest(tmp_path)["loop_closing"]["nees_in_band"]
