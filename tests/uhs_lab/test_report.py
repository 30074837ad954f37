"""The report: its tables, its smoother pairing, its figures' helpers, and a report
without traces."""

import numpy as np
import pytest

from uhs_lab.experiments import (
    EXPERIMENTS,
    read_table,
    run_experiment,
)
from uhs_lab.experiments.report import write_report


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


def test_a_report_without_traces_keeps_what_it_drew_from_them(tmp_path):
    """A clone has the table, the figures, the compact traces and ``digest.json``, not the
    full traces: the report is the same (NEES-band shares recomputed from the compact
    traces, trace figures kept) with the absence said; without the compact traces the
    digest's shares are used, but not one recorded for other runs."""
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
    assert len(absent) == 1 and "compact traces" in absent[0]
    assert second.replace(absent[0] + "\n\n", "") == first
    (tmp_path / "traces" / "loop_closing.npz").unlink()  # the digest's shares, the same
    assert write_report(tmp_path).read_text() == second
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
