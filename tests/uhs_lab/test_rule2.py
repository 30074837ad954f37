"""The verdict rule's second edition on synthetic tables: every test is made to hold, to
fail and to stay inconclusive, and its power and calibration figures are checked against
their formulas and a simulation."""

import math

import numpy as np
import pytest
from scipy.stats import norm

from uhs_lab.experiments.rule2 import (
    at_least,
    at_most,
    band_pass_rate,
    claim,
    knee_below_or_tie,
    nees_ratio,
    not_comparable,
    seeds_for_power,
)
from uhs_lab.experiments.verdicts import Judgement, Verdict, combine


def _rows(label, values, key="position_rmse", **extra):
    return [{"label": label, "seed": s, "status": "ok", key: float(v), **extra}
            for s, v in enumerate(values)]


def test_seeds_for_power_is_the_normal_formula_and_detects_at_that_rate():
    # (1.96 + 0.8416)^2 (1 / 0.5)^2 = 31.4 -> 32
    assert seeds_for_power(1.0, 0.5) == 32
    assert seeds_for_power(1.0, 0.5, sides=1) == math.ceil(((norm.ppf(0.95) + norm.ppf(0.8))
                                                              / 0.5) ** 2)
    assert seeds_for_power(1.0, 0.0) == math.inf
    # at that many seeds a true effect of 0.5 sd is detected about 80 % of the time
    rng = np.random.default_rng(0)
    n = int(seeds_for_power(1.0, 0.5))
    d = rng.normal(0.5, 1.0, (4000, n))
    t = d.mean(axis=1) / (d.std(axis=1, ddof=1) / math.sqrt(n))
    assert 0.76 < np.mean(t > 2.04) < 0.84
    with pytest.raises(ValueError, match="power"):
        seeds_for_power(1.0, 0.5, power=1.5)


def test_at_most_holds_for_a_filter_better_than_the_figure():
    rng = np.random.default_rng(1)
    # the first edition's two-sided "about 0.35 m" failed a 0.067 m filter; one-sided holds
    better = at_most(_rows("ekf", rng.normal(0.067, 0.01, 30)), "ekf", 0.35 * 1.25)
    assert better.verdict is Verdict.HOLDS, better.measured
    worse = at_most(_rows("ekf", rng.normal(0.60, 0.02, 30)), "ekf", 0.35 * 1.25)
    assert worse.verdict is Verdict.DOES_NOT_HOLD
    close = at_most(_rows("ekf", rng.normal(0.44, 0.2, 10)), "ekf", 0.4375)
    assert close.verdict is Verdict.INCONCLUSIVE and "80 % power" in close.detail
    reaches = at_least(_rows("uhs", rng.normal(0.97, 0.01, 30), key="share"), "uhs", 0.9,
                       key="share")
    assert reaches.verdict is Verdict.HOLDS
    short = at_least(_rows("uhs", rng.normal(0.5, 0.01, 30), key="share"), "uhs", 0.9,
                     key="share")
    assert short.verdict is Verdict.DOES_NOT_HOLD


def test_failed_runs_are_not_run():
    rows = _rows("ekf", [0.1, 0.2])
    rows[1]["status"] = "error"
    assert at_most(rows, "ekf", 1.0).verdict is Verdict.NOT_RUN


def test_not_comparable_reports_the_filter_relative_to_the_reference():
    rng = np.random.default_rng(2)
    base = rng.normal(0.06, 0.005, 20)
    rows = _rows("uhs", base * 1.1) + _rows("ekf", base)
    j = not_comparable(rows, "uhs", "ekf", 0.35)
    assert j.verdict is Verdict.NOT_COMPARABLE and "1.10x" in j.measured


def _nees_rows(label, values, share):
    return _rows(label, values, key="mean_nees", nees_in_band=share)


def test_nees_ratio_holds_fails_and_needs_a_reference_that_passes_its_band():
    rng = np.random.default_rng(3)
    ref = rng.normal(3.0, 0.3, 30)
    same = _nees_rows("uhs", ref * rng.normal(1.0, 0.02, 30), 0.8) + _nees_rows("isam2", ref,
                                                                               0.97)
    j = nees_ratio(same, "uhs", "isam2")
    assert j.verdict is Verdict.HOLDS, j.measured
    assert "uhs 80.0 %" in j.measured and "isam2 97.0 %" in j.measured
    over = _nees_rows("uhs", ref * 1.5, 0.4) + _nees_rows("isam2", ref, 0.97)
    assert nees_ratio(over, "uhs", "isam2").verdict is Verdict.DOES_NOT_HOLD
    noisy = _nees_rows("uhs", ref * rng.lognormal(0.05, 0.3, 30), 0.8) \
        + _nees_rows("isam2", ref, 0.97)
    assert nees_ratio(noisy, "uhs", "isam2").verdict is Verdict.INCONCLUSIVE
    failing_ref = _nees_rows("uhs", ref, 0.4) + _nees_rows("isam2", ref, 0.41)
    j = nees_ratio(failing_ref, "uhs", "isam2")
    assert j.verdict is Verdict.NOT_COMPARABLE and "own band" in j.detail


def test_band_rule_calibration():
    # independent steps: the average NEES is in its 95 % band on 95 % of the steps
    rate, share = band_pass_rate(30, 400, 0.0, trials=100)
    assert 0.94 < share < 0.96 and rate == 1.0
    # autocorrelated steps (the same error carried over many steps): the share still
    # averages 95 %, but it varies from run set to run set, and a consistent filter
    # fails the 90 % rule in a sizeable share of the trials
    rate_c, share_c = band_pass_rate(30, 400, 0.995, trials=100)
    assert 0.90 < share_c < 0.99 and rate_c < 0.95
    with pytest.raises(ValueError, match="rho"):
        band_pass_rate(30, 10, 1.0)


def test_combine_with_not_comparable_parts():
    hold = Judgement("", Verdict.HOLDS)
    nc = Judgement("", Verdict.NOT_COMPARABLE)
    inc = Judgement("", Verdict.INCONCLUSIVE, "9 seeds")
    assert combine([hold, nc]).verdict is Verdict.NOT_COMPARABLE
    assert combine([hold, nc, inc]).verdict is Verdict.INCONCLUSIVE
    assert combine([nc, Judgement("", Verdict.DOES_NOT_HOLD)]).verdict is Verdict.DOES_NOT_HOLD


def test_a_claim_is_decided_by_its_decisive_parts_and_names_the_one_that_decided():
    holds = Judgement("UHS − EKF = −0.2 ± 0.1", Verdict.HOLDS)
    fails = Judgement("UHS − FS2 = +16 ± 11", Verdict.DOES_NOT_HOLD)
    j = claim([("UHS vs EKF", holds)], beside=[("UHS vs FastSLAM 2.0", fails)])
    assert j.verdict is Verdict.HOLDS and "beside the claim" in j.measured
    j = claim([("UHS vs EKF", holds), ("UHS vs FastSLAM 2.0", fails)])
    assert j.verdict is Verdict.DOES_NOT_HOLD and j.detail == "decided by UHS vs FastSLAM 2.0"
    with pytest.raises(ValueError, match="decisive"):
        claim([])


def test_tied_knees_are_inconclusive():
    first = Judgement("knee 50 vs 50 particles", Verdict.DOES_NOT_HOLD)
    assert knee_below_or_tie(first, 50, 50).verdict is Verdict.INCONCLUSIVE
    assert knee_below_or_tie(first, 100, 50).verdict is Verdict.DOES_NOT_HOLD
