"""The study's claims under the verdict rule's second edition (#47), on synthetic tables
made to hold, to fail and to stay inconclusive: the loop-size threshold as an interval
against a reference that must pass its own band, "EKF fails", a faithful configuration
that decides while the principled variant only stands beside it, and one-sided figures."""

import numpy as np

from uhs_lab.experiments.studies import double_loop, landmark_distribution, loop_size
from uhs_lab.experiments.verdicts import Verdict

RNG = np.random.default_rng(0)
SEEDS = 30


def _runs(label, values, filter_=None, **extra):
    f = filter_ or label.split("/")[0]
    return [{"label": label, "filter": f, "seed": s, "status": "ok", **extra,
             **{k: float(v[s]) for k, v in values.items()}} for s in range(SEEDS)]


def _nees(ratio, base, share):
    """Per-seed mean NEES ``ratio`` x the reference's (with a 2 % per-seed jitter)."""
    return {"mean_nees": base * ratio * np.exp(RNG.normal(0, 0.02, SEEDS))}


def _loop_size_table(uhs_up_to, rivals_up_to, isam2_share=0.95, areas=(600, 1000, 2000)):
    """Every variant of the sweep at each area: consistent (NEES ratio 1.0) up to its
    threshold, 1.6x above it; iSAM2's band share ``isam2_share`` (a number, or per area)."""
    up_to = {"uhs/select": uhs_up_to, **rivals_up_to}
    rows = []
    for a in areas:
        base = 3.0 * np.exp(RNG.normal(0, 0.1, SEEDS))
        share = isam2_share[a] if isinstance(isam2_share, dict) else isam2_share
        rows += _runs(f"isam2/{a}", {"mean_nees": base}, area=a, nees_in_band=share)
        for (f, v), name in loop_size.VARIANT_NAMES.items():
            ratio = 1.0 if a <= up_to.get(name, 0) else 1.6
            rows += _runs(loop_size.config(f, a, v).label, _nees(ratio, base, share),
                          filter_=f, area=a, nees_in_band=0.9)
    return rows


def test_loop_size_holds_fails_ties_and_needs_a_reference_that_passes_its_band():
    holds = loop_size.judge_area(_loop_size_table(2000, {"hybrid": 600, "fastslam1": 0}))
    assert holds.verdict is Verdict.HOLDS, holds.measured
    assert "uhs/select 2000" in holds.measured and "hybrid 600" in holds.measured
    fails = loop_size.judge_area(_loop_size_table(600, {"hybrid": 1000, "fastslam1": 0}))
    assert fails.verdict is Verdict.DOES_NOT_HOLD, fails.measured
    # the first edition counted a tie (every filter "none") as "does not hold"
    tie = loop_size.judge_area(_loop_size_table(1000, {"hybrid": 1000, "fastslam1": 600}))
    assert tie.verdict is Verdict.INCONCLUSIVE and tie.detail == "tied"
    # where the smoother fails its own band no filter can be judged consistent there
    shares = {600: 0.41, 1000: 0.95, 2000: 0.95}
    blind = loop_size.judge_area(_loop_size_table(2000, {"hybrid": 0, "fastslam1": 0}, shares))
    assert blind.verdict is Verdict.INCONCLUSIVE, blind.measured
    assert "not comparable" in blind.measured and "at least none" in blind.measured
    # ... unless the rivals already fail there: then UHS's interval is open above theirs
    lo, hi, why = loop_size.consistent_up_to(
        _loop_size_table(2000, {}, shares), "uhs", ("select",), "area")
    assert (lo, hi) == (0, float("inf")) and "not comparable" in why


def _double_loop_table(uhs_ratio, ekf_ratio, uhs_rmse, ekf_rmse, join_ratio=1.0):
    base = 3.0 * np.exp(RNG.normal(0, 0.1, SEEDS))
    rows = _runs("isam2", {"mean_nees": base}, nees_in_band=0.95)
    for cfg, ratio, rmse in ((double_loop.UHS_SELECT, uhs_ratio, uhs_rmse),
                             (double_loop.UHS, join_ratio, uhs_rmse),
                             (double_loop.EKF, ekf_ratio, ekf_rmse)):
        rows += _runs(cfg.label, {**_nees(ratio, base, 0.9),
                                  "position_rmse": RNG.normal(rmse, 0.01, SEEDS),
                                  "orientation_rmse": RNG.normal(0.01, 0.001, SEEDS)},
                      filter_=cfg.filter, nees_in_band=0.9)
    return rows


def test_double_loop_is_decided_by_the_faithful_uhs_and_ekf_failing():
    # consistent UHS, EKF overconfident: holds, whatever the absolute RMSE
    holds = double_loop.judge(_double_loop_table(1.0, 1.8, 0.40, 0.38))
    assert holds.verdict is Verdict.HOLDS, holds.measured
    assert "not comparable" in holds.measured  # the thesis' 0.3 m, beside the claim
    # consistent UHS, but EKF consistent and more accurate: EKF does not fail
    ekf_fine = double_loop.judge(_double_loop_table(1.0, 1.0, 0.45, 0.38))
    assert ekf_fine.verdict is Verdict.DOES_NOT_HOLD and "EKF fails" in ekf_fine.detail
    # the selection rule overconfident: does not hold, even with a consistent map joining
    # beside it (the principled variant never decides the claim)
    faithful_bad = double_loop.judge(_double_loop_table(1.8, 1.8, 0.40, 0.38, join_ratio=1.0))
    assert faithful_bad.verdict is Verdict.DOES_NOT_HOLD
    assert faithful_bad.detail.startswith("decided by consistent")
    assert "UHS with map joining" in faithful_bad.measured


def test_landmark_errors_are_one_sided_bounds():
    def table(uniform, random):
        rows = []
        for field, rmse in (("uniform", uniform), ("random", random)):
            for cfg in (landmark_distribution.CONFIGS[field, "uhs"],
                        landmark_distribution.variant(landmark_distribution.CONFIGS[field, "uhs"],
                                                      "merwe")):
                rows += _runs(cfg.label, {"map_rmse": RNG.normal(rmse, 0.01, SEEDS)},
                              filter_="uhs", field=field)
        return rows

    # the first edition failed 0.16 m against "≈0.30 m": better than the figure now holds
    assert landmark_distribution.judge_errors(table(0.16, 0.16)).verdict is Verdict.HOLDS
    worse = landmark_distribution.judge_errors(table(0.16, 0.55))
    assert worse.verdict is Verdict.DOES_NOT_HOLD and "decided by random" in worse.detail
