"""The verdict rule, second edition (#47): tests that cannot fail a filter for being better
than the thesis' figure, consistency against a reference that passes its own band, and
seeds needed at 80 % power.

Additions to :mod:`uhs_lab.experiments.verdicts` (same :class:`Judgement`/:class:`Verdict`
types), each tested on synthetic tables that make it hold, fail and stay inconclusive
(``tests/uhs_lab/test_rule2.py``). The study's claims switch to them in its second
edition; until then the report's verdicts are the first edition's.

- :func:`at_most` / :func:`at_least` — "within X", "reaches X", "about X" where the thesis
  states a bound: one-sided, so a mean well below an upper bound *holds*.
- :func:`not_comparable` — an absolute figure whose set-up (noise) the thesis does not
  state: no verdict on the figure; the filter reported relative to a reference filter.
- :func:`nees_ratio` — consistency as the paired per-seed ratio of mean NEES to a
  reference, judged only where the reference passes its own band.
- :func:`band_pass_rate` — how often a *consistent* filter passes the first edition's band
  rule when the per-step NEES are autocorrelated (the rule's calibration).
- :func:`seeds_for_power` — seeds at which an effect of the measured size is detected
  with 80 % power (the first edition's figure is the ≈ 50 %-power one).
- :func:`claim` — a claim's verdict from its decisive parts only, named; comparators
  outside the thesis reported beside it. :func:`knee_below_or_tie` — a tie is
  *inconclusive*.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.stats import chi2, norm
from scipy.stats import t as student_t

from uhs_lab.experiments.verdicts import (
    CONSISTENT_SHARE,
    Judgement,
    Label,
    Rows,
    Verdict,
    combine,
    label_of,
    not_run,
    paired,
)

#: the power the seeds-needed figures aim at
POWER = 0.80
#: a not-comparable figure's detail: the measured error below / above the thesis' figure
BETTER_THAN_FIGURE = "measured below the thesis' figure"
WORSE_THAN_FIGURE = "measured above the thesis' figure"
#: a not-comparable consistency judgement's detail: the reference fails its own band
REFERENCE_FAILS = "the reference does not pass its own band"


#: the rule in words, as the report prints it
VERDICT_RULE = (
    "**Verdict rule, second edition** (#47; every thesis claim). \"A beats B\": the paired "
    "per-seed difference (the same seed drives the same world) with its 95 % t interval "
    "— *holds* when it excludes zero in the claimed direction, *does not hold* when it "
    "excludes zero the other way, else *inconclusive* with the seeds at which an effect "
    "of the measured size is detected with 80 % power. \"A matches B\": two one-sided "
    "tests (90 % interval) within the claim's margin. \"Within X\", \"reaches X\" and "
    "\"about X\" where the thesis' X is a bound: one-sided (95 %), so a filter better than "
    "the figure *holds*. An absolute figure under a set-up the thesis does not state "
    "(its noise) is *not comparable*: reported relative to EKF-SLAM on the same seeds, no "
    "verdict. \"Consistent\": the paired per-seed ratio of mean pose NEES to the iSAM2 "
    "smoother's within ±10 % (two one-sided tests), judged only where the smoother "
    "passes its own band (in band on >= 90 % of the scans; else *not comparable*), the "
    "band shares beside it. A claim's verdict comes from its decisive parts — what the "
    "thesis states — and names the part that decided it; comparators outside the "
    "thesis (FastSLAM 2.0 where the thesis' FastSLAM is 1.0), the principled variants "
    "(UHS with map joining, the scaled Merwe rule, no small-sample factor) and the "
    "first edition's band rule are reported beside it and never decide it. A tie is "
    "*inconclusive*. UHS as the thesis writes it: Stirling's sigma points (the "
    "central-difference rule), and in the loop-closure claims (§5.2-5.4.2.2) the "
    "thesis' selection rule. A configuration with failed runs or non-finite values is "
    "*not run*; no verdict comes from a point estimate, and a smoke test (`--scale "
    "small`) gives none. The real-data claims (the project's own) keep their one-sided "
    "factor tests.")


def seeds_for_power(sd: float, gap: float, *, alpha: float = 0.05, power: float = POWER,
                    sides: int = 2) -> float:
    """Seeds (paired differences or one-sample values with spread ``sd``) at which a true
    effect ``gap`` is significant at level ``alpha`` with probability ``power``:
    ``((z_{1-alpha/sides} + z_power) sd / gap)^2``, rounded up (``inf`` for no gap)."""
    if not (0 < alpha < 1 and 0 < power < 1) or sides not in (1, 2):
        raise ValueError(f"need 0 < alpha, power < 1 and sides 1 or 2, got {alpha!r}, "
                         f"{power!r}, {sides!r}")
    if gap == 0 or not math.isfinite(gap):
        return math.inf
    z = float(norm.ppf(1 - alpha / sides) + norm.ppf(power))
    return float(math.ceil((z * sd / abs(gap)) ** 2))


def _values(rows: Rows, label: Label, key: str) -> np.ndarray:
    lab = label_of(label)
    return np.array([r[key] for r in rows if r.get("label") == lab and r.get("status") == "ok"],
                    dtype=float)


def _log_ratios(rows: Rows, a: str, b: str, key: str) -> np.ndarray:
    """``log(a / b)`` per seed, over the seeds both ran with positive values."""
    def by_seed(lab):
        return {r["seed"]: float(r[key]) for r in rows if r.get("label") == lab
                and r.get("status") == "ok" and r.get(key) is not None}
    va, vb = by_seed(a), by_seed(b)
    seeds = sorted(s for s in set(va) & set(vb) if va[s] > 0 and vb[s] > 0)
    return np.array([math.log(va[s] / vb[s]) for s in seeds])


def _one_sided(v: np.ndarray, limit: float, upper: bool) -> tuple[Verdict, str, float, float]:
    """The one-sided test of "mean <= limit" (``upper``) or ">= limit": *holds* when the
    one-sided 95 % confidence bound is on the claimed side, *does not hold* when the
    mean is significantly (one-sided 95 %) on the other side, else *inconclusive* with
    the seeds 80 % power needs. Returns the verdict, detail, mean and half-width."""
    n = v.size
    m, sd = float(v.mean()), float(v.std(ddof=1))
    half = float(student_t.ppf(0.95, n - 1)) * sd / math.sqrt(n)
    sign = 1.0 if upper else -1.0
    if sign * (m + sign * half - limit) <= 0:
        return Verdict.HOLDS, "", m, half
    if sign * (m - sign * half - limit) > 0:
        return Verdict.DOES_NOT_HOLD, "", m, half
    need = seeds_for_power(sd, m - limit, sides=1)
    detail = (f"{need:.0f} seeds would be needed at {100 * POWER:.0f} % power"
              if math.isfinite(need) and need > n else "at the limit")
    return Verdict.INCONCLUSIVE, detail, m, half


def _bound(rows: Rows, label: Label, limit: float, key: str, unit: str, upper: bool,
           claim: str) -> Judgement:
    if missing := not_run(rows, (label,), key):
        return missing
    v = _values(rows, label, key)
    lab = label_of(label)
    if v.size < 2:
        return Judgement(f"{lab}: {v.size} seeds", Verdict.INCONCLUSIVE, "too few seeds")
    verdict, detail, m, half = _one_sided(v, limit, upper)
    side = "upper" if upper else "lower"
    text = (f"{lab}: {key} {m:.3f} {unit} ({v.size} seeds, one-sided 95 % {side} bound "
            f"{m + half if upper else m - half:.3f}) vs {claim} {limit:g} {unit}")
    return Judgement(text, verdict, detail)


def at_most(rows: Rows, label: Label, limit: float, key: str = "position_rmse",
            unit: str = "m", claim: str = "at most") -> Judgement:
    """"``label``'s mean ``key`` is within ``limit``" (or "about X" where the thesis' X is
    an upper bound: pass ``limit = X (1 + margin)``): one-sided, so a filter better than
    the figure *holds*. Failed runs: *not run*."""
    return _bound(rows, label, limit, key, unit, True, claim)


def at_least(rows: Rows, label: Label, limit: float, key: str, unit: str = "",
             claim: str = "at least") -> Judgement:
    """"``label``'s mean ``key`` reaches ``limit``": one-sided from below."""
    return _bound(rows, label, limit, key, unit, False, claim)


def not_comparable(rows: Rows, label: Label, reference: Label, figure: float,
                   key: str = "position_rmse", why: str = "the thesis does not state its noise"
                   ) -> Judgement:
    """An absolute figure of the thesis (``figure``) measured under a set-up it does not
    state: *not comparable* — no verdict on the figure — with ``label`` reported against
    ``reference`` run on the same seeds (the paired ratio of means and its 95 % interval
    from the per-seed differences)."""
    if missing := not_run(rows, (label, reference), key):
        return missing
    lab, ref = label_of(label), label_of(reference)
    a, b = _values(rows, lab, key), _values(rows, ref, key)
    d = paired(rows, lab, ref, key)
    ratio = float(a.mean() / b.mean())
    text = (f"{lab} {a.mean():.3f} vs the thesis' {figure:g} ({why}); relative to {ref}: "
            f"{ratio:.2f}x")
    if d.size >= 2:
        half = float(student_t.ppf(0.975, d.size - 1)) * float(d.std(ddof=1)) / math.sqrt(d.size)
        text += f" (paired difference {d.mean():+.3f} ± {half:.3f})"
    side = BETTER_THAN_FIGURE if a.mean() < figure else WORSE_THAN_FIGURE
    return Judgement(text, Verdict.NOT_COMPARABLE, side)


def nees_ratio(rows: Rows, label: Label, reference: Label, margin: float = 0.10,
               key: str = "mean_nees", share_key: str = "nees_in_band") -> Judgement:
    """"``label`` is consistent" judged against ``reference`` (e.g. iSAM2): the paired
    per-seed log ratio of mean NEES, by two one-sided tests of ``|log ratio| <
    log(1 + margin)`` — *holds* when the 90 % interval lies inside, *does not hold* when
    the 95 % interval lies outside, else *inconclusive* (seeds at 80 % power). Only where
    the reference passes its own band (its ``share_key`` at least
    :data:`~uhs_lab.experiments.verdicts.CONSISTENT_SHARE`): otherwise *not comparable*.
    Both band shares are reported beside the ratio."""
    if missing := not_run(rows, (label, reference), key):
        return missing
    lab, ref = label_of(label), label_of(reference)
    shares = {x: next((r.get(share_key) for r in rows if r.get("label") == x), None)
              for x in (lab, ref)}
    fmt = {x: "—" if s is None else f"{100 * s:.1f} %" for x, s in shares.items()}
    d = _log_ratios(rows, lab, ref, key)
    if d.size < 2:
        return Judgement(f"{lab} / {ref}: {d.size} paired seeds", Verdict.INCONCLUSIVE,
                         "too few paired seeds")
    n, m, sd = d.size, float(d.mean()), float(d.std(ddof=1))
    half90 = float(student_t.ppf(0.95, n - 1)) * sd / math.sqrt(n)
    half95 = float(student_t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    text = (f"{lab} / {ref} mean NEES {math.exp(m):.3f}x (90 % [{math.exp(m - half90):.3f}, "
            f"{math.exp(m + half90):.3f}], {n} seeds, margin {100 * margin:.0f} %); "
            f"in band: {lab} {fmt[lab]}, {ref} {fmt[ref]}")
    if shares[ref] is None or shares[ref] < CONSISTENT_SHARE:
        return Judgement(text, Verdict.NOT_COMPARABLE, f"{REFERENCE_FAILS} ({ref})")
    band = math.log1p(margin)
    if abs(m) + half90 < band:
        return Judgement(text, Verdict.HOLDS)
    if abs(m) - half95 > band:
        return Judgement(text, Verdict.DOES_NOT_HOLD)
    need = seeds_for_power(sd, band - abs(m), alpha=0.10, sides=2) if abs(m) < band \
        else math.inf
    return Judgement(text, Verdict.INCONCLUSIVE,
                     f"{need:.0f} seeds would be needed at {100 * POWER:.0f} % power"
                     if math.isfinite(need) else "the measured ratio is at the margin")


def claim(decisive: Sequence[tuple[str, Judgement]],
          beside: Sequence[tuple[str, Judgement]] = ()) -> Judgement:
    """A claim made of parts, second edition: the verdict is :func:`combine`'d over the
    ``decisive`` parts only (the ones the thesis states), each named in the text; parts
    ``beside`` it (comparators outside the thesis, e.g. FastSLAM 2.0 where the thesis
    compares UHS with EKF) are reported after it and never decide it. The detail names
    the part that decided a verdict other than *holds*."""
    if not decisive:
        raise ValueError("a claim needs at least one decisive part")
    verdict = combine(j for _, j in decisive)
    texts = [f"{name}: {j.measured} ({j.text})" for name, j in decisive]
    if beside:
        texts.append("beside the claim — " + "; ".join(
            f"{name}: {j.measured} ({j.text})" for name, j in beside))
    deciding = next((name for name, j in decisive if j.verdict is verdict.verdict),
                    None) if verdict.verdict is not Verdict.HOLDS else None
    detail = verdict.detail
    if deciding is not None:
        detail = f"decided by {deciding}" + (f"; {detail}" if detail else "")
    return Judgement("; ".join(texts), verdict.verdict, detail)


def knee_below_or_tie(judgement: Judgement, knee_a: float, knee_b: float) -> Judgement:
    """The second edition's tie rule for :func:`~uhs_lab.experiments.verdicts.knee_below`:
    equal knees (the first edition's *does not hold* "at zero throughout") are
    *inconclusive* — a tie is no evidence against the claim."""
    if judgement.verdict is Verdict.DOES_NOT_HOLD and knee_a == knee_b:
        return Judgement(judgement.measured, Verdict.INCONCLUSIVE, "the knees are tied")
    return judgement


def band_pass_rate(n_runs: int, steps: int, rho: float, *, dof: int = 3,
                   share: float = CONSISTENT_SHARE, trials: int = 200,
                   rng: np.random.Generator | None = None) -> tuple[float, float]:
    """The band rule's calibration: a perfectly consistent filter's errors (``dof``-dim
    standard normal per step, AR(1) over steps with correlation ``rho`` in [0, 1)), the
    NEES of each of ``n_runs`` runs averaged per step, and the share of steps inside the
    two-sided 95 % ``n_runs``-run chi-square band. Returns ``(pass rate, mean share)``
    over ``trials``: how often the rule "in band on at least ``share`` of the steps"
    passes such a filter (1.0 would be a calibrated rule; independent steps give a mean
    share of 0.95)."""
    if not (0 <= rho < 1):
        raise ValueError(f"rho must be in [0, 1), got {rho!r}")
    if min(n_runs, steps, trials, dof) < 1:
        raise ValueError("n_runs, steps, trials and dof must be >= 1")
    rng = np.random.default_rng(0) if rng is None else rng
    lo = chi2.ppf(0.025, n_runs * dof) / n_runs
    hi = chi2.ppf(0.975, n_runs * dof) / n_runs
    innov = math.sqrt(1.0 - rho * rho)
    e = rng.standard_normal((trials, n_runs, dof))
    inside = np.zeros(trials)
    for _ in range(steps):  # every trial at once; the steps are a recursion
        avg = np.einsum("trd,trd->t", e, e) / n_runs
        inside += (lo <= avg) & (avg <= hi)
        e = rho * e + innov * rng.standard_normal((trials, n_runs, dof))
    shares = inside / steps
    return float(np.mean(shares >= share)), float(shares.mean())


__all__ = ["BETTER_THAN_FIGURE", "POWER", "REFERENCE_FAILS", "VERDICT_RULE",
           "WORSE_THAN_FIGURE", "at_least", "at_most", "band_pass_rate", "claim",
           "knee_below_or_tie", "nees_ratio", "not_comparable", "seeds_for_power"]
