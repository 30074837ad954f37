"""§5.1.3: the whole dense road at the two noise extremes (sample impoverishment)."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.rule2 import claim
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    MERWE,
    cheap_seeds,
    notes,
    particles,
    specs_of,
    steps,
    thesis_filter,
    variant,
)
from uhs_lab.experiments.verdicts import Judgement, Rows, compare, equivalent, join

NAME = "noise_mismatch"
VARIANTS = ("zero_motion", "zero_sensor")
RUNS = (("fastslam1", 200), ("fastslam1", 5000), ("fastslam2", 200), ("hybrid", 200),
        ("uhs", 200))
CONFIGS = {(v, f, n): Config(f, n, group=v) for v in VARIANTS for f, n in RUNS}


def specs(runs: int, scale: str) -> list[RunSpec]:
    """The whole dense road (432 landmarks), each noise extreme; FastSLAM 1.0 (the
    motion-proposal FastSLAM the sample-impoverishment claim is about) with 200 and 5000
    particles, FastSLAM 2.0 beside it (200), HybridSLAM and UHS with 200 (UHS with
    Stirling's sigma points, and with the scaled Merwe rule as variant ``merwe``)."""
    cheap, costly = [], []
    for v in VARIANTS:
        for f, n in RUNS:
            (costly if n == 5000 else cheap).extend(thesis_filter(CONFIGS[v, f, n], dict(
                scenario="dense_road", scenario_kwargs={"noise": v},
                env_kwargs={"max_detections": 32}, max_steps=steps(scale, None, 400),
                n_particles=particles(scale, n), tags={"variant": v})))
    # the rule's seeds per configuration: a 200-particle run costs seconds, a
    # 5000-particle one minutes (``runs``)
    return specs_of(NAME, cheap_seeds(runs, scale), cheap) + specs_of(NAME, runs, costly)


def judge_mismatch(rows: Rows) -> Judgement:
    """Second edition: UHS(200) below FastSLAM 1.0(200) in both extremes (paired: the
    decisive parts, the thesis' FastSLAM); FastSLAM 2.0 and the Merwe rule beside."""
    return claim([(f"{v}: vs fastslam1", compare(rows, CONFIGS[v, "uhs", 200],
                                                 CONFIGS[v, "fastslam1", 200]))
                  for v in VARIANTS],
                 beside=[*((f"{v}: vs fastslam2", compare(rows, CONFIGS[v, "uhs", 200],
                                                          CONFIGS[v, "fastslam2", 200]))
                           for v in VARIANTS),
                         *((f"{v}: Merwe rule vs fastslam1", compare(
                             rows, variant(CONFIGS[v, "uhs", 200], MERWE),
                             CONFIGS[v, "fastslam1", 200])) for v in VARIANTS)])


def judge_mismatch_large(rows: Rows) -> Judgement:
    """UHS(200) matches FastSLAM 1.0 with 5000 (within 10 %, two one-sided tests)."""
    return join([(v, equivalent(rows, CONFIGS[v, "uhs", 200], CONFIGS[v, "fastslam1", 5000],
                                margin=0.10)) for v in VARIANTS])


EXPERIMENT = Experiment(
    NAME, "5.1.3", "the whole dense road, zero motion noise / 0.1 m laser and the reverse",
    specs, notes=notes(NAME), reference_columns=("variant",), claims=(
        Claim("§5.1.3: UHS copes with both noise extremes better than FastSLAM with the same "
              "particles (200)", judge_mismatch,
              needs=tuple(CONFIGS[v, f, 200] for v in VARIANTS
                          for f in ("uhs", "fastslam1"))),
        Claim("§5.1.3: UHS with 200 particles matches FastSLAM with 5000 (within 10 %)",
              judge_mismatch_large,
              needs=tuple(CONFIGS[v, f, n] for v in VARIANTS
                          for f, n in (("uhs", 200), ("fastslam1", 5000))))))
