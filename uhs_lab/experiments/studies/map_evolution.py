"""§5.3: the domestic map and the few-landmark clusters."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.rule2 import claim, not_comparable
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    ALL_FILTERS,
    SELECT,
    notes,
    particles,
    specs_of,
    steps,
    thesis_filter,
    variant,
    with_smoother,
)
from uhs_lab.experiments.verdicts import Judgement, Rows, compare

NAME = "map_evolution"
FIELDS = ("domestic", "clusters")
CONFIGS = {(s, f): Config(f, group=s) for s in FIELDS for f in (*ALL_FILTERS, "isam2")}


def specs(runs: int, scale: str) -> list[RunSpec]:
    """§5.3: the domestic map with 300 particles (the thesis: RMSE ≈0.35 m, ≈0.02 rad)
    and the few-landmark clusters of Fig. 5.23, every filter with known ids. UKF-SLAM and
    UHS with Stirling's sigma points, each with the scaled Merwe rule as variant
    ``merwe``; UHS also closing loops by the thesis' selection (``select``, §5.3.3)."""
    entries = []
    for scen in FIELDS:
        kw = dict(scenario=scen, max_steps=steps(scale, None, 300), tags={"field": scen})
        for f in ALL_FILTERS:
            entries += thesis_filter(CONFIGS[scen, f], dict(
                n_particles=None if f in ("ekf", "ukf") else particles(scale, 300), **kw),
                select=True)
        if scen == "clusters" or scale == "small":  # see the notes: the domestic map's
            with_smoother(entries, CONFIGS[scen, "isam2"], **kw)  # iSAM2 run is too costly
    return specs_of(NAME, runs, entries)


#: UHS as the thesis writes it (Stirling's points, loops closed by selection, §5.3.3)
FAITHFUL = {s: variant(CONFIGS[s, "uhs"], SELECT) for s in FIELDS}


def judge_domestic(rows: Rows) -> Judgement:
    """Second edition: the thesis' figures (≈0.35 m, ≈0.02 rad) are under noise it does
    not state — not comparable; UHS reported relative to EKF-SLAM (both figures), and
    the principled variant (map joining) beside."""
    uhs, ekf = FAITHFUL["domestic"], CONFIGS["domestic", "ekf"]
    return claim([("position RMSE", not_comparable(rows, uhs, ekf, 0.35)),
                  ("heading RMSE", not_comparable(rows, uhs, ekf, 0.02,
                                                  key="orientation_rmse"))],
                 beside=[("UHS with map joining", not_comparable(
                     rows, CONFIGS["domestic", "uhs"], ekf, 0.35))])


CLUSTER_RIVALS = ("ekf", "ukf", "fastslam1", "hybrid")


def judge_clusters(rows: Rows) -> Judgement:
    """UHS (the faithful configuration) below each rival the thesis names (paired);
    map joining beside."""
    return claim([(f"vs {other}", compare(rows, FAITHFUL["clusters"],
                                          CONFIGS["clusters", other]))
                  for other in CLUSTER_RIVALS],
                 beside=[(f"UHS with map joining vs {other}", compare(
                     rows, CONFIGS["clusters", "uhs"], CONFIGS["clusters", other]))
                     for other in CLUSTER_RIVALS])


EXPERIMENT = Experiment(
    NAME, "5.3", "the domestic map and the few-landmark clusters, every filter (300 "
    "particles), known ids", specs, notes=notes(NAME), runs=30, reference_columns=("field",),
    claims=(
        Claim("§5.3: on the domestic map UHS with 300 particles reaches an RMSE of ≈0.35 m "
              "and ≈0.02 rad", judge_domestic,
              needs=(FAITHFUL["domestic"], CONFIGS["domestic", "ekf"])),
        Claim("§5.3 (Fig. 5.23): with a few clustered landmarks UHS is more accurate than "
              "EKF/UKF-SLAM, FastSLAM and HS", judge_clusters,
              needs=(FAITHFUL["clusters"],
                     *(CONFIGS["clusters", f] for f in CLUSTER_RIVALS)))))
