"""§5.1.2: the thesis' corridor of nearby landmarks under its non-Gaussian noise."""

from __future__ import annotations

from uhs_lab.experiments import rule2
from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    LASER_GAUSSIAN,
    MERWE,
    MIXTURE,
    NO_TRACK_MANAGEMENT,
    SIM_ASSOCIATION,
    notes,
    particles,
    specs_of,
    steps,
    thesis_filter,
    variant,
)
from uhs_lab.experiments.verdicts import Judgement, Rows, compare, equivalent

NAME = "nearby_landmarks"
ASSOCIATIONS = ("unknown", "known")
#: the thesis' particle counts per filter (EKF-SLAM: none)
RUNS = (("fastslam1", 100), ("fastslam1", 1000), ("fastslam2", 100), ("fastslam2", 1000),
        ("hybrid", 100), ("uhs", 100), ("ekf", None))
#: not run: none (deviation (6) of the notes was FastSLAM 2.0 (1000) with unknown
#: association, run since the compiled particle kernels, #44)
NOT_RUN: set[tuple[str, str, int | None]] = set()
CONFIGS = {(a, f, n): Config(f, n, group=a) for a in ASSOCIATIONS for f, n in RUNS}


def specs(runs: int, scale: str) -> list[RunSpec]:
    """The thesis' corridor (1,800 landmarks, ~4.5 km) under its non-Gaussian motion
    noise (the zero-mean mixture; the laser Gaussian), every filter told the true noise
    models, the thesis' particle counts; the whole set twice: unknown association for
    every filter (ML for the particle filters, NN for the hybrids' fusion, NN for
    EKF-SLAM) and known ids for every filter. UHS with Stirling's sigma points; with the
    scaled Merwe rule (``merwe``) under known ids only (a run costs CPU-minutes)."""
    # the route winds in lanes inside the thesis' box (Figs 5.4a, 5.5a): stated, so the
    # runs on the road that ran away in x (before 2026-12-18) are never read as these
    road = {"n_landmarks": 1800 if scale == "full" else 200, "width": 500.0,
            "lane_spacing": 20.0}
    entries = []
    for assoc in ASSOCIATIONS:
        for f, n in RUNS:
            if (assoc, f, n) in NOT_RUN:
                continue
            opts: dict = {}
            if assoc == "unknown":
                opts["association"] = SIM_ASSOCIATION[f]
                if f == "ekf":
                    opts.update(NO_TRACK_MANAGEMENT)
            entries += thesis_filter(CONFIGS[assoc, f, n], dict(
                scenario="corridor", scenario_kwargs=dict(road),
                env_kwargs={"expose_ids": False} if assoc == "unknown" else {},
                motion_noise=MIXTURE, sensor_noise=LASER_GAUSSIAN, matched="true",
                filter_options=opts, n_particles=particles(scale, n) if n else None,
                max_steps=steps(scale, None, 500), tags={"association": assoc}),
                merwe=assoc == "known")
    # no iSAM2 yardstick: on the whole corridor it would cost CPU-hours a run (notes)
    return specs_of(NAME, runs, entries)


def claim(text: str, assoc: str) -> Claim:
    """Second edition: "matches" is an equivalence within 10 % of FastSLAM 1.0 (1000)'s
    RMSE (two one-sided tests; the thesis' FastSLAM, Appendix B), "EKF fails" EKF's RMSE
    above UHS's (paired): the decisive parts. FastSLAM 2.0 (1000), outside the thesis'
    comparison, and UHS with the Merwe rule are reported beside."""
    uhs, ekf = CONFIGS[assoc, "uhs", 100], CONFIGS[assoc, "ekf", None]
    fs1, fs2 = CONFIGS[assoc, "fastslam1", 1000], CONFIGS[assoc, "fastslam2", 1000]
    merwe = variant(uhs, MERWE)

    def judge(rows: Rows) -> Judgement:
        beside = [("matches FastSLAM 2.0 (1000)", equivalent(rows, uhs, fs2, margin=0.10))]
        if any(r.get("label") == merwe.label for r in rows):
            beside.append(("UHS with the Merwe rule matches FastSLAM 1.0 (1000)",
                           equivalent(rows, merwe, fs1, margin=0.10)))
        return rule2.claim([("matches FastSLAM 1.0 (1000)", equivalent(rows, uhs, fs1,
                                                                       margin=0.10)),
                            ("EKF-SLAM fails (above UHS)", compare(rows, uhs, ekf))],
                           beside=beside)

    return Claim(text, judge, needs=(uhs, fs1, ekf))


EXPERIMENT = Experiment(
    NAME, "5.1.2", "the whole corridor of nearby landmarks under the thesis' non-Gaussian "
    "noise (every filter told the true noise): FastSLAM 1.0/2.0 with 100 and 1000 "
    "particles, HS and UHS with 100, EKF-SLAM; unknown association for every filter, "
    "and known ids for every filter", specs,
    notes=notes(NAME), reference_columns=("association",), claims=(
        claim("§5.1.2: UHS with 100 particles matches FastSLAM with 1000, and EKF-SLAM with "
              "unknown association fails (every filter with unknown association)", "unknown"),
        claim("the same with known ids for every filter (the association removed from the "
              "comparison)", "known")))
