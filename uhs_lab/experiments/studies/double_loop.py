"""§5.4.2.2: the double loop."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.rule2 import claim, nees_ratio, not_comparable
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    MERWE,
    SELECT,
    notes,
    particles,
    specs_of,
    steps,
    thesis_filter,
    variant,
    with_smoother,
)
from uhs_lab.experiments.verdicts import (
    Judgement,
    Rows,
    Verdict,
    compare,
    consistent,
)

NAME = "double_loop"
UHS = Config("uhs", 500)
UHS_NOSPREAD = Config("uhs", 500, variant="nospread")
FASTSLAM1, FASTSLAM2 = Config("fastslam1", 500), Config("fastslam2", 500)
EKF, UKF, ISAM2 = Config("ekf"), Config("ukf"), Config("isam2")
#: UHS as the thesis writes it (Stirling's points, loops closed by selection), and the
#: Merwe variant
UHS_SELECT, UHS_MERWE = variant(UHS, SELECT), variant(UHS, MERWE)


def specs(runs: int, scale: str) -> list[RunSpec]:
    """§5.4.2.2's double loop (two laps): UHS and FastSLAM 1.0/2.0 with 500 particles,
    EKF/UKF-SLAM, known ids for every filter. UHS and UKF-SLAM with Stirling's sigma
    points, each with the scaled Merwe rule as variant ``merwe``; UHS also closing loops
    by the thesis' selection (``select``) and without the small-sample factor
    (``nospread``)."""
    kw = dict(scenario="double_loop", max_steps=steps(scale, None, 600))
    n = particles(scale, 500)
    entries = [*thesis_filter(UHS, dict(n_particles=n, **kw), select=True),
               *thesis_filter(UHS_NOSPREAD, dict(
                   n_particles=n, filter_options={"spread_correction": False}, **kw),
                   merwe=False),
               (FASTSLAM1, dict(n_particles=n, **kw)), (FASTSLAM2, dict(n_particles=n, **kw)),
               (EKF, kw), *thesis_filter(UKF, kw)]
    return specs_of(NAME, runs, with_smoother(entries, ISAM2, **kw))


def ekf_fails(rows: Rows, uhs: Config) -> Judgement:
    """"Filters such as EKF fail": EKF-SLAM inconsistent (its mean NEES ratio to iSAM2
    outside the margin) or its RMSE above ``uhs``'s (paired). *Does not hold* when
    EKF-SLAM is consistent and ``uhs``'s RMSE is significantly above EKF's."""
    ekf, vs = nees_ratio(rows, EKF, ISAM2), compare(rows, uhs, EKF)
    verdicts = (ekf.verdict, vs.verdict)
    if Verdict.NOT_RUN in verdicts:
        verdict = Verdict.NOT_RUN
    elif ekf.verdict is Verdict.DOES_NOT_HOLD or vs.verdict is Verdict.HOLDS:
        verdict = Verdict.HOLDS
    elif ekf.verdict is Verdict.HOLDS and vs.verdict is Verdict.DOES_NOT_HOLD:
        verdict = Verdict.DOES_NOT_HOLD
    else:
        verdict = Verdict.INCONCLUSIVE
    return Judgement(f"EKF-SLAM: {ekf.measured} ({ekf.text}); {vs.measured} ({vs.text})",
                     verdict)


def judge(rows: Rows) -> Judgement:
    """§5.4.2.2, second edition: UHS as the thesis writes it (Stirling's points, loops
    closed by selection) stays consistent — its per-seed mean NEES within 10 % of the
    iSAM2 smoother's, paired, where iSAM2 passes its own band — and EKF-SLAM fails. The
    thesis' RMSE figures (≈0.3 m, ≈0.02 rad) are under noise it does not state: not
    comparable, reported relative to EKF-SLAM beside the claim with the principled
    variant (map joining), the Merwe rule and the first edition's band rule."""
    return claim(
        [("consistent", nees_ratio(rows, UHS_SELECT, ISAM2)),
         ("EKF fails", ekf_fails(rows, UHS_SELECT))],
        beside=[("position RMSE", not_comparable(rows, UHS_SELECT, EKF, 0.3)),
                ("heading RMSE", not_comparable(rows, UHS_SELECT, EKF, 0.02,
                                                key="orientation_rmse")),
                ("UHS with map joining", nees_ratio(rows, UHS, ISAM2)),
                ("UHS with map joining, EKF fails", ekf_fails(rows, UHS)),
                ("UHS, Merwe rule", nees_ratio(rows, UHS_MERWE, ISAM2)),
                ("UHS without the small-sample factor", nees_ratio(rows, UHS_NOSPREAD, ISAM2)),
                ("the first edition's band rule", consistent(rows, UHS_SELECT))])


EXPERIMENT = Experiment(
    NAME, "5.4.2.2", "double loop: UHS and FastSLAM with 500 particles, EKF/UKF-SLAM", specs,
    notes=notes(NAME), runs=30, claims=(
        Claim("§5.4.2.2: UHS (500 particles) stays consistent through the double loop with an "
              "RMSE of ≈0.3 m and ≈0.02 rad, and EKF-SLAM fails", judge,
              needs=(UHS_SELECT, EKF, ISAM2)),))
