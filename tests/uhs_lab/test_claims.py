"""Claims made of parts and interim reports: a claim is judged once what it reads is
complete, or decided early by a complete part that does not hold."""

import numpy as np
import pytest

from uhs_lab.experiments import (
    EXPERIMENTS,
    ResultsStore,
    RunSpec,
    run_specs,
)
from uhs_lab.experiments.report import write_report
from uhs_lab.experiments.verdicts import Judgement, Verdict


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
