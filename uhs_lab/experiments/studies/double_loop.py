"""§5.4.2.2: the double loop."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    notes,
    particles,
    specs_of,
    steps,
    thesis_filter,
    with_smoother,
)
from uhs_lab.experiments.verdicts import (
    Judgement,
    Rows,
    Verdict,
    compare,
    consistent,
    matches_value,
)

NAME = "double_loop"
UHS = Config("uhs", 500)
UHS_NOSPREAD = Config("uhs", 500, variant="nospread")
FASTSLAM1, FASTSLAM2 = Config("fastslam1", 500), Config("fastslam2", 500)
EKF, UKF, ISAM2 = Config("ekf"), Config("ukf"), Config("isam2")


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


def judge(rows: Rows) -> Judgement:
    """§5.4.2.2: UHS (500) stays consistent, RMSE ≈0.3 m and ≈0.02 rad, and EKF fails
    ("fails": EKF-SLAM not consistent, or UHS's RMSE below EKF's, paired)."""
    c = consistent(rows, UHS)
    off = consistent(rows, UHS_NOSPREAD).measured
    pos = matches_value(rows, UHS, 0.3)
    head = matches_value(rows, UHS, 0.02, key="orientation_rmse", unit="rad")
    ekf = consistent(rows, EKF)
    vs = compare(rows, UHS, EKF)
    if ekf.verdict is Verdict.DOES_NOT_HOLD or vs.verdict is Verdict.HOLDS:
        fails = Judgement("", Verdict.HOLDS)
    else:
        fails = Judgement("", Verdict.NOT_RUN if Verdict.NOT_RUN in (ekf.verdict, vs.verdict)
                          else Verdict.DOES_NOT_HOLD)
    return Judgement(
        f"{c.measured} ({c.text}; without the small-sample factor: {off}); {pos.measured} "
        f"({pos.text}); {head.measured} ({head.text}); EKF fails: {ekf.measured} ({ekf.text}), "
        f"{vs.measured} ({vs.text}) -> {fails.text}", Verdict.NOT_RUN).combined(
            [c, pos, head, fails])


EXPERIMENT = Experiment(
    NAME, "5.4.2.2", "double loop: UHS and FastSLAM with 500 particles, EKF/UKF-SLAM", specs,
    notes=notes(NAME), runs=30, claims=(
        Claim("§5.4.2.2: UHS (500 particles) stays consistent through the double loop with an "
              "RMSE of ≈0.3 m and ≈0.02 rad, and EKF-SLAM fails", judge, needs=(UHS, EKF)),))
