"""Compact traces (#47): what they keep of a run, that the report's NEES-in-band shares are
computed from them, and that every share of the committed second-edition report is
recomputed from the committed compact traces, within the study's size budget."""

from pathlib import Path

import numpy as np

from uhs_gym.metrics import chi2_band
from uhs_lab.experiments import compact, read_table, run_experiment
from uhs_lab.experiments.digest import read_digest
from uhs_lab.experiments.report import write_report

#: the study's second edition, committed with its compact traces
STUDY = Path(__file__).resolve().parents[2] / "examples" / "results" / "thesis_ch5_2nd"


def test_a_compact_trace_keeps_the_scans_in_the_stated_types():
    n = 80
    t = 0.025 * np.arange(1, n + 1)
    cov = np.tile(np.diag([0.04, 0.09, 0.01]), (n, 1, 1))
    arrays = {"time": t, "nees": np.linspace(1, 5, n), "position_error": np.ones(n),
              "orientation_error": np.full(n, 0.1), "pose_cov": cov}
    c = compact.compact_run(arrays)
    k = compact.scan_steps(t)
    assert np.array_equal(k, np.arange(7, n, 8))  # 0.2 s, 0.4 s, ...: every eighth step
    assert c["nees"].dtype == np.float32 and np.array_equal(c["nees"],
                                                             arrays["nees"][k].astype(np.float32))
    assert c["position_sigma"].dtype == np.float16
    assert len(c["position_error"]) == len(k[::compact.CURVE_EVERY])  # the curves: each second
    assert np.allclose(c["position_sigma"], np.sqrt(0.13), rtol=1e-3)
    assert np.allclose(c["heading_sigma"], 0.1, rtol=1e-3)
    assert compact.compact_run({"time": t}) is None  # a replay: no true pose, no NEES


def test_the_report_computes_its_shares_from_the_compact_traces(tmp_path):
    rows = run_experiment("loop_closing", runs=3, out=str(tmp_path), scale="small",
                          progress=False)
    write_report(tmp_path)
    shares = {lab: rec["share"]
              for lab, rec in read_digest(tmp_path)["loop_closing"]["nees_in_band"].items()}
    assert shares and set(shares) == {r["label"] for r in rows}
    # the same share straight from the full traces, at the scan steps
    from uhs_lab.experiments.traces import trace_file

    for lab, share in shares.items():
        series = []
        for r in (r for r in rows if r["label"] == lab):
            with np.load(trace_file(tmp_path, r)) as d:
                series.append(d["nees"][compact.scan_steps(d["time"])].astype(np.float32))
        n = min(map(len, series))
        m = np.mean([s[:n].astype(float) for s in series], axis=0)
        lo, hi = chi2_band(3, len(series))
        assert share == float(np.mean((m >= lo) & (m <= hi))), lab
    runs = compact.read_compact(tmp_path, "loop_closing")
    assert compact.nees_in_band(read_table(tmp_path), runs) == shares


def test_every_committed_share_is_recomputed_from_the_committed_compact_traces():
    rows = read_table(STUDY)
    digest = read_digest(STUDY)
    report = (STUDY / "REPORT.md").read_text()
    checked = 0
    for name, entry in digest.items():
        recorded = {lab: rec["share"] for lab, rec in entry.get("nees_in_band", {}).items()}
        if not recorded:
            continue
        sub = [r for r in rows if r["experiment"] == name]
        again = compact.nees_in_band(sub, compact.read_compact(STUDY, name))
        assert again == recorded, name
        for lab, share in recorded.items():
            assert f"| {lab} |" in report and f" {100 * share:.1f} % |" in report
            checked += 1
    assert checked > 0
    assert compact.size_mb(STUDY) <= compact.BUDGET_MB


def test_the_scan_correlation_recovers_an_ar1_errors_coefficient():
    """The band rule's calibration reads rho from NEES series: on the NEES of AR(1)
    Gaussian errors (3 dof) it returns their coefficient, and about 0 on white ones."""
    rng = np.random.default_rng(0)
    for rho in (0.0, 0.9, 0.97):
        e = np.empty((30, 3000, 3))
        e[:, 0] = rng.standard_normal((30, 3))
        for t in range(1, 3000):
            e[:, t] = rho * e[:, t - 1] + np.sqrt(1 - rho**2) * rng.standard_normal((30, 3))
        got = compact.scan_correlation(list((e**2).sum(-1)))
        assert abs(got - rho) < (0.15 if rho == 0 else 0.02), (rho, got)
