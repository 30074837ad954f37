"""The verdict rule on synthetic tables with known differences: each test holds, does not
hold or is inconclusive on purpose."""

import numpy as np
import pytest

from uhs_lab.experiments.verdicts import Judgement, Verdict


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


def test_compare_says_holds_does_not_hold_or_inconclusive_with_seeds_needed():
    from uhs_lab.experiments.verdicts import combine, compare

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
    # at 80 % power: ((z_0.975 + z_0.8) sd / |mean|)^2 (the first edition's omitted z_0.8)
    assert need == pytest.approx(((1.96 + 0.8416) * np.std(noise, ddof=1) / abs(m)) ** 2,
                                 rel=0.3)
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
    from uhs_lab.experiments.verdicts import combine, compare, equivalent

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
