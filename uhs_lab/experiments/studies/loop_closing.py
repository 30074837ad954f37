"""§5.2.1: consistency through loop closure (NEES/NIS and sigma bounds over time)."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.rule2 import claim, nees_ratio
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
from uhs_lab.experiments.verdicts import Judgement, Rows, consistent

NAME = "loop_closing"
UHS = Config("uhs", 200)
# the small-sample factor was tuned after seeing NEES: reported off too
UHS_NOSPREAD = Config("uhs", 200, variant="nospread")
UKF = Config("ukf")
ISAM2 = Config("isam2")
#: UHS as the thesis writes it (Stirling's points, loops closed by selection), and the
#: variants run beside it
UHS_SELECT, UHS_MERWE = variant(UHS, SELECT), variant(UHS, MERWE)


def specs(runs: int, scale: str) -> list[RunSpec]:
    """UHS (200) and UKF-SLAM with Stirling's sigma points, each with the scaled Merwe
    rule as variant ``merwe``; UHS also closing loops by the thesis' selection
    (``select``) and without the small-sample factor (``nospread``); iSAM2."""
    n = particles(scale, 200)
    kw = dict(scenario="loop", max_steps=steps(scale, None, 600))
    entries = [*thesis_filter(UHS, dict(n_particles=n, **kw), select=True),
               *thesis_filter(UHS_NOSPREAD, dict(
                   n_particles=n, filter_options={"spread_correction": False}, **kw),
                   merwe=False),
               *thesis_filter(UKF, kw)]
    return specs_of(NAME, runs, with_smoother(entries, ISAM2, **kw))


def judge(rows: Rows) -> Judgement:
    """Second edition: UHS as the thesis writes it is consistent — its per-seed mean NEES
    within 10 % of the iSAM2 smoother's (paired; only where iSAM2 passes its own band).
    Beside: map joining (the principled variant), the Merwe rule, no small-sample
    factor, UKF-SLAM, and the first edition's band rule."""
    return claim([("UHS (Stirling, selection)", nees_ratio(rows, UHS_SELECT, ISAM2))], beside=[
        ("UHS with map joining", nees_ratio(rows, UHS, ISAM2)),
        ("UHS, Merwe rule", nees_ratio(rows, UHS_MERWE, ISAM2)),
        ("UHS without the small-sample factor", nees_ratio(rows, UHS_NOSPREAD, ISAM2)),
        ("UKF-SLAM", nees_ratio(rows, UKF, ISAM2)),
        ("the first edition's band rule", consistent(rows, UHS_SELECT))])


EXPERIMENT = Experiment(
    NAME, "5.2.1", "loop closing: NEES/NIS and sigma bounds over time", specs, runs=30,
    notes=notes(NAME),
    claims=(Claim("§5.2.1: UHS stays consistent through loop closure (NEES and NIS, Figs "
                  "5.18-5.19)", judge, needs=(UHS_SELECT, ISAM2)),))
