"""§5.2.2: consistency against the loop's size, and the project's extension of it."""

from __future__ import annotations

import math

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.rule2 import nees_ratio
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    MERWE,
    SELECT,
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
    join,
)

#: the thesis' loop-size field (§5.2.2): areas [m²]; the thesis' 100-500 m² are too small
#: for the car's 20-m turning circle (a deviation, named in the report)
AREAS = (600.0, 800.0, 1000.0, 1200.0, 1500.0, 2000.0)
#: the extension's square loops [m of side]
SIDES = (60.0, 100.0, 200.0)
#: the largest area each filter stays consistent up to, the thesis' Fig. 5.21
THESIS_AREA = {"fastslam1": 200, "hybrid": 500, "uhs": 1000}
#: the filter variants of both sweeps: (filter, ablation, its options). UHS with
#: Stirling's sigma points (the thesis'), closing loops by the thesis' selection
#: (``select``, §5.2: the faithful configuration) or by map joining (the principled
#: variant, the package's default), and with the scaled Merwe rule (``merwe``)
VARIANTS = (("fastslam1", (), {}), ("fastslam2", (), {}), ("hybrid", (), {}),
            ("uhs", (), stirling("uhs")),
            ("hybrid", ("nospread",), {"spread_correction": False}),
            ("uhs", ("nospread",), stirling("uhs", {"spread_correction": False})),
            ("uhs", (MERWE,), {}),
            ("uhs", (SELECT,), stirling("uhs", {"loop_closure": "select"})))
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


def consistent_up_to(rows: Rows, f: str, variant: tuple[str, ...], key: str
                     ) -> tuple[int, float, str]:
    """The largest swept value up to which the variant is consistent, as an interval:
    ``(lo, hi, why)``. Consistent at a value: its per-seed mean NEES within 10 % of the
    iSAM2 smoother's there (:func:`~uhs_lab.experiments.rule2.nees_ratio`, judged only
    where iSAM2 passes its own band). ``lo``: consistent at every value up to it (0: not
    even at the first); ``hi`` equals ``lo`` where the next value *does not hold* or
    none is left, else ``inf`` (that value is inconclusive or not comparable: ``why``)."""
    lo = 0
    for v in values_in(rows, key):
        j = nees_ratio(rows, config(f, v, variant), config("isam2", v))
        if j.verdict is Verdict.HOLDS:
            lo = v
            continue
        if j.verdict is Verdict.DOES_NOT_HOLD:
            return lo, lo, ""
        return lo, math.inf, f"{j.text} at {v}"
    return lo, lo, ""


def _interval(lo: int, hi: float) -> str:
    return f"{lo or 'none'}" if hi == lo else f"at least {lo or 'none'}"


def _larger(rows: Rows, key: str, unit: str, thesis: dict[str, int] | None = None
            ) -> Judgement:
    """UHS (Stirling, selection: the faithful configuration) consistent up to a larger
    value than HybridSLAM and FastSLAM 1.0: *holds* when its interval lies above both
    others', *does not hold* when one of them lies above UHS's, a tie or an overlap
    *inconclusive*; every variant's interval reported."""
    got = {name: consistent_up_to(rows, f, v, key) for (f, v), name in VARIANT_NAMES.items()}
    faithful = got[VARIANT_NAMES["uhs", (SELECT,)]]
    rivals = [got["hybrid"], got["fastslam1"]]
    if faithful[0] > max(hi for _, hi, _ in rivals):
        verdict, detail = Verdict.HOLDS, ""
    elif faithful[1] < max(lo for lo, _, _ in rivals):
        verdict, detail = Verdict.DOES_NOT_HOLD, ""
    else:
        tie = all(lo == hi for lo, hi, _ in (faithful, *rivals))
        verdict, detail = Verdict.INCONCLUSIVE, "tied" if tie else "the intervals overlap"
    txt = ", ".join(f"{name} {_interval(lo, hi)}" + (f" ({why})" if why else "")
                    for name, (lo, hi, why) in got.items())
    ref = ", ".join(f"{100 * r['nees_in_band']:.0f} %" for r in _isam2_shares(rows))
    text = (f"consistent (NEES within 10 % of iSAM2's) at every {key} up to [{unit}]: {txt}; "
            f"iSAM2 in its own band: {ref or '—'} at {values_in(rows, key)}")
    if thesis:
        text += "; thesis: " + ", ".join(f"{f} {a}" for f, a in thesis.items())
    return Judgement(text, verdict, detail)


def _isam2_shares(rows: Rows) -> list[dict]:
    seen, out = set(), []
    for r in rows:
        if r.get("filter") == "isam2" and r.get("nees_in_band") is not None \
                and r["label"] not in seen:
            seen.add(r["label"])
            out.append(r)
    return sorted(out, key=lambda r: float(r["label"].split("/")[1]))


def judge_area(rows: Rows) -> Judgement:
    """Thesis §5.2.2 / Fig. 5.21: UHS stays consistent up to a larger area than HS and
    FastSLAM (second edition: :func:`_larger`; the thesis' thresholds beside)."""
    return _larger(rows, "area", "m²", THESIS_AREA)


def judge_area_rmse(rows: Rows) -> Judgement:
    return join([(f"{a} m²", compare(rows, config("uhs", a, (SELECT,)), config("fastslam1", a)))
                 for a in values_in(rows, "area")])


def judge_side(rows: Rows) -> Judgement:
    return _larger(rows, "side", "m")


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


#: what both claims of consistency read: every variant and iSAM2 at every value
NEEDS = (*dict.fromkeys(Config(f) for f, _, _ in VARIANTS), Config("isam2"))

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
