"""§5.1.4: RMSE and run time against the particle count on the dense road."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.rule2 import claim, knee_below_or_tie
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import notes, specs_of, steps, stirling
from uhs_lab.experiments.verdicts import Judgement, Rows, knee, knee_below, knee_interval

NAME = "particle_sweep"
#: particle counts of the sweep, log-spaced from 1 to 5000 (the thesis: 20 counts from 1
#: to 5000 in steps of about 100+; log spacing resolves the knees at 350-1000 as well)
SWEEP = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)
SMALL_SWEEP = (1, 10, 30)
FILTERS = ("fastslam1", "fastslam2", "hybrid", "uhs")
#: the thesis' knees (§5.1.4, Fig. 5.13): where the RMSE starts growing as N falls
THESIS_KNEE = {"fastslam1": 1000, "hybrid": 700, "uhs": 350}
KNEE_WITHIN = 0.10
#: each filter's curve: as a label prefix, every count of either scale
CURVES = {f: Config(f) for f in FILTERS}


def specs(runs: int, scale: str) -> list[RunSpec]:
    """The thesis' road of §5.1.3 (432 landmarks) with the default motion and laser noise
    (the thesis does not state this run's noise), particle counts 1..5000; UHS with
    Stirling's sigma points (no Merwe variant: UHS's sweep costs CPU-hours)."""
    ns = SWEEP if scale == "full" else SMALL_SWEEP
    entries = [(Config(f, n), dict(
        scenario="dense_road", scenario_kwargs={"noise": "default"}, filter_options=stirling(f),
        env_kwargs={"max_detections": 32}, max_steps=steps(scale, None, 300), n_particles=n,
        tags={"particles": n})) for f in FILTERS for n in ns]
    # no iSAM2 yardstick: on the whole road it costs about a CPU-hour a run (notes)
    return specs_of(NAME, runs, entries)


def curve(rows: Rows, f: str) -> dict[int, str]:
    """``{particles: label}`` of filter ``f``'s runs in the table."""
    return {int(r["n_particles"]): r["label"] for r in rows if r.get("filter") == f
            and r.get("n_particles")}


def judge_knees(rows: Rows) -> Judgement:
    """UHS's knee below HybridSLAM's and FastSLAM 1.0's (paired bootstrap over seeds);
    each knee with its interval beside the thesis'."""
    knees = []
    for f in FILTERS:
        k, lo, hi = knee_interval(rows, curve(rows, f), KNEE_WITHIN)
        thesis = THESIS_KNEE.get(f)
        knees.append(f"{f} {k:g} [{lo:g}, {hi:g}]" + (f" (thesis ≈{thesis})" if thesis else ""))
    uhs = curve(rows, "uhs")
    parts = claim([(f"UHS vs {other}", tie_inconclusive(rows, uhs, curve(rows, other)))
                   for other in ("hybrid", "fastslam1")])
    return Judgement(f"knee (smallest N within {100 * KNEE_WITHIN:.0f} % of the N={max(SWEEP)} "
                     "RMSE from there on; 95 % bootstrap interval): " + ", ".join(knees) + "; "
                     + parts.measured, parts.verdict, parts.detail)


def tie_inconclusive(rows: Rows, a: dict[int, str], b: dict[int, str]) -> Judgement:
    """"``a``'s knee below ``b``'s" (:func:`knee_below`), a tie *inconclusive* (second
    edition)."""
    return knee_below_or_tie(knee_below(rows, a, b, KNEE_WITHIN),
                             knee(rows, a, KNEE_WITHIN), knee(rows, b, KNEE_WITHIN))


def judge_hybrid_knee(rows: Rows) -> Judgement:
    """HybridSLAM's knee below FastSLAM 1.0's (the thesis: ≈700 vs ≈1000)."""
    return tie_inconclusive(rows, curve(rows, "hybrid"), curve(rows, "fastslam1"))


EXPERIMENT = Experiment(
    NAME, "5.1.4", "RMSE and run time vs particles (1-5000) on the dense road (Figs "
    "5.13-5.14)", specs, notes=notes(NAME), claims=(
        Claim("§5.1.4: the RMSE starts growing as particles fall at ≈350 for UHS, ≈700 for "
              "HS, ≈1000 for FastSLAM — UHS's knee below HS's and FastSLAM's", judge_knees,
              needs=tuple(CURVES.values())),
        Claim("§5.1.4: HS's knee (≈700) below FastSLAM's (≈1000)", judge_hybrid_knee,
              needs=(CURVES["hybrid"], CURVES["fastslam1"]))))
