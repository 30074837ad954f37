"""The thesis' Chapter 5 experiments as small declarative definitions.

Each :class:`Experiment` lists its runs (``specs(runs, scale)``) and the thesis claims it
tests; a claim is judged from the tidy results table and says its verdict with the
measured numbers. A comparison "A beats B" holds only when the paired 95 % interval of
the per-seed difference excludes zero. Claims judged by :func:`compare` say *holds*,
*does not hold* (the interval excludes zero the other way) or *inconclusive (n seeds
would be needed)*; "A matches B" and "about X" are two one-sided tests
(:func:`equivalent`, :func:`matches_value`); "consistent" is the N-run NEES band rule
(:func:`consistent`); failed runs give *not run*. No verdict comes from a point
estimate. ``scale="small"`` shortens horizons and
particle counts for the test suite; ``"full"`` is the CLI default.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import t as student_t

import filters
from uhs_gym.metrics import monte_carlo_summary
from uhs_lab.experiments.runner import RunSpec
from uhs_lab.experiments.sweep import label_matches

Rows = list[dict]

# The thesis' EKF/UKF-SLAM have no track management, and the committed report was made
# without it; on the ACFR car park its defaults (tuned on simulated clutter, detection
# probability 1) delete beacons that occlusion hides: EKF/JCBB 0.72 -> 0.95 m, 11 of 15
# beacons mapped. With unknown association the Gaussian filters run as the classic ones.
CLASSIC = {"track_management": False}


@dataclass(frozen=True)
class Claim:
    """A thesis claim and how to judge it: ``judge(rows) -> (measured, verdict)``;
    ``needs``: the label prefixes its judgement reads, whole parts between ``/``
    (:func:`~uhs_lab.experiments.sweep.label_matches`; empty: every label of the
    experiment) — an interim report judges it once those configurations are complete."""

    text: str
    judge: Callable[[Rows], tuple[str, str]]
    needs: tuple[str, ...] = ()
    #: the comparisons of a claim made of several (:func:`all_of`), each a claim with
    #: its own ``needs``; empty for a claim judged as one
    parts: tuple[Claim, ...] = ()

    def reads(self, labels: Iterable[str]) -> list[str]:
        """The ``labels`` this claim's judgement reads."""
        return [lab for lab in labels
                if not self.needs or any(label_matches(lab, p) for p in self.needs)]

    def waits_for(self, incomplete: Iterable[str]) -> list[str]:
        """The ``incomplete`` labels this claim's judgement reads."""
        return self.reads(incomplete)

    def complete_parts(self, incomplete: Iterable[str]) -> list[Claim]:
        """The ``parts`` that read none of the ``incomplete`` labels."""
        incomplete = list(incomplete)
        return [p for p in self.parts if not p.waits_for(incomplete)]

    def judge_early(self, rows: Rows, incomplete: Iterable[str]) -> tuple[str, str] | None:
        """The verdict of a claim made of ``parts`` while some of their configurations
        are ``incomplete``, where the complete ones already decide it: *does not hold*
        when a part whose configurations are all complete does not hold (no run of the
        others can make every part hold), its text naming what it did not wait for.
        ``None`` otherwise, and when a complete part is *not run* (failed runs)."""
        incomplete = list(incomplete)
        waiting = self.waits_for(incomplete)
        done = self.complete_parts(incomplete)
        if not waiting or not done:
            return None
        judged = [(p.text, p.judge(rows)) for p in done]
        verdicts = [v for _, (_, v) in judged]
        if "does not hold" not in verdicts or "not run" in verdicts:
            return None
        text, _ = _all_of(judged)
        pending = [p.text for p in self.parts if p not in done]
        return (f"{text}; decided without {', '.join(pending)} (waits for "
                f"{', '.join(waiting)}, which cannot make the claim hold)", "does not hold")

    def judged_parts(self, rows: Rows, incomplete: Iterable[str]) -> str:
        """The measured text of the parts whose configurations are complete (``part
        text: measured (verdict)``, joined by ``; ``), shown while the claim waits for
        the others; empty for a claim without parts or with none complete."""
        done = self.complete_parts(incomplete)
        if not done or len(done) == len(self.parts):
            return ""
        return _all_of([(p.text, p.judge(rows)) for p in done])[0]


def all_of(text: str, *parts: Claim) -> Claim:
    """A claim that holds when every one of ``parts`` holds and does not hold when any
    does not (:func:`combine`); its measured text is the parts' (``part text: measured
    (verdict)``). Each part names its ``needs``, so an interim report can decide the
    claim before the last configuration is complete (:meth:`Claim.judge_early`)."""
    if not parts or any(not p.needs for p in parts):
        raise ValueError(f"parts: {len(parts)} given, {sum(not p.needs for p in parts)} "
                         "without needs; all_of needs at least one part, each with needs")

    def judge(rows: Rows) -> tuple[str, str]:
        return _all_of([(p.text, p.judge(rows)) for p in parts])

    needs = tuple(dict.fromkeys(n for p in parts for n in p.needs))
    return Claim(text, judge, needs, parts)


@dataclass(frozen=True)
class Experiment:
    name: str
    section: str
    description: str
    specs: Callable[[int, str], list[RunSpec]]
    claims: tuple[Claim, ...] = field(default_factory=tuple)
    #: markdown printed under the experiment's heading in REPORT.md (set-up, diagnosis)
    notes: str = ""
    #: seeds per configuration by default: 30 where a run costs under a CPU-minute,
    #: else 10 (the verdict rule's minimum)
    runs: int = 10


def _mean(rows: Rows, label: str, key: str) -> float:
    vals = np.array([r[key] for r in rows if r.get("label") == label and r.get("status") == "ok"
                     and r.get(key) is not None], dtype=float)
    return monte_carlo_summary(vals)[0]


def _verdict(ok: bool) -> str:
    return "holds" if ok else "does not hold"


def paired_difference(rows: Rows, a: str, b: str,
                      key: str = "position_rmse") -> tuple[float, float]:
    """Mean and 95 % half-width of ``a - b`` over the seeds both labels ran (the same
    seed drives the same world noise, so the difference is paired)."""
    return monte_carlo_summary(_paired(rows, a, b, key))


def is_less(rows: Rows, a: str, b: str, key: str = "position_rmse") -> tuple[str, bool, bool]:
    """Is ``a`` below ``b``? ``(text, significant, point estimate below)``: significant
    when the paired 95 % interval of ``a - b`` lies below zero."""
    m, h = paired_difference(rows, a, b, key)
    return _diff_text(a, b, m, h), bool(math.isfinite(h) and m + h < 0), bool(m < 0)


def _diff_text(a: str, b: str, m: float, h: float) -> str:
    return f"{a} − {b} = {m:+.3f} ± {h:.3f}" if math.isfinite(h) else f"{a} − {b} = {m:+.3f}"


def _with_smoother(entries: list, label: str, **kw) -> list:
    """Append the iSAM2 smoother (known association) as the accuracy yardstick of a group
    of configurations, when gtsam is installed; ``kw`` as a RunSpec entry."""
    if "isam2" in filters.available():
        entries.append((label, dict(filter="isam2", **kw)))
    return entries


def _specs(name, runs, entries) -> list[RunSpec]:
    """``entries``: (label, kwargs for RunSpec) — one spec per entry and seed."""
    out = []
    for label, kw in entries:
        for seed in range(runs):
            out.append(RunSpec(experiment=name, label=label, seed=seed, **kw))
    return out


def _cheap_seeds(runs: int, scale: str) -> int:
    """Seeds of a configuration whose run costs under a CPU-minute: at least
    :data:`CHEAP_SEEDS` at full size (#13's rule), ``runs`` in a smoke test."""
    return runs if scale == "small" else max(runs, CHEAP_SEEDS)


def _steps(scale: str, full: int | None, small: int) -> int | None:
    return min(small, 200) if scale == "small" else full


def _particles(scale: str, n: int) -> int:
    return max(10, n // 20) if scale == "small" else n


# ------------------------------------------------------------------------------ 5.1.1

MIXTURE = {"kind": "mixture", "sigma": [0.3, math.radians(3.0)], "weight": 0.3,
           "exp_scale": [0.9, math.radians(9.0)]}
MIXTURE_R = {"kind": "mixture", "sigma": [0.1, math.radians(1.0)], "weight": 0.3,
             "exp_scale": [0.3, math.radians(3.0)]}


#: every filter of the thesis' comparison (FastSLAM 1.0 is the thesis' FastSLAM)
ALL_FILTERS = ("ekf", "ukf", "fastslam1", "fastslam2", "hybrid", "uhs")


def _gauss_specs(runs, scale):
    """Every filter in a Gaussian world, and in the mixture world twice: told the
    nominal Gaussian (the thesis' mis-specified EKF) and told the true noise models
    (``matched="true"``: true moments for the Gaussian filters, true densities for the
    particle filters) — the same information for every filter in each case."""
    entries = []
    n = _particles(scale, 100)
    steps = _steps(scale, None, 600)
    worlds = [("gaussian", {}, ("nominal",)),
              ("mixture", {"motion_noise": MIXTURE, "sensor_noise": MIXTURE_R},
               ("nominal", "true"))]
    for noise, env, models in worlds:
        for model in models:
            opts = {} if model == "nominal" else {"matched": "true"}
            kw = dict(scenario="loop", env_kwargs=env, max_steps=steps,
                      params={"noise": noise, "model": model})
            suffix = noise if noise == "gaussian" else f"{noise}/{model}"
            for f in ALL_FILTERS:
                entries.append((f"{f}/{suffix}", dict(
                    filter=f, filter_options=dict(opts),
                    n_particles=None if f in ("ekf", "ukf") else n, **kw)))
            if "isam2" in filters.available():
                entries.append((f"isam2/{suffix}", dict(filter="isam2",
                                                        filter_options=dict(opts), **kw)))
    return _specs("gaussian_vs_nongaussian", runs, entries)


def compare(rows: Rows, a: str, b: str, key: str = "position_rmse",
            claim: str = "less") -> tuple[str, str]:
    """Verdict on "``a`` is below ``b``" from the paired 95 % interval of ``a - b``:
    *holds* when it lies below zero, *does not hold* when it lies above zero, else
    *inconclusive* with the number of seeds at which an effect of the measured size
    would reach significance (``(1.96 sd / |mean|)^2``)."""
    missing = _not_run(rows, (a, b), key)
    if missing:
        return missing, "not run"
    m, h = paired_difference(rows, a, b, key)
    text = _diff_text(a, b, m, h)
    if not math.isfinite(h):
        return text, "inconclusive (too few paired seeds)"
    if m + h < 0:
        return text, "holds"
    if m - h > 0:
        return text, "does not hold"
    n = _paired(rows, a, b, key).size  # the seeds both sides have
    sd = h * math.sqrt(n) / float(student_t.ppf(0.975, n - 1))  # the t interval's sd
    # at least one more than we have: the t interval with n seeds was not enough
    need = max(n + 1, math.ceil((1.96 * sd / abs(m)) ** 2)) if m else math.inf
    return text, f"inconclusive ({need} seeds would be needed)" if math.isfinite(need) \
        else "inconclusive (no effect measured)"


def _not_run(rows: Rows, labels, key: str) -> str:
    """Why a verdict cannot be given: a label without runs, or with failed runs or
    non-finite values of ``key`` ('' when every run is usable)."""
    why = []
    for lab in labels:
        rr = [r for r in rows if r.get("label") == lab]
        bad = [r for r in rr if r.get("status") != "ok" or r.get(key) is None
               or not math.isfinite(float(r[key]))]
        if not rr:
            why.append(f"{lab}: no runs")
        elif bad:
            why.append(f"{lab}: {len(bad)} of {len(rr)} runs failed or gave no finite {key}")
    return "not run — " + "; ".join(why) if why else ""


def equivalent(rows: Rows, a: str, b: str, margin: float = 0.10,
               key: str = "position_rmse") -> tuple[str, str]:
    """Verdict on "``a`` matches ``b``" by two one-sided tests: *holds* when the paired
    90 % interval of ``a - b`` lies inside ``±margin x mean(b)``, *does not hold* when the
    95 % interval lies entirely outside it, else *inconclusive* with the seeds an
    equivalence of the measured size would need; failed runs: *not run*."""
    missing = _not_run(rows, (a, b), key)
    if missing:
        return missing, "not run"
    d = _paired(rows, a, b, key)
    ref = float(np.mean([r[key] for r in rows if r.get("label") == b]))
    band = margin * ref
    n = d.size
    if n < 2:
        return f"{a} vs {b}: {n} paired seeds", "inconclusive (too few paired seeds)"
    verdict, half = _tost(d, band)
    text = (f"{a} − {b} = {float(d.mean()):+.3f} m, 90 % interval ±{half:.3f}, equivalence "
            f"margin ±{band:.3f} ({100 * margin:.0f} % of {b})")
    return text, verdict


def _tost(d: np.ndarray, band: float) -> tuple[str, float]:
    """Two one-sided tests of "the mean of ``d`` (n >= 2 values) lies within ±band":
    *holds* when the 90 % t interval lies inside, *does not hold* when the 95 % interval
    lies entirely outside, else *inconclusive* (at the margin, or with the seeds an
    equivalence of the measured size would need). Returns the verdict and the 90 %
    half-width."""
    n = d.size
    m, sd = float(d.mean()), float(d.std(ddof=1))
    se = sd / math.sqrt(n)
    t90, t95 = float(student_t.ppf(0.95, n - 1)), float(student_t.ppf(0.975, n - 1))
    if abs(m) + t90 * se < band:
        return "holds", t90 * se
    if abs(m) - t95 * se > band:
        return "does not hold", t90 * se
    if abs(m) >= band:
        return "inconclusive (the measured difference is at the margin)", t90 * se
    need = max(n + 1, math.ceil((1.645 * sd / (band - abs(m))) ** 2))
    return f"inconclusive ({need} seeds would be needed)", t90 * se


#: "approximately X" in a thesis claim: the measured mean within this share of X
APPROX = 0.25


def matches_value(rows: Rows, label: str, value: float, key: str = "position_rmse",
                  margin: float = APPROX, unit: str = "m") -> tuple[str, str]:
    """Verdict on "``label``'s mean ``key`` is about ``value``" (a figure the thesis
    quotes) by two one-sided tests: *holds* when the 90 % interval of the mean over seeds
    lies inside ``value (1 ± margin)``, *does not hold* when the 95 % interval lies
    entirely outside it, else *inconclusive* (with the seeds an equivalence of the
    measured size would need); failed runs: *not run*."""
    missing = _not_run(rows, (label,), key)
    if missing:
        return missing, "not run"
    v = np.array([r[key] for r in rows if r.get("label") == label], dtype=float)
    band = margin * abs(value)
    text = (f"{label}: {key} {v.mean():.3f} {unit} vs the thesis' ≈{value:g} {unit} "
            f"(margin ±{band:.3g} {unit}, {100 * margin:.0f} %)")
    if v.size < 2:
        return text, "inconclusive (too few seeds)"
    verdict, half = _tost(v - value, band)
    return text + f", 90 % interval ±{half:.3f}", verdict


def knee(rows: Rows, labels: dict[int, str], within: float = 0.10,
         key: str = "position_rmse", seeds=None) -> float:
    """The smallest particle count from which on every larger count's mean ``key`` is
    within ``within`` of the largest count's (``labels``: particles -> label; ``seeds``:
    the seeds to average, default all; repeated seeds count repeatedly)."""
    return _knee(_by_seed(rows, labels, key), within, seeds)


def _by_seed(rows: Rows, labels: dict[int, str], key: str = "position_rmse"
             ) -> dict[int, dict]:
    """``{particles: {seed: value}}`` of the usable runs (built once per judgement, not
    per bootstrap sample)."""
    return {n: {r["seed"]: float(r[key]) for r in rows if r.get("label") == labels[n]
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


def knee_interval(rows: Rows, labels: dict[int, str], within: float = 0.10,
                  boot: int = 2000) -> tuple[float, float, float]:
    """:func:`knee` and its 95 % bootstrap interval over seeds (resampled with
    replacement; the generator is seeded, so the interval is reproducible)."""
    seeds = sorted({r["seed"] for r in rows if r.get("label") in labels.values()})
    by = _by_seed(rows, labels)
    rng = np.random.default_rng(0)
    ks = [_knee(by, within, rng.choice(seeds, len(seeds))) for _ in range(boot)]
    lo, hi = np.percentile(ks, [2.5, 97.5])
    return _knee(by, within), float(lo), float(hi)


def knee_below(rows: Rows, a: dict[int, str], b: dict[int, str], within: float = 0.10,
               boot: int = 2000) -> tuple[str, str]:
    """Verdict on "``a``'s knee lies below ``b``'s" from the paired bootstrap (the same
    resampled seeds for both) of ``log(knee_a / knee_b)``: *holds* when its 95 % interval
    lies below zero, *does not hold* when above zero or at zero throughout (equal knees),
    else *inconclusive*."""
    missing = _not_run(rows, list(a.values()) + list(b.values()), "position_rmse")
    if missing:
        return missing, "not run"
    seeds = sorted({r["seed"] for r in rows if r.get("label") in a.values()}
                   & {r["seed"] for r in rows if r.get("label") in b.values()})
    if len(seeds) < 2:
        return "too few paired seeds", "inconclusive (too few paired seeds)"
    by_a, by_b = _by_seed(rows, a), _by_seed(rows, b)
    rng = np.random.default_rng(0)
    d = []
    for _ in range(boot):
        s = rng.choice(seeds, len(seeds))
        d.append(math.log(_knee(by_a, within, s) / _knee(by_b, within, s)))
    lo, hi = np.percentile(d, [2.5, 97.5])
    ka, kb = _knee(by_a, within), _knee(by_b, within)
    text = (f"knee {ka:g} vs {kb:g} particles, log ratio 95 % interval "
            f"[{lo:+.2f}, {hi:+.2f}]")
    if hi < 0:
        return text, "holds"
    if lo >= 0:
        return text, "does not hold"
    return text, "inconclusive (more seeds would be needed)"


def _paired(rows: Rows, a: str, b: str, key: str) -> np.ndarray:
    def by_seed(label):
        return {r["seed"]: r[key] for r in rows if r.get("label") == label
                and r.get("status") == "ok" and r.get(key) is not None}

    va, vb = by_seed(a), by_seed(b)
    return np.array([va[k] - vb[k] for k in va if k in vb], dtype=float)


def combine(verdicts: list[str]) -> str:
    """All of several :func:`compare` verdicts: *holds* when every one holds, *does not
    hold* when any does not, else the first *inconclusive* (with its seeds needed)."""
    if any(v == "not run" for v in verdicts):
        return "not run"
    if verdicts and all(v == "holds" for v in verdicts):
        return "holds"
    if any(v == "does not hold" for v in verdicts):
        return "does not hold"
    return next((v for v in verdicts if v.startswith("inconclusive")), "inconclusive")


def _all_of(results: list[tuple[str, tuple[str, str]]]) -> tuple[str, str]:
    """Several verdicts as one claim's: ``(prefix, (measured, verdict))`` each, the texts
    joined (``prefix: measured (verdict)``) and the verdicts :func:`combine`'d."""
    texts = [f"{p}{': ' if p else ''}{t} ({v})" for p, (t, v) in results]
    return "; ".join(texts), combine([v for _, (_, v) in results])


def _judge_gauss_ekf(rows):
    text, verdict = compare(rows, "ekf/gaussian", "ekf/mixture/nominal")
    e = _mean(rows, "ekf/mixture/nominal", "position_rmse")
    g = _mean(rows, "ekf/gaussian", "position_rmse")
    return (f"EKF RMSE {g:.3f} m (Gaussian) vs {e:.3f} m (mixture, nominal model; thesis: "
            f"an offset of about 10 m); {text}", verdict)


def _judge_gauss_equal(model: str):
    def judge(rows):
        texts, verdicts = [], []
        for other in ("ekf", "ukf"):
            t, v = compare(rows, f"uhs/mixture/{model}", f"{other}/mixture/{model}")
            texts.append(f"{t} ({v})")
            verdicts.append(v)
        return "; ".join(texts), combine(verdicts)

    return judge
# ------------------------------------------------------------------------------ 5.1.2

def _nearby_specs(runs, scale):
    """The thesis' corridor (1,800 landmarks, ~4.5 km) under its non-Gaussian noise,
    every filter told the true noise models, the thesis' particle counts; the whole set
    twice: unknown association for every filter (ML for the particle filters, NN for the
    hybrids' fusion, NN for EKF-SLAM) and known ids for every filter."""
    # the route winds in lanes inside the thesis' box (Figs 5.4a, 5.5a): stated, so the
    # runs on the road that ran away in x (before 2026-12-18) are never read as these
    kw = dict(scenario="corridor", scenario_kwargs={"n_landmarks": 1800 if scale == "full"
                                                    else 200, "width": 500.0,
                                                    "lane_spacing": 20.0},
              env_kwargs={"motion_noise": MIXTURE, "sensor_noise": MIXTURE_R},
              max_steps=_steps(scale, None, 500))
    entries = []
    for assoc in ("unknown", "known"):
        env = dict(kw["env_kwargs"], **({"expose_ids": False} if assoc == "unknown" else {}))
        common = dict(kw, env_kwargs=env, params={"association": assoc})
        runs_ = [("fastslam1", 100), ("fastslam1", 1000), ("fastslam2", 100),
                 ("fastslam2", 1000), ("hybrid", 100), ("uhs", 100), ("ekf", None)]
        if assoc == "unknown":  # not run, for compute: deviation (6) of the notes
            runs_.remove(("fastslam2", 1000))
        for f, n in runs_:
            opts = {"matched": "true"}
            if assoc == "unknown":
                opts["association"] = {"ekf": "nn", "fastslam1": "ml", "fastslam2": "ml",
                                       "hybrid": "nn", "uhs": "nn"}[f]
                if f == "ekf":
                    opts.update(CLASSIC)
            label = f"{assoc}/{f}" + (f"/{n}" if n else "")
            entries.append((label, dict(filter=f, filter_options=opts,
                                        n_particles=_particles(scale, n) if n else None,
                                        **common)))
    # no iSAM2 yardstick: on the whole corridor it would cost CPU-hours a run (notes)
    return _specs("nearby_landmarks", runs, entries)


def _nearby_claim(text: str, assoc: str) -> Claim:
    """"Matches" is an equivalence within 10 % of FastSLAM(1000)'s RMSE (two one-sided
    tests), against the thesis' FastSLAM (1.0) and, with known ids, FastSLAM 2.0 (with
    unknown association it is not run: deviation (6) of the notes); "EKF fails" is EKF's
    RMSE above UHS's (paired). Each part decided on its own configurations."""
    uhs = f"{assoc}/uhs/100"
    against = (("1.0", "fastslam1"),) + ((("2.0", "fastslam2"),) if assoc == "known" else ())
    parts = [Claim(f"matches FastSLAM {v} (1000)",
                   lambda rows, b=f"{assoc}/{f}/1000": equivalent(rows, uhs, b, margin=0.10),
                   needs=(uhs, f"{assoc}/{f}/1000"))
             for v, f in against]
    parts.append(Claim("EKF-SLAM fails (above UHS)",
                       lambda rows: compare(rows, uhs, f"{assoc}/ekf"),
                       needs=(uhs, f"{assoc}/ekf")))
    return all_of(text, *parts)


# ------------------------------------------------------------------------------ 5.1.3

def _mismatch_specs(runs, scale):
    """The whole dense road (432 landmarks), each noise extreme; FastSLAM 1.0 (the
    motion-proposal FastSLAM the sample-impoverishment claim is about) with 200 and 5000
    particles, FastSLAM 2.0 beside it (200), HybridSLAM and UHS with 200."""
    entries = []
    for variant in ("zero_motion", "zero_sensor"):
        kw = dict(scenario="dense_road", scenario_kwargs={"noise": variant},
                  env_kwargs={"max_detections": 32}, max_steps=_steps(scale, None, 400),
                  params={"variant": variant})
        for f, n in (("fastslam1", 200), ("fastslam1", 5000), ("fastslam2", 200),
                     ("hybrid", 200), ("uhs", 200)):
            entries.append((f"{variant}/{f}/{n}", dict(filter=f, n_particles=_particles(scale, n),
                                                       **kw)))
    # the rule's seeds per configuration: a 200-particle run costs seconds, a
    # 5000-particle one minutes (``runs``)
    costly = [e for e in entries if e[0].endswith("/5000")]
    cheap = [e for e in entries if not e[0].endswith("/5000")]
    return (_specs("noise_mismatch", _cheap_seeds(runs, scale), cheap)
            + _specs("noise_mismatch", runs, costly))


#: what the two §5.1.3 judges read
MISMATCH_NEEDS = tuple(f"{v}/{f}/200" for v in ("zero_motion", "zero_sensor")
                       for f in ("uhs", "fastslam1", "fastslam2"))
MISMATCH_LARGE_NEEDS = tuple(f"{v}/{f}" for v in ("zero_motion", "zero_sensor")
                             for f in ("uhs/200", "fastslam1/5000"))


def _judge_mismatch(rows):
    """UHS(200) below FastSLAM 1.0(200) in both extremes (paired), FastSLAM 2.0 beside."""
    return _all_of([(v, compare(rows, f"{v}/uhs/200", f"{v}/{f}/200"))
                    for v in ("zero_motion", "zero_sensor") for f in ("fastslam1", "fastslam2")])


def _judge_mismatch_large(rows):
    """UHS(200) matches FastSLAM 1.0 with 5000 (within 10 %, two one-sided tests)."""
    return _all_of([(v, equivalent(rows, f"{v}/uhs/200", f"{v}/fastslam1/5000", margin=0.10))
                    for v in ("zero_motion", "zero_sensor")])


# ------------------------------------------------------------------------------ 5.1.4

#: particle counts of the sweep, log-spaced from 1 to 5000 (the thesis: 20 counts from 1
#: to 5000 in steps of about 100+; log spacing resolves the knees at 350-1000 as well)
SWEEP = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)
SWEEP_FILTERS = ("fastslam1", "fastslam2", "hybrid", "uhs")
#: what the knee claim reads: every filter's curve (its text gives each knee)
SWEEP_NEEDS = tuple(f"{f}/" for f in SWEEP_FILTERS)
#: the thesis' knees (§5.1.4, Fig. 5.13): where the RMSE starts growing as N falls
THESIS_KNEE = {"fastslam1": 1000, "hybrid": 700, "uhs": 350}
KNEE_WITHIN = 0.10


def _sweep_specs(runs, scale):
    """The thesis' road of §5.1.3 (432 landmarks) with the default motion and laser noise
    (the thesis does not state this run's noise), particle counts 1..5000."""
    ns = SWEEP if scale == "full" else (1, 10, 30)
    kw = dict(scenario="dense_road", scenario_kwargs={"noise": "default"},
              env_kwargs={"max_detections": 32}, max_steps=_steps(scale, None, 300))
    entries = []
    for f in SWEEP_FILTERS:
        for n in ns:
            entries.append((f"{f}/{n}", dict(filter=f, n_particles=n,
                                             params={"particles": n}, **kw)))
    # no iSAM2 yardstick: on the whole road it costs about a CPU-hour a run (notes)
    return _specs("particle_sweep", runs, entries)


def _sweep_labels(rows, f) -> dict[int, str]:
    return {int(r["n_particles"]): r["label"] for r in rows if r.get("filter") == f
            and r.get("n_particles")}


def _judge_sweep(rows):
    """UHS's knee below HybridSLAM's and FastSLAM 1.0's (paired bootstrap over seeds);
    each knee with its interval beside the thesis'."""
    knees = []
    for f in SWEEP_FILTERS:
        k, lo, hi = knee_interval(rows, _sweep_labels(rows, f), KNEE_WITHIN)
        thesis = THESIS_KNEE.get(f)
        knees.append(f"{f} {k:g} [{lo:g}, {hi:g}]" + (f" (thesis ≈{thesis})" if thesis else ""))
    parts, verdicts = [], []
    for other in ("hybrid", "fastslam1"):
        t, v = knee_below(rows, _sweep_labels(rows, "uhs"), _sweep_labels(rows, other),
                          KNEE_WITHIN)
        parts.append(f"UHS vs {other}: {t} ({v})")
        verdicts.append(v)
    return (f"knee (smallest N within {100 * KNEE_WITHIN:.0f} % of the N={max(SWEEP)} RMSE "
            f"from there on; 95 % bootstrap interval): " + ", ".join(knees) + "; "
            + "; ".join(parts), combine(verdicts))


def _judge_sweep_hs(rows):
    """HybridSLAM's knee below FastSLAM 1.0's (the thesis: ≈700 vs ≈1000)."""
    return knee_below(rows, _sweep_labels(rows, "hybrid"), _sweep_labels(rows, "fastslam1"),
                      KNEE_WITHIN)


# ------------------------------------------------------------------------------ 5.2

def _loop_specs(runs, scale):
    n = _particles(scale, 200)
    entries = [
        ("uhs/200", dict(scenario="loop", filter="uhs", n_particles=n,
                         max_steps=_steps(scale, None, 600))),
        # the small-sample factor was tuned after seeing NEES: reported off too
        ("uhs/200/nospread", dict(scenario="loop", filter="uhs", n_particles=n,
                                  filter_options={"spread_correction": False},
                                  max_steps=_steps(scale, None, 600))),
        ("ukf", dict(scenario="loop", filter="ukf", max_steps=_steps(scale, None, 600))),
    ]
    _with_smoother(entries, "isam2", scenario="loop", max_steps=_steps(scale, None, 600))
    return _specs("loop_closing", runs, entries)


#: "consistent": the runs' average pose NEES inside its two-sided 95 % N-run chi-square
#: band on at least this share of the steps (the report's "NEES in band")
CONSISTENT_SHARE = 0.9


def consistent(rows: Rows, label: str) -> tuple[str, str]:
    """Verdict on "``label`` is consistent": *holds* when the Monte Carlo average pose
    NEES lies inside its two-sided 95 % chi-square band (3 dof, N runs) on at least
    :data:`CONSISTENT_SHARE` of the steps — the share the report computes from the traces
    (``nees_in_band``; infinite NEES steps are outside) — else *does not hold*; *not run*
    without usable runs or traces."""
    missing = _not_run(rows, (label,), "mean_nees")
    if missing:
        return missing, "not run"
    share = next((r.get("nees_in_band") for r in rows if r.get("label") == label), None)
    runs = sum(1 for r in rows if r.get("label") == label)
    if share is None:
        return f"{label}: no NEES traces", "not run"
    return (f"{label}: average NEES in its {runs}-run band on {100 * share:.1f} % of steps "
            f"(mean NEES {_mean(rows, label, 'mean_nees'):.2f})",
            "holds" if share >= CONSISTENT_SHARE else "does not hold")


def _judge_loop(rows):
    text, verdict = consistent(rows, "uhs/200")
    off, _ = consistent(rows, "uhs/200/nospread")
    return f"{text}; without the small-sample factor: {off}", verdict


#: the thesis' loop-size field (§5.2.2): areas [m²]; the thesis' 100-500 m² are too small
#: for the car's 20-m turning circle (a deviation, named in the report)
AREAS = (600.0, 800.0, 1000.0, 1200.0, 1500.0, 2000.0)
#: the largest area each filter stays consistent up to, the thesis' Fig. 5.21
THESIS_AREA = {"fastslam1": 200, "hybrid": 500, "uhs": 1000}
LOOP_FILTERS = (("fastslam1", "", {}), ("fastslam2", "", {}), ("hybrid", "", {}),
                ("uhs", "", {}), ("hybrid", "/nospread", {"spread_correction": False}),
                ("uhs", "/nospread", {"spread_correction": False}))


def _size_sweep(name: str, runs, scale, scenario: str, key: str, values) -> list[RunSpec]:
    """Every :data:`LOOP_FILTERS` variant (100 particles) and iSAM2 at each ``key`` value
    of ``scenario`` (labels ``filter/value[/nospread]``)."""
    entries = []
    for f, suffix, opts in LOOP_FILTERS:
        for v in values:
            entries.append((f"{f}/{int(v)}{suffix}", dict(
                scenario=scenario, scenario_kwargs={key: v}, filter=f,
                filter_options=dict(opts), n_particles=_particles(scale, 100),
                max_steps=_steps(scale, None, 300), params={key: v})))
    for v in values:
        _with_smoother(entries, f"isam2/{int(v)}", scenario=scenario,
                       scenario_kwargs={key: v}, max_steps=_steps(scale, None, 300),
                       params={key: v})
    return _specs(name, runs, entries)


def _loop_size_specs(runs, scale):
    """The thesis' set-up: 100 particles, 1 landmark per m² at random in an ``area``
    field (:func:`uhs_gym.scenarios.loop_area`), one loop; FastSLAM 1.0 (the thesis'),
    FastSLAM 2.0, HybridSLAM and UHS (those two also without the small-sample factor)."""
    return _size_sweep("loop_size", runs, scale, "loop_area", "area",
                       AREAS if scale == "full" else AREAS[:2])


def _largest_consistent(rows, f: str, key: str = "area") -> int:
    """The largest swept value up to which ``f`` ("name" or "name/suffix") is consistent
    at every value (0: not even at the first)."""
    name, _, suffix = f.partition("/")
    values = sorted({int(r[key]) for r in rows if r.get(key)})
    largest = 0
    for v in values:
        if consistent(rows, f"{name}/{v}" + (f"/{suffix}" if suffix else ""))[1] != "holds":
            break
        largest = v
    return largest


def _judge_loop_size(rows):
    """Thesis §5.2.2 / Fig. 5.21: UHS stays consistent up to a larger area than HS and
    FastSLAM. *Consistent* at an area: :func:`consistent` (the N-run NEES band rule on
    >= 90 % of steps). *holds* when UHS's largest consistent area exceeds both others',
    *does not hold* otherwise (ties included: the claim is "larger"); the hybrids
    without the small-sample factor are reported beside."""
    largest = {f: _largest_consistent(rows, f) for f in (
        "fastslam1", "fastslam2", "hybrid", "uhs", "hybrid/nospread", "uhs/nospread")}
    areas = sorted({int(r["area"]) for r in rows if r.get("area")})
    txt = ", ".join(f"{f} {largest[f] or 'none'}" for f in largest)
    thesis = ", ".join(f"{f} {a}" for f, a in THESIS_AREA.items())
    ok = largest["uhs"] > max(largest["hybrid"], largest["fastslam1"])
    return (f"consistent at every area up to [m²]: {txt} (areas {areas}; thesis: {thesis})",
            "holds" if ok else "does not hold")


def _judge_loop_size_rmse(rows):
    areas = sorted({int(r["area"]) for r in rows if r.get("area")})
    parts, verdicts = [], []
    for a in areas:
        diff, verdict = compare(rows, f"uhs/{a}", f"fastslam1/{a}")
        parts.append(f"{a} m²: {diff} ({verdict})")
        verdicts.append(verdict)
    return "; ".join(parts), combine(verdicts)


def _loop_extension_specs(runs, scale):
    """The project's extension of §5.2.2: square loops of 60-200 m side at a fixed
    landmark density per metre of route (the set-up of earlier reports)."""
    return _size_sweep("loop_size_extension", runs, scale, "loop_size", "side",
                       (60.0, 100.0, 200.0) if scale == "full" else (60.0,))


def _judge_loop_extension(rows):
    largest = {f: _largest_consistent(rows, f, "side") for f in (
        "fastslam1", "fastslam2", "hybrid", "uhs", "hybrid/nospread", "uhs/nospread")}
    txt = ", ".join(f"{f} {largest[f] or 'none'}" for f in largest)
    ok = largest["uhs"] > max(largest["hybrid"], largest["fastslam1"])
    return f"consistent at every side up to [m]: {txt}", "holds" if ok else "does not hold"


# ------------------------------------------------------------------------------ 5.3

def _map_specs(runs, scale):
    """§5.3: the domestic map with 300 particles (the thesis: RMSE ≈0.35 m, ≈0.02 rad)
    and the few-landmark clusters of Fig. 5.23, every filter with known ids."""
    entries = []
    for scen in ("domestic", "clusters"):
        kw = dict(scenario=scen, max_steps=_steps(scale, None, 300), params={"field": scen})
        for f in ALL_FILTERS:
            entries.append((f"{scen}/{f}", dict(
                filter=f, n_particles=None if f in ("ekf", "ukf") else _particles(scale, 300),
                **kw)))
        if scen == "clusters" or scale == "small":  # see MAP_NOTES: the domestic map's
            _with_smoother(entries, f"{scen}/isam2", **kw)  # iSAM2 run is too costly
    return _specs("map_evolution", runs, entries)


def _judge_domestic(rows):
    t1, v1 = matches_value(rows, "domestic/uhs", 0.35)
    t2, v2 = matches_value(rows, "domestic/uhs", 0.02, key="orientation_rmse", unit="rad")
    return f"{t1} ({v1}); {t2} ({v2})", combine([v1, v2])


def _judge_clusters(rows):
    parts, verdicts = [], []
    for other in ("ekf", "ukf", "fastslam1", "hybrid"):
        t, v = compare(rows, "clusters/uhs", f"clusters/{other}")
        parts.append(f"{t} ({v})")
        verdicts.append(v)
    return "; ".join(parts), combine(verdicts)


# ------------------------------------------------------------------------------ 5.4

def _dist_specs(runs, scale):
    """The uniform grid and the random field on the same route (§5.4.1-5.4.2), unknown
    association for every filter (ML for FastSLAM, NN for the hybrids, NN for EKF), 100
    particles."""
    entries = []
    for scen in ("uniform", "random"):
        for f in ("ekf", "fastslam1", "fastslam2", "hybrid", "uhs"):
            opts = {"association": {"ekf": "nn", "fastslam1": "ml", "fastslam2": "ml",
                                    "hybrid": "nn", "uhs": "nn"}[f]}
            if f == "ekf":
                opts.update(CLASSIC)
            entries.append((f"{scen}/{f}", dict(
                scenario=scen, filter=f, filter_options=opts,
                n_particles=None if f == "ekf" else _particles(scale, 100),
                env_kwargs={"expose_ids": False}, max_steps=_steps(scale, None, 300),
                params={"field": scen})))
    return _specs("landmark_distribution", runs, entries)


def _judge_dist_errors(rows):
    """The thesis' error figures of UHS: ±0.30 m (uniform, §5.4.1), ±0.40 m (random,
    Fig. 5.40), read as the map RMSE (the thesis quotes one landmark's spread)."""
    t1, v1 = matches_value(rows, "uniform/uhs", 0.30, key="map_rmse")
    t2, v2 = matches_value(rows, "random/uhs", 0.40, key="map_rmse")
    return f"{t1} ({v1}); {t2} ({v2})", combine([v1, v2])


def _judge_dist_ambiguity(rows):
    """Fig. 5.41: the share of landmarks outside the 2-sigma threshold falls from
    FastSLAM (≈60 %) to HS (≈30 %) to UHS (≈15 %): UHS's share below HS's and HS's below
    FastSLAM 1.0's (paired, random field)."""
    rows = [dict(r, map_out_2sigma=1.0 - float(r["map_in_2sigma"]))
            if r.get("map_in_2sigma") is not None else r for r in rows]  # the caller's stay
    shares = ", ".join(f"{f} {100 * _mean(rows, f'random/{f}', 'map_out_2sigma'):.0f} %"
                       for f in ("fastslam1", "fastslam2", "hybrid", "uhs"))
    t1, v1 = compare(rows, "random/uhs", "random/hybrid", key="map_out_2sigma")
    t2, v2 = compare(rows, "random/hybrid", "random/fastslam1", key="map_out_2sigma")
    return (f"outside 2σ: {shares} (thesis 60 / 30 / 15 % FastSLAM / HS / UHS); "
            f"{t1} ({v1}); {t2} ({v2})", combine([v1, v2]))


def _double_specs(runs, scale):
    """§5.4.2.2's double loop (two laps): UHS and FastSLAM 1.0/2.0 with 500 particles,
    EKF/UKF-SLAM, known ids for every filter."""
    kw = dict(scenario="double_loop", max_steps=_steps(scale, None, 600))
    n = _particles(scale, 500)
    entries = [("uhs/500", dict(filter="uhs", n_particles=n, **kw)),
               ("uhs/500/nospread", dict(filter="uhs", n_particles=n,
                                         filter_options={"spread_correction": False}, **kw)),
               ("fastslam1/500", dict(filter="fastslam1", n_particles=n, **kw)),
               ("fastslam2/500", dict(filter="fastslam2", n_particles=n, **kw)),
               ("ekf", dict(filter="ekf", **kw)), ("ukf", dict(filter="ukf", **kw))]
    return _specs("double_loop", runs, _with_smoother(entries, "isam2", **kw))


def _judge_double(rows):
    """§5.4.2.2: UHS (500) stays consistent, RMSE ≈0.3 m and ≈0.02 rad, and EKF fails
    ("fails": EKF-SLAM not consistent, or UHS's RMSE below EKF's, paired)."""
    t0, v0 = consistent(rows, "uhs/500")
    off, _ = consistent(rows, "uhs/500/nospread")
    t1, v1 = matches_value(rows, "uhs/500", 0.3)
    t2, v2 = matches_value(rows, "uhs/500", 0.02, key="orientation_rmse", unit="rad")
    te, ve = consistent(rows, "ekf")
    tc, vc = compare(rows, "uhs/500", "ekf")
    fails = "holds" if (ve == "does not hold" or vc == "holds") else (
        "not run" if "not run" in (ve, vc) else "does not hold")
    return (f"{t0} ({v0}; without the small-sample factor: {off}); {t1} ({v1}); {t2} ({v2}); "
            f"EKF fails: {te} ({ve}), {tc} ({vc}) -> {fails}",
            combine([v0, v1, v2, fails]))


# ------------------------------------------------------------------------------ real data


ACFR_Q = [[0.3**2, 0.0], [0.0, math.radians(2.0) ** 2]]
ACFR_R = [[0.1**2, 0.0], [0.0, math.radians(1.0) ** 2]]
# Victoria Park: trees, NN association. Measured over the whole run (EKF, NN gate 9.21):
# these give 3.1 m RMSE against GPS; tighter ones (R 0.1 m / 0.75 deg: 27 m, Q 0.25 m/s /
# 1.5 deg: 12 m) map trees twice and drift — tree centres move with the viewpoint.
VP_Q = [[0.5**2, 0.0], [0.0, math.radians(3.0) ** 2]]
VP_R = [[0.2**2, 0.0], [0.0, math.radians(1.5) ** 2]]
VP_MAX_RANGE = 30.0  # trees seen farther are too rarely re-seen to be re-associated
GATE_99 = 9.21  # chi-square 2 dof, 99 %: the default 4.0 (86 %) rejects real trees
UNKNOWN = {"ekf": "jcbb", "ukf": "jcbb", "fastslam1": "ml", "fastslam2": "ml",
           "hybrid": "nn", "uhs": "nn"}
# Both cars carry a front laser (bearings within +-90 deg). The particle filters' negative
# evidence needs it: with the default 360 deg every landmark behind the car counts as
# missed and FastSLAM's existence management deletes the Victoria Park map (10 trees
# left, 138 m RMSE; with 180 deg: 2.8 m over the first 300 s).
LASER_FOV = 180.0
PARTICLE_FILTERS = ("fastslam1", "fastslam2", "hybrid", "uhs")


#: seeds of a configuration whose run costs under a CPU-minute (#13's rule)
CHEAP_SEEDS = 30
#: ACFR's particle-filter runs cost seconds (under a CPU-minute): 30 seeds, the rule's
ACFR_SEEDS = CHEAP_SEEDS
#: filters whose run is a function of the data alone: one run on a recorded dataset
DETERMINISTIC = ("ekf", "ukf", "isam2")


#: Real data: no landmark deletion by the particle filters either. Their existence
#: model's miss decrement (0.6 per scan, ``logodds_miss``) is that of a detector that sees
#: a landmark in its footprint with probability 1 - e^-0.6 = 0.45; measured on the data
#: (landmarks of EKF-SLAM's map in the 180° footprint within 30 m, detected within 1 m),
#: the detectors see one with probability 0.17 (ACFR beacons; none beyond 16 m) and 0.21
#: (Victoria Park trees; 0.37 at 5 m, 0.15 at 29 m), so real landmarks lose log-odds on
#: average and are deleted. The Gaussian filters run without their track management for
#: the same reason (``CLASSIC``): every filter keeps every landmark it starts.
NO_EXISTENCE = {"fastslam1": {"existence": False}, "fastslam2": {"existence": False},
                "hybrid": {"local_options": {"existence": False}},
                "uhs": {"local_options": {"existence": False}}}

#: Real data, unknown association: FastSLAM starts a new landmark where the Gaussian
#: filters do — no mapped landmark within NIS ``GATE_NEW`` (their ``gate_new`` and the
#: hybrids' fusion's) — instead of Montemerlo's likelihood rule (new when every
#: candidate's likelihood is below that of NIS 9.21 under 2R), which starts one far
#: sooner. The hybrids already decide their global map's new landmarks at the fusion's
#: ``GATE_NEW``; their local filters' rule shapes a 2-s submap only and is unchanged. A
#: correction added after seeing results (named in the notes); the value is the Gaussian
#: filters', not chosen on an RMSE.
GATE_NEW = 25.0
FASTSLAM_REAL_NEW = {"new_landmark": "gate", "new_landmark_nis": GATE_NEW}
#: Real data, unknown association: the hybrids' fusion pairs below the 99 % gate of the
#: Gaussian filters' JCBB individual test, not the global filter's default 4.0 (86 %)
HYBRID_REAL_FUSION = {"global_options": {"gate_accept": GATE_99}}

ACFR_NOTES = """\
Set-up: the whole run (about 125 s of driving), 180° laser field of view, 100 particles,
R = diag(0.1 m, 1°)² for every filter; unknown association: JCBB (EKF/UKF, no track
management), ML (FastSLAM; a new landmark only when none lies within NIS 25, the
Gaussian filters' rule, `FASTSLAM_REAL_NEW`: a correction added after seeing the Victoria
Park results), NN fusion (hybrids; pairs below the 99 % gate 9.21 of JCBB's
individual test, as on Victoria Park — the set-up had left them the global filter's
default 4.0, which left UHS's revisited beacons at NIS 4.2-4.8 unpaired at the last loop
closure on 11 of 30 seeds: a correction added after seeing results, named as such),
detections within 30 m, no landmark
deletion in any filter (the beacons' measured detection probability is 0.17, none seen
beyond 16 m, against the 0.45 the particle filters' existence model assumes:
`examples/05_detection_probability.py`; a correction added after seeing results, named as
such). Gaussian filters are deterministic (one run); particle filters run 30 seeds (a run
costs seconds; mean ± 95 % interval).

Two odometry models, each shared by every filter. *Raw* (labels `/raw`, the earlier
report's setting): the recorded odometry with white Q = diag(0.3 m/s, 2°)². *Calibrated*
(no suffix): `uhs_gym.calibration.calibrate_odometry` — a speed scale, a steering scale
and offset and the white noise left after them, by maximum likelihood of dead reckoning
against the GPS-derived reference over windows of 1, 2, 4 and 8 s pooled. It uses the
reference only, never a filter's estimate, and was chosen (rule stated before any filter
ran with it) after the raw setting's hybrid results were seen: a correction added after
seeing results, named as such.

Diagnosis (docs/real_data_diagnosis.md): with raw odometry the error of dead reckoning
grows faster than white noise allows — mean 3-dof NEES 3.3 / 6.4 / 17.1 / 26.2 over
1 / 2 / 4 / 8-s windows — so every filter's heading is over-confident at loop-closure
time scales. EKF/UKF-SLAM with known ids apply every observation and recover; the hybrids
gate each identity constraint between submap and global map and reject the true loop
closures after the hard turns at t ≈ 90-100 s (HybridSLAM 18-26, UHS 25-43 of them per
run), and the unclosed global map drifts. Most of the excess is a steering-scale/offset
error (x 1.02, +0.26°): after the correction the window NEES is 2.5 / 4.1 / 6.0 / 5.8,
no constraint is rejected, and the hybrids are where their parts are. The correction
also improves every filter's trajectory shape (evo APE after SE(2) alignment, table
below) while the unaligned RMSE of EKF/UKF-SLAM rises (0.40 → 0.49 m): a near-rigid
frame offset set in the first seconds, when the car is slow and the heading is
unobserved, dominates the unaligned error.

iSAM2 (known ids, both odometry models) is the smoother yardstick. It runs with QR
factorisation: with GTSAM's default Cholesky it stopped at t ≈ 20 s, where the car stands
still for many scans and the near-zero odometry covariance between the stacked pose nodes
makes the squared system indeterminate (QR gives the same estimates on the simulated
loop to 5e-7 m, about 1.4x slower).
"""


def _real_acfr_specs(runs, scale):
    """Every filter, known ids and unknown association, with the odometry model of one
    shared calibration (:func:`uhs_gym.calibration.calibrate_odometry`: correction and
    white noise by maximum likelihood against the reference, dead-reckoning windows of
    1-8 s pooled) and, as the diagnosis' baseline, with the raw odometry and the shared
    white ``ACFR_Q``. Particle filters run ``_cheap_seeds`` seeds (their runs cost
    seconds); iSAM2 (known ids) where gtsam is installed."""
    specs = []
    for odometry, suffix in (("calibrated", ""), ("raw", "/raw")):
        for f in ("ekf", "ukf", "isam2", "fastslam1", "fastslam2", "hybrid", "uhs"):
            if f == "isam2" and "isam2" not in filters.available():
                continue
            # iSAM2 is the smoother yardstick: known ids only
            for assoc in ("known",) if f == "isam2" else ("known", "unknown"):
                opts = {"motion_noise_cov": ACFR_Q, "sensor_noise_cov": ACFR_R}
                if f in PARTICLE_FILTERS:
                    opts["fov_deg"] = LASER_FOV
                if assoc == "unknown":
                    opts["association"] = UNKNOWN[f]
                    opts["max_range"] = 30.0
                    opts.update(CLASSIC if f in ("ekf", "ukf") else NO_EXISTENCE[f])
                    if f in ("fastslam1", "fastslam2"):
                        opts.update(FASTSLAM_REAL_NEW)
                    if f in ("hybrid", "uhs"):
                        opts.update(HYBRID_REAL_FUSION)
                seeds = 1 if f in DETERMINISTIC else _cheap_seeds(runs, scale)
                specs += _specs("real_acfr", seeds, [(f"{f}/{assoc}{suffix}", dict(
                    scenario="dataset:acfr_car_park", filter=f, filter_options=opts,
                    n_particles=None if f in DETERMINISTIC else _particles(scale, 100),
                    params={"association": assoc, "odometry": odometry,
                            "duration": 40.0 if scale == "small" else None}))])
    return specs


def _within_factor(hybrids: tuple[str, ...], gaussians: tuple[str, ...], factor: float):
    """Judge: each of ``hybrids`` has a mean RMSE at most ``factor`` times the best of
    ``gaussians`` (deterministic: one run each). Per hybrid, over its seeds: *holds*
    when the 95 % interval's upper end is within, *does not hold* when its lower end is
    above, else *inconclusive* with the seeds the measured spread would need."""

    def judge(rows):
        missing = _not_run(rows, hybrids + gaussians, "position_rmse")
        if missing:
            return missing, "not run"
        best_label = min(gaussians, key=lambda g: _mean(rows, g, "position_rmse"))
        limit = factor * _mean(rows, best_label, "position_rmse")
        texts, verdicts = [], []
        for h in hybrids:
            v = np.array([r["position_rmse"] for r in rows if r.get("label") == h
                          and r.get("status") == "ok"], dtype=float)
            m, hw = monte_carlo_summary(v)
            if not math.isfinite(hw):
                verdicts.append("inconclusive (too few seeds)")
            elif m + hw <= limit:
                verdicts.append("holds")
            elif m - hw > limit:
                verdicts.append("does not hold")
            else:
                sd = hw * math.sqrt(v.size) / float(student_t.ppf(0.975, v.size - 1))
                gap = abs(limit - m)
                need = max(v.size + 1, math.ceil((1.96 * sd / gap) ** 2)) if gap else math.inf
                verdicts.append(f"inconclusive ({need} seeds would be needed)"
                                if math.isfinite(need) else "inconclusive (at the limit)")
            texts.append(f"{h} {m:.3f} ± {hw:.3f} m ({v.size} seeds): {verdicts[-1]}")
        return (f"{'; '.join(texts)}; limit {factor:g} x {best_label} "
                f"{_mean(rows, best_label, 'position_rmse'):.3f} m = {limit:.3f} m",
                combine(verdicts))

    return judge


def _against_dead_reckoning(label: str, name: str, factor: float, limit: float = math.inf):
    """Judge: ``label``'s RMSE against the reference is below ``limit`` and below
    ``factor`` times dead reckoning's."""

    def judge(rows):
        e = _mean(rows, label, "position_rmse")
        dr = _mean(rows, label, "dead_reckoning_rmse")
        return (f"{name} {e:.3f} m RMSE against the reference, dead reckoning {dr:.3f} m",
                _verdict(e < limit and e < factor * dr))

    return judge


VP_NOTES = """\
Set-up: the whole 1,549-s run, unknown association, trees within 30 m, 180° field of
view, Q = diag(0.5 m/s, 3°)², R = diag(0.2 m, 1.5°)² for every filter (chosen in an
earlier session by EKF-SLAM's RMSE over the run — a setting tuned on the metric, named
here; this run has no reference heading, so `calibrate_odometry` cannot replace it);
EKF/UKF-SLAM with a 99 % NN gate or JCBB and no track management; FastSLAM 1.0/2.0 with
ML association and the Gaussian filters' new-landmark rule (a new tree only when no mapped
one lies within NIS 25, `FASTSLAM_REAL_NEW`, instead of Montemerlo's likelihood rule at
NIS 9.21 under 2R — a correction added after seeing results, named as such), the hybrids
with NN fusion; no landmark deletion in any filter (the
particle filters' existence model assumes a detection probability of 0.45, the trees'
measured one is 0.21: `examples/05_detection_probability.py` — a correction added after
seeing results, named as such). RMSE against GPS at GPS times, dropouts and jumps
skipped. Particle filters 30 seeds (a run costs 30-60 s).

Diagnosis (docs/real_data_diagnosis.md): with deletion the particle filters deleted real
trees the detector misses and mapped them again (HybridSLAM 3.65, UHS 10.3 m before);
without it HybridSLAM is within the target. FastSLAM's likelihood rule started a new tree
as soon as no candidate was likely enough (NIS 9.21 under 2R) and mapped 993-1,076 trees
(EKF-SLAM 570), 26.6 / 32.9 m; with the Gaussian filters' rule (none within NIS 25) they
map about 610 and reach 7.0 / 7.4 m, still above the 2x target: their particle clouds
collapse to centimetres (effective sample size ≈ N) while the estimate is metres off, so
the map's covariances forget the pose uncertainty (FastSLAM's known inconsistency over
long runs, Bailey et al. 2006); more particles (1000) or a larger Q do not help. UHS's
FastSLAM 2.0 submaps are short enough that this rarely matters: 28 of 30 seeds at
3.04-3.33 m (median 3.11 m, EKF-SLAM 3.107 m), two (seeds 2 and 19) diverge to 11.4 and
9.4 m — traced on seed 2: one fusion whose pairs are individually but not jointly
compatible turns the heading by 1.7° on an over-confident map, and the following submaps
start the revisited trees anew; a joint-compatibility fusion (`association="jcbb"`) does
not prevent it. Per fusion (`examples/06_fusion_consistency_vp.py`, seeds 0, 2, 19) the
jointly inconsistent fusions fall at the same late loop closures for FastSLAM 2.0 and
1.0 submaps (25-34 and 15-19 of 805 above the 99 % bound), and the submaps' end-pose
spread is the same (0.108 and 0.111 m over 5.5 m): the submaps are not collapsed, and
2 diverging seeds of 30 against 0 of 30 with FastSLAM 1.0 submaps is not a significant
difference (Fisher p = 0.49).
"""


def _real_vp_specs(runs, scale):
    common = {"motion_noise_cov": VP_Q, "sensor_noise_cov": VP_R, "max_range": VP_MAX_RANGE}
    configs = [(f"{f}/{a}", f, dict(association=a, **CLASSIC, **(
        {"gate_accept": GATE_99} if a == "nn" else {})))
               for f in ("ekf", "ukf") for a in ("nn", "jcbb")]
    configs += [(f"{f}/{UNKNOWN[f]}/100", f, dict(
        association=UNKNOWN[f], fov_deg=LASER_FOV, **NO_EXISTENCE[f],
        **(HYBRID_REAL_FUSION if f in ("hybrid", "uhs") else FASTSLAM_REAL_NEW)))
        for f in ("fastslam1", "fastslam2", "hybrid", "uhs")]
    # UHS's FastSLAM 2.0 submaps are what fails here (FastSLAM2 alone fails too); with
    # FastSLAM 1.0 submaps it matches HybridSLAM: the diagnosis, kept in the report
    configs.append(("uhs/nn/100/fastslam1-local", "uhs", dict(
        association="nn", fov_deg=LASER_FOV, local="fastslam1", **NO_EXISTENCE["uhs"],
        **HYBRID_REAL_FUSION)))
    specs = []
    for label, f, opts in configs:
        # the rule's seeds: every particle filter's run costs under a CPU-minute here
        # (the hybrids 30-45 s, FastSLAM 40-60 s with the Gaussian filters' new-landmark
        # rule; 3-5 minutes with the likelihood rule, which mapped 1.7-1.9x the trees)
        seeds = 1 if f in DETERMINISTIC else _cheap_seeds(runs, scale)
        specs += _specs("real_victoria_park", seeds, [(label, dict(
            scenario="dataset:victoria_park", filter=f, filter_options={**common, **opts},
            n_particles=None if f in DETERMINISTIC else _particles(scale, 100),
            params={"association": "unknown",
                    "max_range": VP_MAX_RANGE,
                    "duration": 60.0 if scale == "small" else None}))])
    return specs



GAUSS_NOTES = """\
Set-up: the 80 x 70 m loop (75 landmarks, 30-m laser, 2 m/s), known ids, 100 particles.
Worlds: Gaussian noise, and the thesis' exponential + Gaussian mixture (motion: σ 0.3 m/s,
3°, weight 0.3 on an exponential of scale 0.9 m/s, 9°; laser: σ 0.1 m, 1°, weight 0.3 on
0.3 m, 3°). In the mixture world every filter is told either the nominal Gaussian (the
covariance of the mixture's Gaussian part: the thesis' mis-specified EKF) or the true
noise (`matched="true"`: true mean and covariance for EKF/UKF-SLAM and FastSLAM 2.0's
proposal, the true densities for FastSLAM 1.0's sampling and weights). Deviation: the
thesis' road and noise magnitudes are not stated; these are the project's.

Diagnosis of the nominal case (30 seeds): the thesis' mixture is one-sided, so its mean
(0.27 m/s on the 2-m/s speed and 2.7° on the steering; 0.09 m and 0.9° on the laser) is
a bias the nominal model leaves out. The filters that sample their motion from the
nominal model are hit hardest — HybridSLAM 58.1 m, FastSLAM 1.0 46.5 m (its weights see
the biased laser through a 0.1-m model), UHS 32.4 m — against EKF/UKF-SLAM 11.35 /
11.41 m and FastSLAM 2.0 5.0 m, whose proposal is drawn towards the observations. Told
the true noise (mean included) UHS, FastSLAM 1.0 and 2.0 reach 0.84 / 1.35 / 0.81 m,
HybridSLAM 3.59 m, EKF/UKF-SLAM 0.93 / 0.95 m and iSAM2 0.58 m: what separates the
filters in the mixture world is the model they are told, not whether they are particle
filters.

The steering hold (corrections found from results, named; the results folder's
`steering_hold_diagnosis.txt`): the mixture's steering reading here reaches 69° (seed 0:
151 readings past 30°). Until 2026-12-18 the model had no hold and was evaluated near the
encoder correction's pole (its divisor at 69° is 0.35): told the true noise UHS 1.14,
FastSLAM 1.0 1.45, FastSLAM 2.0 0.80, HybridSLAM 7.25, EKF 1.03, UKF-SLAM 3.83 ± 4.13 and
iSAM2 0.60 m; told the nominal noise HybridSLAM 58.4, FastSLAM 1.0 44.7, UHS 31.2,
EKF/UKF 11.4 / 10.4 m. On 2026-12-18 it was held at the wheels' ±30°, which biased the
readings at full lock: told the true noise UHS 0.74, FastSLAM 1.0 1.36, FastSLAM 2.0
0.64, HybridSLAM 2.91, EKF/UKF 0.83 / 0.82, iSAM2 0.51 m; nominal HybridSLAM 57.5,
FastSLAM 1.0 39.0, UHS 33.2, EKF/UKF 11.0 / 11.0 m. Since 2026-12-19 it is held
where the model breaks (`VehicleParams.model_steer_limit`, 63.4°); with it (30 seeds):
EKF-SLAM 0.212 m in the Gaussian world and 11.35 m under the mixture told the nominal
noise (UKF 11.41, UHS 32.4 m); told the true noise UHS 0.838 ± 0.264, EKF 0.929 ± 0.336,
UKF 0.952 ± 0.349 m (UHS − EKF −0.091 ± 0.136: inconclusive, 62 seeds). The three
verdicts are the same under all three holds.
"""

NEARBY_NOTES = """\
Set-up: the thesis' corridor: 1,800 landmarks 5 m apart (jitter 0.5 m) on both sides of a
4.5-km road, 100-m 180° laser (the nearest 64 detections a scan), 3 m/s, under the
thesis' non-Gaussian noise (the mixture of §5.1.1), every filter told the true noise;
FastSLAM 1.0 (the thesis' FastSLAM, Appendix B) and 2.0 with 100 and 1000 particles,
HybridSLAM and UHS with 100, EKF-SLAM. Two sets of runs: unknown association for every
filter (ML for FastSLAM, NN for the hybrids' fusion and for EKF-SLAM without track
management) and known ids for every filter.

Deviations. (1) The route: the thesis does not state it; its corridor figures (Figs 5.4a,
5.5a) hold the whole route inside x 0-500 m, y 140-320 m over about 1,800 s, so here the
road winds to and fro in lanes 20 m apart (half circles of 10 m radius at the ends)
inside a box 500 m wide: 8.8 lanes, landmarks inside 512 x 173 m, the laser seeing the
lanes beside its own — nearby landmarks on every side, re-observed lane after lane.
Chosen from the figures' box and the landmarks' count and spacing before any run on it,
not fitted to a result. Until 2026-12-18 the road ran 4.4 km in x and never returned; on
it, under the same mixture, FastSLAM 1.0 with known ids ended 211-596 m off (RMSE, 10
seeds, 100 particles) and dead reckoning 2.4-2.5 km, where the thesis reports 0.3 m (1000
particles) and 0.5 m (100) (§5.1.2, Fig. 5.6). Those runs are kept in the store but are
not this experiment's. (2) The noise: the thesis does not state the corridor's; the one
used is §5.1.1's, as for every non-Gaussian claim here. (3) The thesis' "highly nonlinear
motion" is the turns and the car model. (4) For compute: no iSAM2 yardstick (no claim
reads it): its cost grows with the square of the steps (the particle sweep's notes: about
a CPU-hour for the dense road's 23,660 steps), and the corridor has about 60,000. (5) The
laser reports the nearest 64 of the landmarks in view (217 in the median scan, 79-300);
the thesis states no count, and every one would multiply a scan's cost. (6) For compute
(decided on 2026-12-23, after both claims' verdicts were known; it cannot change them):
FastSLAM 2.0 with 1000 particles is not run with unknown association. Its seed-0 run made
6,767 of the 59,505 steps in 1,536 CPU-seconds on this machine (one runner beside two
others on the two cores; 2.5-7.9 steps per CPU-second over 2-minute spans, 4.4 on
average): at that rate 3.8 CPU-hours a run, 38 for the 10 seeds, against 6-14 minutes a
run with known ids and 12-17 with 100 particles (its maximum-likelihood association
weighs each observation against every particle's candidate landmarks at a proposal that
each associated observation moves, so the candidates' distances are recomputed
observation by observation; `filters/fastslam.py`). The unknown-association
claim is therefore judged against the thesis' FastSLAM (1.0, Appendix B) and EKF-SLAM;
FastSLAM 2.0 is in the table with 100 particles under unknown association and with 1000
under known ids. `--only unknown/fastslam2/1000` is refused (no such configuration): the
runs would need it back in `_nearby_specs`, and its part back in the claim.

The steering fix (2026-12-18, a correction found from this experiment's results, named
here): the car model is held where it breaks (`uhs_gym.models.vehicle.saturate_steering`
at `VehicleParams.model_steer_limit`, 63.4°; on 2026-12-18 it was held at the wheels'
±30°, which biased readings at full lock, and the run below was made with that hold —
the results folder's `steering_hold_diagnosis.txt`). Before, every filter evaluated it at the
odometry reading minus a noise draw (or its mean) wherever that lay; under the mixture
the steering reading reaches 101° in seed 0's run and passes 76° seven times — the pole
of the encoder correction 1 / (1 - tan(alpha) H / L), past which the model drives the
car backwards at tens of m/s. UHS's seed-0 run below had its four heading-uncertainty
spikes and its final 2.8-rad heading flip on exactly those steps (10,150, 21,565, 28,746,
35,568); at 10,150 one 77° reading moved every particle 3.3 m sideways and 0.83 rad in
one 25-ms step. With the fix the same run (known ids, seed 0) ends with RMSE 27.5 m,
0.098 rad (was 227 m), its heading sigma never above 0.033 rad; what remains is the
common rotation of robot and map (0.07-0.11 rad along the run) described below.

Measured before the fix (2026-12-18; interim, no claim judged; these runs are an earlier
code version and are not this experiment's). On the lanes, under the mixture,
seed 0 with known ids: FastSLAM 1.0 (1000) RMSE 36.1 m, 0.134 rad; FastSLAM 2.0 (1000)
15.7 m, 0.055 rad; UHS (100) 227 m: the same rotation of the whole estimate (0.11-0.16
rad about the start, the error growing and shrinking with the distance from it, lane
after lane) until step 35,600, where its heading sigma jumps to 0.49 rad and the estimate
does not recover. With unknown association (seed 0): FastSLAM 1.0 (100) 28.2 m with 699
spurious landmarks, UHS (100) 245 m with 2,858. The thesis gives 0.3 m (FastSLAM, 1000)
and 0.5 m (100) with UHS (100) as good (Figs 5.6-5.8). A run takes 15-22 minutes here
(wall time, two or three runners on the two cores: UHS with known ids, FastSLAM 1.0 with
100 with unknown association, FastSLAM with 1000 with known ids), 61 for UHS with unknown
association (its global map grown by the spurious landmarks), about an hour for
HybridSLAM with known ids and, by extrapolation, for EKF-SLAM (quadratic in the 1,800
landmarks): the 140 runs about 40 CPU-hours.

Measured with the code of 2026-12-20 (`c17052cf024f`, before the footprint fix below; the
known-ids figures and EKF-SLAM's stand, the report reads those runs). Known ids, 10 seeds
each (position RMSE median, range): UHS (100) 26.2 m (15.5-94.8), EKF-SLAM 31.0 m
(17.5-47.4), FastSLAM 1.0 (1000) 15.8 m (8.6-35.6) — the same common rotation, with NEES
in the thousands or more while the Gaussian filters' NIS per dof is 1.0: innovations
consistent scan by scan, the whole estimate rotated — and FastSLAM 2.0, the exception:
3.2 m (0.4-16.7) with 1000 particles, 2.6 m mean (0.4-11.8) with 100, near the thesis'
figures (diagnosed below). Unknown association (2026-12-20, interim): UHS (100, all 10
seeds) median 49.2 m, in two groups — 4 seeds 5.3-8.9 m whose heading error stays near
1.3-2.1° after step 10,000 (median), 6 seeds 47-71 m at 14-21° (one of them, seed 8,
still at 1.5° at step 10,000) — against FastSLAM 1.0 (100, 5 seeds) 12.2-26.2 m, FastSLAM
1.0 (1000, 4) 18.5-25.1 m, FastSLAM 2.0 (100, 1) 20.5 m, EKF-SLAM (3) 28.8, 77.5 and 91.3
m. With unknown association the rotation is not settled in the first lanes as it is with
known ids: after step 10,000 the heading error still changes by 2-29° (95 % of steps;
1-2.5° with known ids; the stored-runs table in the diagnosis file). *Spurious* counts
mapped landmarks farther than 3 m from every true one, so a rotated map's landmarks count
as spurious (UHS 1,389-3,008, EKF-SLAM 2,919-3,924, FastSLAM 497-686), and the map RMSE
(about 1.9 m) is over the matched ones only. The FastSLAM maps (best particle) held
731-743 landmarks in every seed and particle count, of the 1,800 (the footprint fix below
explains it). Run times, one runner a core: FastSLAM 1.0 (100, known ids) 1.4 minutes,
FastSLAM 2.0 (100, known ids) 2, UHS (100, known ids) 5, EKF-SLAM (known ids) 6-7,
FastSLAM 1.0 and 2.0 (1000, known ids) 6-7 alone and up to 15 beside a third process,
FastSLAM 1.0 (100, unknown association) 5, FastSLAM 2.0 (100, unknown) 11, EKF-SLAM
(unknown) 30-38, FastSLAM 1.0 (1000, unknown) 56-69, UHS (unknown) 8-20, and FastSLAM 2.0
(1000, unknown) over 2 hours (7 steps/s over its first 3,500 steps). The estimate of an
hour for EKF-SLAM (known ids) above was an extrapolation and is wrong by about ten times:
it updates at the 7,438 scans, not at the 59,505 steps, and its map grows along the run.

The footprint fix (2026-12-21, a correction found from this experiment's results, named
here). The laser keeps the nearest 64 of the landmarks in view (217 in the median scan),
but the particle filters' negative evidence (and the Gaussian filters' track management)
counted every landmark inside the 100-m range and the field of view that a scan did not
report as missed: a landmark beyond the 64th-nearest lost 0.6 log-odds a scan, went after
about nine scans and was made anew when it came near again — hence FastSLAM's 731-743
landmarks above, whatever the seed and particle count. A scan that holds `max_detections`
detections now says nothing of the landmarks beyond its farthest one
(`filters.association.footprint_range`; `filters.make` passes the env's
`max_detections`); tests in `tests/test_fastslam.py` and `tests/test_hardening.py` fail
without it. FastSLAM 1.0 (100, unknown association, seed 0, the whole corridor) with it:
1,791 landmarks mapped (was 731), position RMSE 13.5 m (was 26.2), 544 s (was 292). It
changes the runs with negative evidence on full scans only. Here: FastSLAM and the
hybrids (their local filter) with unknown association; their 20 runs made before the fix
(the figures above) were removed from the store and from `results.csv` (commit 17a3ecb's
table holds them) and are run again; the unknown-association figures above and the
rotation table of the diagnosis file (`--stored-runs`, over those runs' traces, which
were not kept) are from before the fix. With the fix: UHS (100) seeds 0-9 64.7, 9.2, 8.9,
55.3, 15.0, 24.6, 36.5, 5.9, 26.8, 37.8 m (median 25.7; before it 59.6, 8.9, 8.8, 55.1,
5.3, 47.1, 51.2, 6.3, 70.9, 61.2, median 49.2); EKF-SLAM seeds 0-9 91.3, 28.8, 77.5,
42.8, 64.7, 75.6, 74.0, 53.7, 73.8, 54.8 m (seeds 0-3 made before the fix, which leaves
its runs the same): the part "EKF-SLAM fails" holds, UHS − EKF-SLAM −35.2 m (95 % ±16.5;
UHS ahead in 9 seeds of 10, and 12 to 130 times the thesis' 0.5 m in each). Seed 0's
heading error is 6.4° at step 10,000, 16° at 15,000 and 28° from 40,000 on (seed 1:
0.5-3.6° throughout), and its global map ends with 3,509 landmarks against seed 1's
1,844, with 3,121 loop-closure events against 4,985 and 375 fusion pairs rejected against
45: once the estimate has drifted past the fusion's gate, a submap's landmarks enter the
global map as new ones instead of correcting it (two seeds; measured on their traces, not
yet a diagnosis of the claim). FastSLAM 1.0 (1000) with the fix, seeds 0-9: 11.3, 4.3,
3.1, 3.2, 1.2, 2.4, 3.8, 6.5, 9.7 and 6.5 m (UHS on them 64.7, 9.2, 8.9, 55.3, 15.0,
24.6, 36.5, 5.9, 26.8, 37.8 m), 1,787-1,797 landmarks mapped, 292-1,616 spurious, 70-108
min a run: the part "UHS (100) matches FastSLAM 1.0 (1000)" does not hold: UHS − FastSLAM
1.0 = +23.3 m (90 % ±11.0; the 95 % interval 9.7 to 36.9 m lies entirely above the
equivalence margin ±0.52 m, 10 % of FastSLAM 1.0's mean); and with it the claim
(FastSLAM 2.0 (1000) is not run with unknown association: deviation (6)).
FastSLAM 1.0 (100), unknown association, seeds 0-9 (for the table; no claim reads it):
13.5, 6.1, 1.4, 3.5, 1.2, 0.7, 2.2, 7.1, 5.2, 2.1 m
(median 2.8, mean 4.3), maps of 1,782-1,798 landmarks, 220-1,596 spurious; with UHS's 100
particles it is ahead of UHS in 9 of 10 seeds (the thesis: FastSLAM (100) 0.5 m, UHS
(100) as good as FastSLAM (1000)). FastSLAM 2.0 (100), unknown association, seeds 0-9
(for the table; no claim reads it): 5.5, 31.7, 28.9, 41.2, 1.8, 11.3, 0.6, 10.1, 49.4,
2.3 m (median 10.7, mean 18.3), maps of 1,500-2,187 landmarks, 324-1,843 spurious, 12-17
min a run; it is ahead of UHS (100) in 6 of 10 seeds. EKF-SLAM with unknown association
runs without track management (`CLASSIC`) and the known-ids runs without negative
evidence: their traces over the first 4,000 steps are the same to the last bit under both
versions (FastSLAM 2.0 (100), UHS (100) and EKF-SLAM with known ids, EKF-SLAM with
unknown association; FastSLAM 1.0 (100) with known ids the same RMSE), so their stored
runs stay and the report reads them as runs of earlier code. No other experiment is
affected: the only other one with negative evidence, `landmark_distribution`, never fills
a scan (at most 14 and 18 of its 32 detections over the whole uniform and random routes),
and the real-data studies run without it (`NO_EXISTENCE`, `CLASSIC`).

Why (`examples/08_corridor_noise.py`, output in `corridor_noise_diagnosis.txt`; first
2,500 steps = 188 m, 10 seeds, every filter told the true noise, remeasured with this
code on 2026-12-20; position error at the end, median and range): EKF-SLAM 14.8 m
(4.1-27.2) under the mixture, 2.3 m with the mixture on the odometry only, 6.3 m on the
laser only, 2.7 m under zero-mean Gaussian noise of the mixture's covariance, 1.3 m under
the env's default noise; FastSLAM 1.0 (100, the true density in its proposal and weights)
7.4 / 1.4 / 4.5 / 2.9 / 0.9 m; UHS (100, 5 seeds) 8.9 / 2.2 / 5.8 / 1.3 / 0.7 m; FastSLAM
2.0 (100) 0.8 / 2.2 / 1.2 / 2.3 / 1.2 m (with the hold at 30°, 2026-12-18: EKF 13.0,
FastSLAM 1.0 7.3, UHS 8.7 m under the mixture; over 188 m the readings past the pole are
too rare to matter; the fix removes the catastrophes of a whole run). Under the mixture
the heading is 0.085 rad off (EKF; FastSLAM 1.0 0.071, UHS 0.055, FastSLAM 2.0 0.004)
against its own sigma of 0.009 (0.007, 0.016, 0.008): a common rotation of robot and
map, counter-clockwise in the mean over the seeds (+0.078, +0.066, +0.064, +0.008 rad).
What the mixture adds beyond its covariance: the laser's bearing errors reach 10° and
17° (its 1 % and 0.1 % tails): 8 and 15 m at 48 m, the 64th-nearest landmark's median
range — on the laser alone the filters end 4.5-6.3 m off; and the steering's one-sided
tail at 40 Hz: 0.83 % of the odometry's readings are more than 30° (the car's limit)
from the true angle. A Gaussian filter linearises at the reading (held where the model
breaks, 63.4°); FastSLAM 1.0 told the density samples the reading minus a draw of the
noise, mostly a turn — with no prior on the true steering beyond its limit (the car's
20°/s rate limit is in no filter's model). Those are the thesis' claims about EKF-SLAM
under non-Gaussian noise (§5.1.1), here on every filter; they are not a test of §5.1.2,
whose dead reckoning stays within Fig. 5.5's axes (6 m in x, 16 m in y over the run, so
its noise is far smaller or zero-mean) while this one's is 330-495 m RMSE (10 seeds with
this code; seed 0 505 m with the hold at 30°, 546 m with no hold). Decision taken: the
experiment keeps §5.1.1's noise (changing it after these runs would be a correction
chosen on results); its verdicts are read with this diagnosis.

Where the rotation comes from (2026-12-20, the same script and file). (a) Once made it
cannot be undone: the map's rotation about the start is unobservable. EKF-SLAM started
with its prior 3° off the true heading returns its unrotated estimate rotated by 3°
about the start (to 1e-9, tested; 4,000 steps, 5 seeds: signed heading error +0.032 /
+0.084 / +0.137 rad for -3° / 0 / +3°); FastSLAM 2.0 (100) keeps the offset too (-0.033
/ +0.006 / +0.075 rad). So a run's rotation is the one acquired in the first lanes: in
the stored runs (`--stored-runs`) the heading error after step 10,000 stays within
1.1-2.5° (95 % of the steps) of its value there for EKF-SLAM (10 seeds) and within
1.9-2.4° for UHS (9 of 10; seed 8 turns by a further 20° in one scan interval at step
26,693 and ends 94.7 m off). (b) It comes from the mixture's shape, in each filter where
that meets a single Gaussian or a few particles; under Gaussian noise of the same
covariance none acquires it. EKF-SLAM: one Gaussian for the whole estimate. FastSLAM
1.0: its weights collapse, the median effective sample size is 4 of 1000 (2 of 100).
UHS: its local filter is FastSLAM 2.0 (median ESS 84 of 100), and the rotation enters at
the fusion into the global Gaussian map — over 4,000 steps (5 seeds) fused every 80
steps (the default) it ends 17.4 m / 0.072 rad off, every 800 steps 2.7 m / 0.012 rad,
never fused (one submap: its local FastSLAM 2.0 alone) 3.3 m / 0.007 rad; under the
same-covariance Gaussian 1.8 m fused by default, 1.3 m never fused; without the spread
factor 15.8 m / 0.063 rad. FastSLAM 2.0, whose proposal conditions each particle's pose
on the scan (median ESS 72 of 100, 709 of 1000), acquires almost none: 0.004 rad at 188
m, 0.010 at 300 m (EKF-SLAM 0.085, 0.098). Its remaining error is mostly the start's:
seed 0's first odometry reading is an outlier that turns every filter's estimate by 3°
at step 1, before the first scan (step 7) maps anything; FastSLAM 2.0 with 1000
particles keeps it to the end (+3.2°, 16.7 m RMSE), the 100-particle run lost it by
chance (+0.3°, 1.2 m) — (a) says it cannot be information. (c) The sign is the tails':
with the mixture's exponential term given a random sign (zero mean, `mixture_symmetric`;
188 m, 10 seeds) the heading error falls to 0.021 rad (EKF; FastSLAM 1.0 0.012, UHS
0.020 with 5 seeds, FastSLAM 2.0 0.008) and its mean over the seeds to +0.011 (+0.005,
+0.034, +0.004) rad: §5.1.1's one-sided tails make the rotation large and
counter-clockwise, though every filter is told their mean.

HybridSLAM with known ids (2026-12-22, this code). HybridSLAM (100), known ids, seeds 0-9
(for the table; no claim reads it): 647, 467, 915, 564, 861, 479, 407, 528, 490, 634 m, 9
of 10 worse than dead reckoning on the same seed (330-495 m), heading RMSE 1.67-1.92 rad,
its fusion's gate refusing 86-89 % of the submaps' landmark pairs (UHS: median 1.5 % over
its 10 seeds, at most 27 %); 17-25 min a run, one runner a core. Diagnosis, measured
(`examples/08_corridor_noise.py`, `corridor_noise_diagnosis.txt`; 5 seeds, the first
4,000 steps = 300 m): HybridSLAM's local FastSLAM 1.0 collapses under the mixture (median
ESS 2 of 100), and the submap it exports as one Gaussian is overconfident — FastSLAM 1.0
alone ends those steps 0.081 rad off with a heading sigma of 0.0017 rad (pose NEES 3e8),
though it tracks (12.8 m); fused into the global EKF map that overconfidence becomes the
map's: HybridSLAM ends 198 m and 1.32 rad off (NEES 7e5; the gate refuses 42 % of the
pairs). The local filter is the whole cause: UHS given FastSLAM 1.0 as its local filter
ends the same (196 m, 1.31 rad), and HybridSLAM given UHS's FastSLAM 2.0 ends where UHS
does (16.6 m / 0.070 rad; UHS 17.4 m / 0.072 rad); neither 80-step submaps (`min_ess` 0:
112 m), nor an open gate (117 m), nor 1000 particles (137 m) prevents it, and under
Gaussian noise of the same covariance it ends 2.4 m off. On this road what separates
HybridSLAM from UHS is their local filter, not linear against unscented fusion (the
thesis' UHS changes both: the proposal, §3.5.1, and the global filter).

HybridSLAM with unknown association (2026-12-22, this code). HybridSLAM (100), unknown
association, seeds 0-9 (for the table; no claim reads it): 108, 72, 86, 96, 34, 13, 30,
10, 46, 64 m (median 55), each below dead reckoning on the same seed (330-495 m), behind
UHS (100) in 8 of 10, heading RMSE 0.05-0.69 rad, maps of 1,856-3,969 landmarks,
1,467-3,236 spurious (UHS on the same seeds 1,824-3,509, 1,438-2,824), its fusion's gate
refusing 0.1-0.5 % of the pairs its nearest-neighbour association proposes (UHS: median
0.3 %), 21-40 min a run. So with unknown association it does not diverge as it does with
known ids (there its gate refuses 86-89 % and 9 of 10 seeds end worse than dead
reckoning). Diagnosis, measured (`examples/08_corridor_noise.py`,
`corridor_noise_diagnosis.txt`; 5 seeds, the first 4,000 steps = 300 m): the new-landmark
rule keeps its local FastSLAM 1.0's weights from collapsing. With unknown association an
observation whose best likelihood is below p0 (that of an innovation at NIS 9.21 under S
= 2 R) weighs p0 and starts a landmark, so no observation takes more than that from a
particle's weight; with known ids each is weighed against its own landmark. FastSLAM 1.0
(100) alone: median ESS 22 of 100 with unknown association against 1.3 with known ids
(3.5 m / 0.015 rad off against 12.8 m / 0.081 rad; heading sigma 0.0038 against 0.0017
rad); the threshold raised to NIS 100 and 1000 lowers the ESS to 15.6 and 4.0 (4.4 m; 80
m and 0.55 rad, where more observations are also forced onto landmarks), the existence
evidence off leaves it (22.7, 3.0 m). HybridSLAM's submaps last 45.5 of their 80 steps
with unknown association against 16.0 with known ids (one ends once the local ESS falls
below 10 of 100), and it ends 9.0 m off (pose NEES 168) against 198 m (7e5). The price is
the spurious landmarks above. The same rule would explain why FastSLAM 1.0 (1000) is
better with unknown association (mean 5.2 m) than with known ids (17.3 m); that is
measured here only with 100 particles over 4,000 steps.
"""

MISMATCH_NOTES = """\
Set-up: the whole dense road (432 landmarks in 36 clumps, as close as 0.10 m; 200-m 180°
laser, 32 detections a scan), known ids. Two extremes: no motion noise with a 0.1 m / 1°
laser, and default motion noise with a noise-free laser (FastSLAM 1.0's sample
impoverishment). FastSLAM 1.0 (the motion-proposal FastSLAM the claim is about) with 200
and 5000 particles, FastSLAM 2.0 beside it with 200 (not with 5000: no claim is judged on
it, and its runs would have cost this run's budget about two CPU-hours — a deviation for
compute), HybridSLAM and UHS with 200. No iSAM2: a
zero noise makes its factors' noise models singular. Seeds: 30 for the 200-particle
configurations (a run costs about 12 s), 10 for the 5000-particle ones (about 4 min);
comparisons pair the seeds both sides have.
"""

SWEEP_NOTES = """\
Set-up: the dense road of §5.1.3 (432 landmarks) with the default motion and laser noise
(the thesis does not state this run's noise — a deviation), known ids, particle counts
1, 2, 5, ..., 5000 (log-spaced; the thesis: 20 counts from 1 to 5000). *Knee*: the
smallest count from which on every larger count's mean RMSE lies within 10 % of the
5000-particle RMSE, with a 95 % bootstrap interval over seeds; "A's knee below B's" is
judged by the paired bootstrap of log(knee_A / knee_B). Seeds: 10 per filter — the knee
is a property of a seed's whole curve (12 counts, about 9 CPU-minutes for FastSLAM 1.0,
half of it the 5000-particle run at ≈4.6 min), so the curve is the configuration under the
rule (>= 10 seeds where a run costs over a CPU-minute). The thesis' run-time claim of
Fig. 5.14 is not recoverable from the text (its curves are lost in extraction): run time
per step vs N is shown, not judged. Deviation for compute: no iSAM2 yardstick at full
size (no claim reads it). It recovers every landmark's marginal covariance at every scan,
so its cost grows with the square of the steps: on this road 3,000 of the 23,660 steps
took 56 s and 6,000 took 220 s (one core, 2026-12-17), about a CPU-hour a run by
extrapolation, ten CPU-hours for its seeds.

Run times come from two machines: FastSLAM 1.0/2.0, HybridSLAM and UHS's first six
1-particle runs were made on 2026-12-15, the rest of UHS's curve from 2026-12-18 on a
machine about three times slower for the same code (UHS with one particle, seeds 0-5
and 6-9: 18 s a run on the first, 53-63 s on the second). The run-time figure therefore
compares UHS with the other filters across machines; the RMSE does not depend on it.
"""

LOOP_SIZE_NOTES = """\
Set-up (thesis §5.2.2): one loop through a square field of `area` m² with 1 landmark per
m² at random points (the thesis: 100 landmarks in 100 m², +100 per +100 m²), none within
2.5 m of the road, 100 particles, known ids; a 4-m 180° laser (not stated by the thesis;
about 25 landmarks in view). Deviation: the areas start at 600 m², since the car's 20-m
turning circle does not fit the thesis' 100-500 m² fields; so the thesis' FastSLAM and HS
thresholds (200 and 500 m²) lie below the smallest area run here, and "consistent up to"
can be compared with them only as "already inconsistent at 600 m²" or not. Consistency:
the N-run average NEES inside its two-sided 95 % band on >= 90 % of steps; HS and UHS are
also run without the small-sample spread factor (`spread_correction=False`, see the
preamble).

Diagnosis (30 seeds): no filter reaches the 90 % at any area, the iSAM2 smoother neither
(41 % of steps in band at 600 m², 86 % at 1000, 97 % at 1200, 42 % at 2000 m²); UHS's
share follows the smoother's (37 / 83 / 81 / 42 %) and lies above HS's (28-62 %) and far
above FastSLAM's (2-21 %) at every area. So the ordering the thesis claims is there, but
the 30-run band (narrower than a 10-run one: with 10 seeds UHS was consistent up to
1200 m²) finds every estimator over-confident in this field — a 4-m laser among ~25
landmarks in view, where the linearised bearing-range factors of the smoother are off too.
"""

MAP_NOTES = """\
Set-up (thesis §5.3): the domestic map (a 50 x 50 m room whose walls and central block are
landmarks about 1 m apart, 20-m laser, 1.5 m/s) and the few-landmark clusters of Fig. 5.23
(6 groups of 3 beside a 40 x 30 m loop, 10-m laser); every filter with known ids, 300
particles. The thesis' banana-shaped single-landmark figure (Fig. 5.22) is the unscented
transform against linearisation, tested in the suite against Monte Carlo
(`tests/test_models.py`, `tests/test_gaussian_filters.py`), not a run here. Deviation: the
thesis' domestic noise is not stated; the default noise is used. iSAM2 runs on the
clusters only: on the domestic map one iSAM2 run had not finished after 13 CPU-minutes
(it recovers every landmark's marginal covariance at every scan, and the map holds
hundreds), so 30 seeds would have cost this run's budget several CPU-hours; the domestic
configurations have no smoother ratio.

Diagnosis of the domestic figure (30 seeds): no filter is near the thesis' ≈0.35 m /
≈0.02 rad because every filter is about five times more accurate here — EKF/UKF-SLAM
0.060 m / 0.0034 rad, FastSLAM 1.0 0.070 m, HybridSLAM 0.071 m, UHS 0.067 m / 0.0046 rad
(dead reckoning 0.70 m). The figure is the set-up's (noise, a landmark about every metre),
which the thesis does not state, not a property of UHS: its number does not transfer,
and on this map UHS is within 12 % of EKF-SLAM, its map inside its 2σ ellipses as often
(82 % of landmarks, EKF-SLAM 83 %).
"""

DIST_NOTES = """\
Set-up (thesis §5.4): the same 40 x 40 m square route through a uniform 8 x 8 grid of 64
landmarks 10 m apart and through 64 landmarks at random in an 80 x 80 m square (at least
3 m from the route); unknown association for every filter (ML for FastSLAM 1.0/2.0, NN for
the hybrids' fusion and for EKF-SLAM without track management), 100 particles. The
thesis' figures concern one landmark's estimates (±0.30 m, ±0.40 m; Fig. 5.41's share of
estimates outside an EKF 2σ threshold, with 3000 particles); here they are read over the
whole map — the map RMSE, and the share of mapped landmarks whose truth lies outside their
2σ ellipse — a deviation named here. "Ambiguity does not grow exponentially" is not
operational as stated and is not judged.

Diagnosis (30 seeds): as on the domestic map, every filter is more accurate than the
thesis' figures — map RMSE (uniform / random) EKF-SLAM 0.150 / 0.177 m, HybridSLAM
0.159 / 0.159 m, UHS 0.160 / 0.163 m, FastSLAM 1.0 0.238 / 0.244 m — so the ±0.30 / ±0.40 m
are the thesis' (unstated) noise and spacing, not a property of UHS; and the two fields
differ by under 0.03 m for every filter, where the thesis' differ by 0.10 m. Outside 2σ:
FastSLAM 1.0/2.0 93-96 % (the over-confidence of FastSLAM's per-particle maps, as on
Victoria Park, docs/real_data_diagnosis.md), HybridSLAM 23-25 %, UHS 21-22 %, EKF-SLAM
24-25 %.
"""

DOUBLE_NOTES = """\
Set-up (thesis §5.4.2.2): two counter-clockwise laps of an 80 x 80 m loop (94 landmarks,
30-m laser, 3.5 m/s), known ids; UHS and FastSLAM 1.0/2.0 with 500 particles, EKF/UKF-
SLAM, iSAM2. "EKF fails" is read as: EKF-SLAM not consistent, or its RMSE above UHS's
(paired). Deviation: the thesis' map (Fig. 5.46: an inner loop, landmarks not uniform)
survives only as a figure; here one square loop driven twice, landmarks at random 3-10 m
from it. Its "process time ≈2800 s" is read as computation time (at 3.5 m/s it would
be 9.8 km, some 30 laps).

Diagnosis of UHS's inconsistency (the 30 runs' traces by lap, and
`examples/07_double_loop_consistency.py` on seeds 0-9, its output in
`double_loop_diagnosis.txt`): UHS's average NEES is in its band on 74 % of lap 1's steps
and 8 % of lap 2's (EKF-SLAM 97 % and 89 %, UKF-SLAM 97 % and 90 %); the excess is in the
position (lap 2: 3.58 against 2 dof; heading 1.45 against 1). In lap 2 UHS's position
sigma shrinks from 0.355 to 0.257 m while its error stays (0.437 to 0.418 m; EKF-SLAM's
error 0.385 to 0.330 m for a sigma 0.355 to 0.285 m). Not the particles or the
small-sample factor: each submap's moment-matched Gaussian is consistent against the
truth relative to its true origin (NEES per dof 0.99 over 410 submaps of lap 1, 1.00
over 420 of lap 2; without the factor 1.01 and 1.02). Nor the map's shape: the global
map's joint NEES per dof stays 0.95-1.06. It is the map's common mode — the whole map
offset from the truth together with the robot, which no observation of the map can
correct: the NEES (2 dof) of the map's mean offset grows with the fusions from 2.3 to 5.9
at the end of lap 1 and on to 9.0 through lap 2, where no landmark is new, and the share
of landmarks inside their own 2σ ellipse falls from 95 % to 55 %; the robot, localised
against that map, inherits it. HybridSLAM with UHS's specification does the same
(offset NEES 2.2, 4.9, 8.2; 65 % inside 2σ), EKF-SLAM less and levelling off in lap 2
(2.3, 3.6, 4.2; 76 %). This is the signature of a map update linearised at the current
estimate gaining information along an unobservable direction (the known EKF-SLAM
inconsistency); the hybrids apply it at every fusion to every re-observed landmark at
once, and accumulate about twice EKF-SLAM's. Not tested: a fusion with first-estimate
Jacobians or an observability constraint (a change to the algorithm, not the thesis').
"""


EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (
    Experiment("gaussian_vs_nongaussian", "5.1.1",
               "every filter under Gaussian vs exponential/Gaussian mixture noise, told the "
               "nominal Gaussian or the true noise",
               _gauss_specs, notes=GAUSS_NOTES, runs=30, claims=
               (Claim("EKF-SLAM is fragile under non-Gaussian (exponential + Gaussian) noise "
                      "when it assumes Gaussian noise", _judge_gauss_ekf,
                      needs=("ekf/gaussian", "ekf/mixture/nominal")),
                Claim("UHS copes with the non-Gaussian noise better than EKF/UKF-SLAM, every "
                      "filter told the true noise", _judge_gauss_equal("true"),
                      needs=tuple(f"{f}/mixture/true" for f in ("uhs", "ekf", "ukf"))),
                Claim("UHS copes with the non-Gaussian noise better than EKF/UKF-SLAM, every "
                      "filter told the nominal Gaussian", _judge_gauss_equal("nominal"),
                      needs=tuple(f"{f}/mixture/nominal" for f in ("uhs", "ekf", "ukf"))))),
    Experiment("nearby_landmarks", "5.1.2",
               "the whole corridor of nearby landmarks under the thesis' non-Gaussian noise "
               "(every filter told the true noise): FastSLAM 1.0/2.0 with 100 and 1000 "
               "particles, HS and UHS with 100, EKF-SLAM; unknown association for every "
               "filter (FastSLAM 2.0 with 100 only, for compute), and known ids for every "
               "filter", _nearby_specs, notes=NEARBY_NOTES,
               claims=(_nearby_claim("§5.1.2: UHS with 100 particles matches FastSLAM with "
                                     "1000, and EKF-SLAM with unknown association fails "
                                     "(every filter with unknown association)", "unknown"),
                       _nearby_claim("the same with known ids for every filter (the "
                                     "association removed from the comparison)", "known"))),
    Experiment("noise_mismatch", "5.1.3",
               "the whole dense road, zero motion noise / 0.1 m laser and the reverse",
               _mismatch_specs, notes=MISMATCH_NOTES, claims=
               (Claim("§5.1.3: UHS copes with both noise extremes better than FastSLAM with "
                      "the same particles (200)", _judge_mismatch, needs=MISMATCH_NEEDS),
                Claim("§5.1.3: UHS with 200 particles matches FastSLAM with 5000 (within "
                      "10 %)", _judge_mismatch_large, needs=MISMATCH_LARGE_NEEDS))),
    Experiment("particle_sweep", "5.1.4",
               "RMSE and run time vs particles (1-5000) on the dense road (Figs 5.13-5.14)",
               _sweep_specs, notes=SWEEP_NOTES, claims=
               (Claim("§5.1.4: the RMSE starts growing as particles fall at ≈350 for UHS, "
                      "≈700 for HS, ≈1000 for FastSLAM — UHS's knee below HS's and "
                      "FastSLAM's", _judge_sweep, needs=SWEEP_NEEDS),
                Claim("§5.1.4: HS's knee (≈700) below FastSLAM's (≈1000)", _judge_sweep_hs,
                      needs=("hybrid/", "fastslam1/")))),
    Experiment("loop_closing", "5.2.1", "loop closing: NEES/NIS and sigma bounds over time",
               _loop_specs, runs=30,
               claims=(Claim("§5.2.1: UHS stays consistent through loop closure (NEES and "
                             "NIS, Figs 5.18-5.19)", _judge_loop, needs=("uhs/200",)),)),
    Experiment("loop_size", "5.2.2",
               "consistency vs loop area at 1 landmark per m² (Fig. 5.21), 100 particles",
               _loop_size_specs, notes=LOOP_SIZE_NOTES, runs=30, claims=
               (Claim("§5.2.2: UHS stays consistent up to 1000 m², HS to 500 m², FastSLAM to "
                      "200 m² — UHS up to a larger area than HS and FastSLAM",
                      _judge_loop_size, needs=tuple(f for f, _, _ in LOOP_FILTERS)),
                Claim("Fig. 5.21: UHS's position RMSE is below FastSLAM's at every area",
                      _judge_loop_size_rmse, needs=("uhs", "fastslam1")))),
    Experiment("loop_size_extension", "5.2.2 (extension)",
               "the project's extension: square loops of 60-200 m side at a fixed landmark "
               "density per metre of route", _loop_extension_specs, runs=30, claims=
               (Claim("UHS stays consistent up to larger loops than HybridSLAM and FastSLAM "
                      "(the project's extension of §5.2.2)", _judge_loop_extension,
                      needs=tuple(f for f, _, _ in LOOP_FILTERS)),)),
    Experiment("map_evolution", "5.3",
               "the domestic map and the few-landmark clusters, every filter (300 "
               "particles), known ids", _map_specs, notes=MAP_NOTES, runs=30,
               claims=(Claim("§5.3: on the domestic map UHS with 300 particles reaches an RMSE of "
                      "≈0.35 m and ≈0.02 rad", _judge_domestic,
                      needs=("domestic/uhs",)),
                Claim("§5.3 (Fig. 5.23): with a few clustered landmarks UHS is more accurate "
                      "than EKF/UKF-SLAM, FastSLAM and HS", _judge_clusters,
                      needs=tuple(f"clusters/{f}" for f in
                                  ("uhs", "ekf", "ukf", "fastslam1", "hybrid"))))),
    Experiment("landmark_distribution", "5.4", "uniform vs random landmark fields, unknown "
               "association for every filter", _dist_specs, notes=DIST_NOTES, runs=30,
               claims=(Claim("§5.4.1-5.4.2: UHS estimates landmarks within ≈±0.30 m on the uniform "
                      "field and ≈±0.40 m on the random one", _judge_dist_errors,
                      needs=("uniform/uhs", "random/uhs")),
                Claim("Fig. 5.41: about 60 % (FastSLAM), 30 % (HS) and 15 % (UHS) of the "
                      "estimates lie outside the 2σ threshold — UHS below HS below FastSLAM",
                      _judge_dist_ambiguity, needs=tuple(
                          f"random/{f}" for f in ("fastslam1", "fastslam2", "hybrid", "uhs"))))),
    Experiment("double_loop", "5.4.2.2", "double loop: UHS and FastSLAM with 500 particles, "
               "EKF/UKF-SLAM", _double_specs, notes=DOUBLE_NOTES, runs=30,
               claims=(Claim("§5.4.2.2: UHS (500 particles) stays consistent through the "
                             "double loop with an RMSE of ≈0.3 m and ≈0.02 rad, and EKF-SLAM "
                             "fails", _judge_double, needs=("uhs/500", "ekf")),)),
    Experiment("real_acfr", "—", "every filter on the ACFR car park (known and unknown "
               "association), against kinematic GPS and surveyed beacons", _real_acfr_specs,
               notes=ACFR_NOTES, claims=(
                   Claim("SLAM on real car data stays within a metre of GPS, far below dead "
                      "reckoning", _against_dead_reckoning("ukf/known", "UKF-SLAM", 0.5, 1.0)),
                Claim("known ids: HybridSLAM and UHS at most 1.05x the better of EKF/UKF-SLAM "
                      "(#14's target)", _within_factor(("hybrid/known", "uhs/known"),
                                                       ("ekf/known", "ukf/known"), 1.05)),
                Claim("unknown association: HybridSLAM and UHS at most 1.05x the better of "
                      "EKF/UKF-SLAM (#14's target)",
                      _within_factor(("hybrid/unknown", "uhs/unknown"),
                                     ("ekf/unknown", "ukf/unknown"), 1.05)),
                Claim("raw odometry and the shared white Q (the diagnosis' baseline): known "
                      "ids, HybridSLAM and UHS at most 1.05x the better of EKF/UKF-SLAM",
                      _within_factor(("hybrid/known/raw", "uhs/known/raw"),
                                     ("ekf/known/raw", "ukf/known/raw"), 1.05)))),
    Experiment("real_victoria_park", "—", "Victoria Park, unknown association, RMSE against "
               "GPS at GPS times (dropouts and jumps skipped) and NIS", _real_vp_specs,
               notes=VP_NOTES, claims=(
                   Claim("SLAM keeps the Victoria Park track far below dead reckoning",
                      _against_dead_reckoning("ekf/nn", "EKF-SLAM", 0.2)),
                Claim("HybridSLAM and UHS at most 1.1x EKF-SLAM's RMSE (#14's target)",
                      _within_factor(("hybrid/nn/100", "uhs/nn/100"), ("ekf/nn",), 1.1)),
                Claim("FastSLAM 2.0 with 100 particles under 2x EKF-SLAM's RMSE (#14's "
                      "target)", _within_factor(("fastslam2/ml/100",), ("ekf/nn",), 2.0)))),
)}
