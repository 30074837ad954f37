"""§5.4.1-5.4.2: uniform vs random landmark fields, unknown association for every filter."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.rule2 import at_most, claim
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    MERWE,
    NO_TRACK_MANAGEMENT,
    SIM_ASSOCIATION,
    notes,
    particles,
    specs_of,
    steps,
    thesis_filter,
    variant,
)
from uhs_lab.experiments.verdicts import Judgement, Rows, compare, mean_of

NAME = "landmark_distribution"
FIELDS = ("uniform", "random")
FILTERS = ("ekf", "fastslam1", "fastslam2", "hybrid", "uhs")
CONFIGS = {(s, f): Config(f, group=s) for s in FIELDS for f in FILTERS}
#: the thesis' error range of UHS's landmark estimates [m] per field (±, per axis)
THESIS_ERROR = {"uniform": 0.30, "random": 0.40}
#: the particle filters' count, the thesis' (§5.4.1: "200 particles are used")
PARTICLES = 200


def specs(runs: int, scale: str) -> list[RunSpec]:
    """The uniform grid and the random field on the same route (§5.4.1-5.4.2), unknown
    association for every filter (ML for FastSLAM, NN for the hybrids, NN for EKF), the
    thesis' 200 particles (§5.4.1), each seed's own field (the grid is the same for
    every seed; the random field is drawn from the seed). UHS with Stirling's sigma
    points, and with the scaled Merwe rule as variant ``merwe``."""
    entries = []
    for scen in FIELDS:
        for f in FILTERS:
            opts = {"association": SIM_ASSOCIATION[f]}
            if f == "ekf":
                opts.update(NO_TRACK_MANAGEMENT)
            entries += thesis_filter(CONFIGS[scen, f], dict(
                scenario=scen, filter_options=opts,
                n_particles=None if f == "ekf" else particles(scale, PARTICLES),
                env_kwargs={"expose_ids": False}, max_steps=steps(scale, None, 300),
                tags={"field": scen}))
    return specs_of(NAME, runs, entries, field_per_seed=True)


def judge_errors(rows: Rows) -> Judgement:
    """The thesis' error figures of UHS: "within" ±0.30 m (uniform, §5.4.1) and ±0.40 m
    (random, Fig. 5.40) — one landmark's per-axis error range — judged one-sided as an
    upper bound on the whole map's RMSE (a stricter reading: a filter better than the
    figure holds). The Merwe rule beside."""
    def bound(cfg, limit):
        return at_most(rows, cfg, limit, key="map_rmse", claim="within")

    return claim([(f, bound(CONFIGS[f, "uhs"], lim)) for f, lim in THESIS_ERROR.items()],
                 beside=[(f"{f}, Merwe rule", bound(variant(CONFIGS[f, "uhs"], MERWE), lim))
                         for f, lim in THESIS_ERROR.items()])


AMBIGUITY = ("fastslam1", "fastslam2", "hybrid", "uhs")


def judge_ambiguity(rows: Rows) -> Judgement:
    """Fig. 5.41: the share of landmarks outside the 2-sigma threshold falls from
    FastSLAM (≈60 %) to HS (≈30 %) to UHS (≈15 %): UHS's share below HS's and HS's below
    FastSLAM 1.0's (paired, random field)."""
    rows = [dict(r, map_out_2sigma=1.0 - float(r["map_in_2sigma"]))
            if r.get("map_in_2sigma") is not None else r for r in rows]  # the caller's stay
    shares = ", ".join(f"{f} {100 * mean_of(rows, CONFIGS['random', f], 'map_out_2sigma'):.0f} %"
                       for f in AMBIGUITY)
    parts = claim([(f"{a} below {b}", compare(rows, CONFIGS["random", a], CONFIGS["random", b],
                                              key="map_out_2sigma"))
                   for a, b in (("uhs", "hybrid"), ("hybrid", "fastslam1"))])
    return Judgement(f"outside 2σ: {shares} (thesis 60 / 30 / 15 % FastSLAM / HS / UHS); "
                     f"{parts.measured}", parts.verdict, parts.detail)


EXPERIMENT = Experiment(
    NAME, "5.4", "uniform vs random landmark fields, unknown association for every filter",
    specs, notes=notes(NAME), reference_columns=("field",), runs=30, claims=(
        Claim("§5.4.1-5.4.2: UHS estimates landmarks within ≈±0.30 m on the uniform field and "
              "≈±0.40 m on the random one", judge_errors,
              needs=(CONFIGS["uniform", "uhs"], CONFIGS["random", "uhs"])),
        Claim("Fig. 5.41: about 60 % (FastSLAM), 30 % (HS) and 15 % (UHS) of the estimates "
              "lie outside the 2σ threshold — UHS below HS below FastSLAM", judge_ambiguity,
              needs=tuple(CONFIGS["random", f] for f in AMBIGUITY))))
