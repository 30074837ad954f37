"""The verdict rule: how a claim is judged from the tidy results table.

Every judgement is a :class:`Judgement` — the measured text and a :class:`Verdict` — made by
one of the tests below from per-seed values; none comes from a point estimate. The rule
in words is :data:`VERDICT_RULE` (printed by the report). The functions take the table's
rows (dicts) and configurations by label (a string, or anything with a ``label``, such as
:class:`~uhs_lab.experiments.labels.Config`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

import numpy as np
from scipy.stats import norm
from scipy.stats import t as student_t

from uhs_gym.metrics import monte_carlo_summary

Rows = list[dict]


class Labelled(Protocol):
    @property
    def label(self) -> str: ...


Label = str | Labelled


class Verdict(str, Enum):
    """What a claim's test says; the value is the report's text."""

    HOLDS = "holds"
    DOES_NOT_HOLD = "does not hold"
    INCONCLUSIVE = "inconclusive"
    NOT_RUN = "not run"
    #: the rule's second edition: a figure whose set-up the thesis does not state, or a
    #: consistency reference that fails its own band (:mod:`uhs_lab.experiments.rule2`)
    NOT_COMPARABLE = "not comparable"


@dataclass(frozen=True)
class Judgement:
    """A claim's judgement: ``measured`` (the numbers) and ``verdict``; ``detail`` says
    more where the verdict needs it (an inconclusive test's seeds needed, an interim
    report's runs missing)."""

    measured: str
    verdict: Verdict
    detail: str = ""

    @property
    def text(self) -> str:
        """The verdict as the report shows it: ``inconclusive (62 seeds would be needed)``."""
        return self.verdict.value + (f" ({self.detail})" if self.detail else "")

    def combined(self, parts: Iterable[Judgement]) -> Judgement:
        """This measured text with the verdict of :func:`combine` over ``parts``."""
        c = combine(parts)
        return Judgement(self.measured, c.verdict, c.detail)


def verdict_of(ok: bool) -> Verdict:
    return Verdict.HOLDS if ok else Verdict.DOES_NOT_HOLD


def label_of(x: Label) -> str:
    return x if isinstance(x, str) else x.label


def combine(parts: Iterable[Judgement]) -> Judgement:
    """All of several verdicts (an empty ``measured``): *not run* when any is, *holds*
    when every one holds, *does not hold* when any does not, else the first
    *inconclusive* (with its detail), else *not comparable*."""
    parts = list(parts)
    verdicts = [p.verdict for p in parts]
    if Verdict.NOT_RUN in verdicts:
        return Judgement("", Verdict.NOT_RUN)
    if verdicts and all(v is Verdict.HOLDS for v in verdicts):
        return Judgement("", Verdict.HOLDS)
    if Verdict.DOES_NOT_HOLD in verdicts:
        return Judgement("", Verdict.DOES_NOT_HOLD)
    first = next((p for p in parts if p.verdict is Verdict.INCONCLUSIVE), None)
    if first is None and Verdict.NOT_COMPARABLE in verdicts:
        nc = next(p for p in parts if p.verdict is Verdict.NOT_COMPARABLE)
        return Judgement("", Verdict.NOT_COMPARABLE, nc.detail)
    return Judgement("", Verdict.INCONCLUSIVE, first.detail if first else "")


def join(parts: Sequence[tuple[str, Judgement]]) -> Judgement:
    """Several named judgements as one: the texts ``name: measured (verdict)`` joined by
    semicolons, and the verdicts :func:`combine`'d."""
    texts = [f"{name}{': ' if name else ''}{j.measured} ({j.text})" for name, j in parts]
    return Judgement("; ".join(texts), Verdict.NOT_RUN).combined(j for _, j in parts)


def _ok_values(rows: Rows, label: Label, key: str) -> np.ndarray:
    lab = label_of(label)
    return np.array([r[key] for r in rows if r.get("label") == lab and r.get("status") == "ok"
                     and r.get(key) is not None], dtype=float)


def mean_of(rows: Rows, label: Label, key: str = "position_rmse") -> float:
    """Mean of ``key`` over ``label``'s usable runs (NaN without any)."""
    return monte_carlo_summary(_ok_values(rows, label, key))[0]


def paired(rows: Rows, a: Label, b: Label, key: str) -> np.ndarray:
    """``a - b`` per seed, over the seeds both ran (the same seed drives the same world
    noise, so the difference is paired)."""
    def by_seed(label):
        lab = label_of(label)
        return {r["seed"]: r[key] for r in rows if r.get("label") == lab
                and r.get("status") == "ok" and r.get(key) is not None}

    va, vb = by_seed(a), by_seed(b)
    return np.array([va[k] - vb[k] for k in va if k in vb], dtype=float)


def paired_difference(rows: Rows, a: Label, b: Label,
                      key: str = "position_rmse") -> tuple[float, float]:
    """Mean and 95 % half-width of ``a - b`` over the seeds both labels ran."""
    return monte_carlo_summary(paired(rows, a, b, key))


def _diff_text(a: str, b: str, m: float, h: float) -> str:
    return f"{a} − {b} = {m:+.3f} ± {h:.3f}" if math.isfinite(h) else f"{a} − {b} = {m:+.3f}"


def is_less(rows: Rows, a: Label, b: Label, key: str = "position_rmse") -> tuple[str, bool, bool]:
    """Is ``a`` below ``b``? ``(text, significant, point estimate below)``: significant
    when the paired 95 % interval of ``a - b`` lies below zero."""
    m, h = paired_difference(rows, a, b, key)
    return (_diff_text(label_of(a), label_of(b), m, h), bool(math.isfinite(h) and m + h < 0),
            bool(m < 0))


def not_run(rows: Rows, labels: Iterable[Label], key: str) -> Judgement | None:
    """*not run*, saying why, when a label has no runs, failed runs or non-finite values
    of ``key``; ``None`` when every run is usable."""
    why = []
    for lab in map(label_of, labels):
        rr = [r for r in rows if r.get("label") == lab]
        bad = [r for r in rr if r.get("status") != "ok" or r.get(key) is None
               or not math.isfinite(float(r[key]))]
        if not rr:
            why.append(f"{lab}: no runs")
        elif bad:
            why.append(f"{lab}: {len(bad)} of {len(rr)} runs failed or gave no finite {key}")
    return Judgement("not run — " + "; ".join(why), Verdict.NOT_RUN) if why else None


#: the power at which the seeds-needed figures detect an effect of the measured size
#: (80 %: the second edition's; the first edition's figures were the ≈50 %-power ones)
SEEDS_POWER = 0.80


def _seeds_needed(n: int, sd: float, gap: float, z: float) -> float:
    """Seeds at which an effect (or margin) ``gap`` reaches significance at the level of
    ``z`` with :data:`SEEDS_POWER` power, with the spread ``sd``:
    ``((z + z_power) sd / gap)^2``, at least one more than ``n`` (``n`` was not enough)."""
    z_power = float(norm.ppf(SEEDS_POWER))
    return max(n + 1, math.ceil(((z + z_power) * sd / gap) ** 2)) if gap else math.inf


def compare(rows: Rows, a: Label, b: Label, key: str = "position_rmse") -> Judgement:
    """"``a`` is below ``b``" from the paired 95 % interval of ``a - b``: *holds* when it
    lies below zero, *does not hold* when it lies above zero, else *inconclusive* with the
    number of seeds at which an effect of the measured size would reach significance
    with 80 % power (``((1.96 + 0.84) sd / |mean|)^2``)."""
    if missing := not_run(rows, (a, b), key):
        return missing
    m, h = paired_difference(rows, a, b, key)
    text = _diff_text(label_of(a), label_of(b), m, h)
    if not math.isfinite(h):
        return Judgement(text, Verdict.INCONCLUSIVE, "too few paired seeds")
    if m + h < 0:
        return Judgement(text, Verdict.HOLDS)
    if m - h > 0:
        return Judgement(text, Verdict.DOES_NOT_HOLD)
    n = paired(rows, a, b, key).size  # the seeds both sides have
    sd = h * math.sqrt(n) / float(student_t.ppf(0.975, n - 1))  # the t interval's sd
    need = _seeds_needed(n, sd, abs(m), 1.96)
    return Judgement(text, Verdict.INCONCLUSIVE, f"{need} seeds would be needed at 80 % power"
                     if math.isfinite(need) else "no effect measured")


def tost(d: np.ndarray, band: float) -> tuple[Verdict, str, float]:
    """Two one-sided tests of "the mean of ``d`` (n >= 2 values) lies within ±band":
    *holds* when the 90 % t interval lies inside, *does not hold* when the 95 % interval
    lies entirely outside, else *inconclusive* (at the margin, or with the seeds an
    equivalence of the measured size would need). Returns the verdict, its detail and
    the 90 % half-width."""
    n = d.size
    m, sd = float(d.mean()), float(d.std(ddof=1))
    se = sd / math.sqrt(n)
    t90, t95 = float(student_t.ppf(0.95, n - 1)), float(student_t.ppf(0.975, n - 1))
    if abs(m) + t90 * se < band:
        return Verdict.HOLDS, "", t90 * se
    if abs(m) - t95 * se > band:
        return Verdict.DOES_NOT_HOLD, "", t90 * se
    if abs(m) >= band:
        return Verdict.INCONCLUSIVE, "the measured difference is at the margin", t90 * se
    need = _seeds_needed(n, sd, band - abs(m), 1.645)
    return Verdict.INCONCLUSIVE, f"{need} seeds would be needed at 80 % power", t90 * se


def equivalent(rows: Rows, a: Label, b: Label, margin: float = 0.10,
               key: str = "position_rmse") -> Judgement:
    """"``a`` matches ``b``" by two one-sided tests: *holds* when the paired 90 % interval
    of ``a - b`` lies inside ``±margin x mean(b)``, *does not hold* when the 95 % interval
    lies entirely outside it, else *inconclusive* with the seeds an equivalence of the
    measured size would need; failed runs: *not run*."""
    if missing := not_run(rows, (a, b), key):
        return missing
    la, lb = label_of(a), label_of(b)
    d = paired(rows, a, b, key)
    band = margin * float(np.mean([r[key] for r in rows if r.get("label") == lb]))
    if d.size < 2:
        return Judgement(f"{la} vs {lb}: {d.size} paired seeds", Verdict.INCONCLUSIVE,
                         "too few paired seeds")
    verdict, detail, half = tost(d, band)
    return Judgement(f"{la} − {lb} = {float(d.mean()):+.3f} m, 90 % interval ±{half:.3f}, "
                     f"equivalence margin ±{band:.3f} ({100 * margin:.0f} % of {lb})",
                     verdict, detail)


#: "approximately X" in a thesis claim: the measured mean within this share of X
APPROX = 0.25


def matches_value(rows: Rows, label: Label, value: float, key: str = "position_rmse",
                  margin: float = APPROX, unit: str = "m") -> Judgement:
    """"``label``'s mean ``key`` is about ``value``" (a figure the thesis quotes) by two
    one-sided tests: *holds* when the 90 % interval of the mean over seeds lies inside
    ``value (1 ± margin)``, *does not hold* when the 95 % interval lies entirely outside
    it, else *inconclusive* (with the seeds an equivalence of the measured size would
    need); failed runs: *not run*."""
    if missing := not_run(rows, (label,), key):
        return missing
    lab = label_of(label)
    v = np.array([r[key] for r in rows if r.get("label") == lab], dtype=float)
    band = margin * abs(value)
    text = (f"{lab}: {key} {v.mean():.3f} {unit} vs the thesis' ≈{value:g} {unit} "
            f"(margin ±{band:.3g} {unit}, {100 * margin:.0f} %)")
    if v.size < 2:
        return Judgement(text, Verdict.INCONCLUSIVE, "too few seeds")
    verdict, detail, half = tost(v - value, band)
    return Judgement(text + f", 90 % interval ±{half:.3f}", verdict, detail)


def within_factor(rows: Rows, subjects: Sequence[Label], references: Sequence[Label],
                  factor: float) -> Judgement:
    """Each of ``subjects`` has a mean RMSE at most ``factor`` times the best of
    ``references`` (deterministic filters: one run each). Per subject, over its seeds:
    *holds* when the 95 % interval's upper end is within, *does not hold* when its lower
    end is above, else *inconclusive* with the seeds the measured spread would need."""
    if missing := not_run(rows, (*subjects, *references), "position_rmse"):
        return missing
    best = min(map(label_of, references), key=lambda g: mean_of(rows, g))
    limit = factor * mean_of(rows, best)
    texts, parts = [], []
    for s in map(label_of, subjects):
        v = _ok_values(rows, s, "position_rmse")
        m, hw = monte_carlo_summary(v)
        if not math.isfinite(hw):
            j = Judgement("", Verdict.INCONCLUSIVE, "too few seeds")
        elif m + hw <= limit:
            j = Judgement("", Verdict.HOLDS)
        elif m - hw > limit:
            j = Judgement("", Verdict.DOES_NOT_HOLD)
        else:
            sd = hw * math.sqrt(v.size) / float(student_t.ppf(0.975, v.size - 1))
            need = _seeds_needed(v.size, sd, abs(limit - m), 1.96)
            j = Judgement("", Verdict.INCONCLUSIVE, f"{need} seeds would be needed at 80 % power"
                          if math.isfinite(need) else "at the limit")
        parts.append(j)
        texts.append(f"{s} {m:.3f} ± {hw:.3f} m ({v.size} seeds): {j.text}")
    return Judgement(f"{'; '.join(texts)}; limit {factor:g} x {best} "
                     f"{mean_of(rows, best):.3f} m = {limit:.3f} m",
                     Verdict.NOT_RUN).combined(parts)


def below_dead_reckoning(rows: Rows, label: Label, name: str, factor: float,
                         limit: float = math.inf) -> Judgement:
    """``label``'s RMSE against the reference is below ``limit`` and below ``factor``
    times dead reckoning's."""
    e = mean_of(rows, label)
    dr = mean_of(rows, label, "dead_reckoning_rmse")
    return Judgement(f"{name} {e:.3f} m RMSE against the reference, dead reckoning {dr:.3f} m",
                     verdict_of(e < limit and e < factor * dr))


#: "consistent": the runs' average pose NEES inside its two-sided 95 % N-run chi-square
#: band on at least this share of the steps (the report's "NEES in band")
CONSISTENT_SHARE = 0.9


def consistent(rows: Rows, label: Label) -> Judgement:
    """"``label`` is consistent": *holds* when the Monte Carlo average pose NEES lies
    inside its two-sided 95 % chi-square band (3 dof, N runs) on at least
    :data:`CONSISTENT_SHARE` of the steps — the share the report computes from the traces
    (``nees_in_band``; infinite NEES steps are outside) — else *does not hold*; *not run*
    without usable runs or traces."""
    if missing := not_run(rows, (label,), "mean_nees"):
        return missing
    lab = label_of(label)
    share = next((r.get("nees_in_band") for r in rows if r.get("label") == lab), None)
    runs = sum(1 for r in rows if r.get("label") == lab)
    if share is None:
        return Judgement(f"{lab}: no NEES traces", Verdict.NOT_RUN)
    return Judgement(f"{lab}: average NEES in its {runs}-run band on {100 * share:.1f} % of "
                     f"steps (mean NEES {mean_of(rows, lab, 'mean_nees'):.2f})",
                     verdict_of(share >= CONSISTENT_SHARE))


def _by_seed(rows: Rows, labels: dict[int, Label], key: str = "position_rmse"
             ) -> dict[int, dict]:
    """``{particles: {seed: value}}`` of the usable runs (built once per judgement, not
    per bootstrap sample)."""
    return {n: {r["seed"]: float(r[key]) for r in rows if r.get("label") == label_of(labels[n])
                and r.get("status") == "ok"} for n in sorted(labels)}


def _knee(by: dict[int, dict], within: float, seeds=None) -> float:
    ns = list(by)
    use = list(by[ns[-1]]) if seeds is None else list(seeds)
    means = [float(np.mean([by[n][s] for s in use if s in by[n]] or [math.nan])) for n in ns]
    ref = means[-1]
    k = ns[-1]
    for n, m in zip(reversed(ns), reversed(means), strict=True):
        if not m <= (1.0 + within) * ref:
            break
        k = n
    return float(k)


def knee(rows: Rows, labels: dict[int, Label], within: float = 0.10,
         key: str = "position_rmse", seeds=None) -> float:
    """The smallest particle count from which on every larger count's mean ``key`` is
    within ``within`` of the largest count's (``labels``: particles -> label; ``seeds``:
    the seeds to average, default all; repeated seeds count repeatedly)."""
    return _knee(_by_seed(rows, labels, key), within, seeds)


def knee_interval(rows: Rows, labels: dict[int, Label], within: float = 0.10,
                  boot: int = 2000) -> tuple[float, float, float]:
    """:func:`knee` and its 95 % bootstrap interval over seeds (resampled with
    replacement; the generator is seeded, so the interval is reproducible)."""
    names = {label_of(v) for v in labels.values()}
    seeds = sorted({r["seed"] for r in rows if r.get("label") in names})
    by = _by_seed(rows, labels)
    rng = np.random.default_rng(0)
    ks = [_knee(by, within, rng.choice(seeds, len(seeds))) for _ in range(boot)]
    lo, hi = np.percentile(ks, [2.5, 97.5])
    return _knee(by, within), float(lo), float(hi)


def knee_below(rows: Rows, a: dict[int, Label], b: dict[int, Label], within: float = 0.10,
               boot: int = 2000) -> Judgement:
    """"``a``'s knee lies below ``b``'s" from the paired bootstrap (the same resampled
    seeds for both) of ``log(knee_a / knee_b)``: *holds* when its 95 % interval lies below
    zero, *does not hold* when above zero or at zero throughout (equal knees), else
    *inconclusive*."""
    if missing := not_run(rows, [*a.values(), *b.values()], "position_rmse"):
        return missing
    names_a, names_b = {label_of(v) for v in a.values()}, {label_of(v) for v in b.values()}
    seeds = sorted({r["seed"] for r in rows if r.get("label") in names_a}
                   & {r["seed"] for r in rows if r.get("label") in names_b})
    if len(seeds) < 2:
        return Judgement("too few paired seeds", Verdict.INCONCLUSIVE, "too few paired seeds")
    by_a, by_b = _by_seed(rows, a), _by_seed(rows, b)
    rng = np.random.default_rng(0)
    d = []
    for _ in range(boot):
        s = rng.choice(seeds, len(seeds))
        d.append(math.log(_knee(by_a, within, s) / _knee(by_b, within, s)))
    lo, hi = np.percentile(d, [2.5, 97.5])
    text = (f"knee {_knee(by_a, within):g} vs {_knee(by_b, within):g} particles, log ratio "
            f"95 % interval [{lo:+.2f}, {hi:+.2f}]")
    if hi < 0:
        return Judgement(text, Verdict.HOLDS)
    if lo >= 0:
        return Judgement(text, Verdict.DOES_NOT_HOLD)
    return Judgement(text, Verdict.INCONCLUSIVE, "more seeds would be needed")


Judge = Callable[[Rows], Judgement]

#: the rule in words, as the report's preamble states it
VERDICT_RULE = (
    "**Verdict rule** (every thesis claim): a comparison \"A beats B\" is the paired "
    "per-seed difference (the same seed drives the same world noise) with its 95 % "
    "t interval — *holds* when it excludes zero in the claimed direction, *does not "
    "hold* when it excludes zero the other way, else *inconclusive* with the seeds "
    "that the observed spread says an effect of the measured size would need. \"A "
    "matches B\" is an equivalence test (two one-sided tests, 90 % interval) within "
    "the margin stated in the claim; \"about X\" (a figure the thesis quotes) is "
    "the same one-sample test within ±25 % of X. \"Consistent\" means the N-run "
    "average pose NEES lies inside its two-sided 95 % N-run chi-square band on at "
    "least 90 % of the steps (both bounds checked). A claim made of several "
    "comparisons holds when every one holds and does not hold when any does not; "
    "an interim report decides it as *does not hold* once a comparison whose "
    "configurations are complete does not hold, and names those it did not wait "
    "for. A configuration with failed "
    "runs or non-finite values is *not run*; no verdict comes from a point "
    "estimate, and a smoke test (`--scale small`) gives none.")

__all__ = ["APPROX", "CONSISTENT_SHARE", "VERDICT_RULE", "Judge", "Judgement", "Label", "Rows",
           "Verdict", "below_dead_reckoning", "combine", "compare", "consistent", "equivalent",
           "is_less", "join", "knee", "knee_below", "knee_interval", "label_of",
           "matches_value", "mean_of", "not_run", "paired", "paired_difference", "tost",
           "verdict_of", "within_factor"]
