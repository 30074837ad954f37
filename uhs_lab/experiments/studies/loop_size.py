"""§5.2.2: consistency against the loop's size, and the project's extension of it."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    MERWE,
    notes,
    particles,
    specs_of,
    steps,
    stirling,
    with_smoother,
)
from uhs_lab.experiments.verdicts import (
    Judgement,
    Rows,
    Verdict,
    compare,
    consistent,
    join,
    verdict_of,
)

#: the thesis' loop-size field (§5.2.2): areas [m²]; the thesis' 100-500 m² are too small
#: for the car's 20-m turning circle (a deviation, named in the report)
AREAS = (600.0, 800.0, 1000.0, 1200.0, 1500.0, 2000.0)
#: the extension's square loops [m of side]
SIDES = (60.0, 100.0, 200.0)
#: the largest area each filter stays consistent up to, the thesis' Fig. 5.21
THESIS_AREA = {"fastslam1": 200, "hybrid": 500, "uhs": 1000}
#: the filter variants of both sweeps: (filter, ablation, its options). UHS with
#: Stirling's sigma points (the thesis'), and with the scaled Merwe rule (``merwe``)
VARIANTS = (("fastslam1", (), {}), ("fastslam2", (), {}), ("hybrid", (), {}),
            ("uhs", (), stirling("uhs")),
            ("hybrid", ("nospread",), {"spread_correction": False}),
            ("uhs", ("nospread",), stirling("uhs", {"spread_correction": False})),
            ("uhs", (MERWE,), {}))
#: each variant's name in the claims' text
VARIANT_NAMES = {(f, v): "/".join((f, *v)) for f, v, _ in VARIANTS}


def config(f: str, value: float, variant: tuple[str, ...] = ()) -> Config:
    """A variant at one swept ``value`` (area or side): ``uhs/600/nospread``."""
    return Config(f, setting=str(int(value)), variant=variant)


def sweep(name: str, runs: int, scale: str, scenario: str, key: str, values) -> list[RunSpec]:
    """Every :data:`VARIANTS` entry (100 particles) and iSAM2 at each ``key`` value of
    ``scenario`` (labels ``filter/value[/variant]``), each seed in its own field."""
    entries = []
    for f, variant, opts in VARIANTS:
        for v in values:
            entries.append((config(f, v, variant), dict(
                scenario=scenario, scenario_kwargs={key: v}, filter_options=dict(opts),
                n_particles=particles(scale, 100), max_steps=steps(scale, None, 300),
                tags={key: v})))
    for v in values:
        with_smoother(entries, config("isam2", v), scenario=scenario, scenario_kwargs={key: v},
                      max_steps=steps(scale, None, 300), tags={key: v})
    return specs_of(name, runs, entries, field_per_seed=True)


def values_in(rows: Rows, key: str) -> list[int]:
    return sorted({int(r[key]) for r in rows if r.get(key)})


def largest_consistent(rows: Rows, f: str, variant: tuple[str, ...], key: str) -> int:
    """The largest swept value up to which the variant is consistent at every value (0:
    not even at the first)."""
    largest = 0
    for v in values_in(rows, key):
        if consistent(rows, config(f, v, variant)).verdict is not Verdict.HOLDS:
            break
        largest = v
    return largest


def _largest(rows: Rows, key: str) -> dict[str, int]:
    return {VARIANT_NAMES[f, v]: largest_consistent(rows, f, v, key) for f, v, _ in VARIANTS}


def judge_area(rows: Rows) -> Judgement:
    """Thesis §5.2.2 / Fig. 5.21: UHS stays consistent up to a larger area than HS and
    FastSLAM. *Consistent* at an area: :func:`consistent` (the N-run NEES band rule on
    >= 90 % of steps). *holds* when UHS's largest consistent area exceeds both others',
    *does not hold* otherwise (ties included: the claim is "larger"); the hybrids
    without the small-sample factor are reported beside."""
    largest = _largest(rows, "area")
    txt = ", ".join(f"{f} {a or 'none'}" for f, a in largest.items())
    thesis = ", ".join(f"{f} {a}" for f, a in THESIS_AREA.items())
    ok = largest["uhs"] > max(largest["hybrid"], largest["fastslam1"])
    return Judgement(f"consistent at every area up to [m²]: {txt} (areas "
                     f"{values_in(rows, 'area')}; thesis: {thesis})", verdict_of(ok))


def judge_area_rmse(rows: Rows) -> Judgement:
    return join([(f"{a} m²", compare(rows, config("uhs", a), config("fastslam1", a)))
                 for a in values_in(rows, "area")])


def judge_side(rows: Rows) -> Judgement:
    largest = _largest(rows, "side")
    txt = ", ".join(f"{f} {a or 'none'}" for f, a in largest.items())
    ok = largest["uhs"] > max(largest["hybrid"], largest["fastslam1"])
    return Judgement(f"consistent at every side up to [m]: {txt}", verdict_of(ok))


def loop_size_specs(runs: int, scale: str) -> list[RunSpec]:
    """The thesis' set-up: 100 particles, 1 landmark per m² at random in an ``area``
    field (:func:`uhs_gym.scenarios.loop_area`), one loop; FastSLAM 1.0 (the thesis'),
    FastSLAM 2.0, HybridSLAM and UHS (those two also without the small-sample factor)."""
    return sweep("loop_size", runs, scale, "loop_area", "area",
                 AREAS if scale == "full" else AREAS[:2])


def extension_specs(runs: int, scale: str) -> list[RunSpec]:
    """The project's extension of §5.2.2: square loops of 60-200 m side at a fixed
    landmark density per metre of route (the set-up of earlier reports)."""
    return sweep("loop_size_extension", runs, scale, "loop_size", "side",
                 SIDES if scale == "full" else SIDES[:1])


#: what both claims of consistency read: every variant at every value
NEEDS = tuple(dict.fromkeys(Config(f) for f, _, _ in VARIANTS))

LOOP_SIZE = Experiment(
    "loop_size", "5.2.2", "consistency vs loop area at 1 landmark per m² (Fig. 5.21), 100 "
    "particles", loop_size_specs, notes=notes("loop_size"), runs=30,
    reference_columns=("area",), claims=(
        Claim("§5.2.2: UHS stays consistent up to 1000 m², HS to 500 m², FastSLAM to 200 m² — "
              "UHS up to a larger area than HS and FastSLAM", judge_area, needs=NEEDS),
        Claim("Fig. 5.21: UHS's position RMSE is below FastSLAM's at every area",
              judge_area_rmse, needs=(Config("uhs"), Config("fastslam1")))))

LOOP_SIZE_EXTENSION = Experiment(
    "loop_size_extension", "5.2.2 (extension)", "the project's extension: square loops of "
    "60-200 m side at a fixed landmark density per metre of route", extension_specs,
    runs=30, kind="extension", reference_columns=("side",), claims=(
        Claim("UHS stays consistent up to larger loops than HybridSLAM and FastSLAM (the "
              "project's extension of §5.2.2)", judge_side, needs=NEEDS),))
