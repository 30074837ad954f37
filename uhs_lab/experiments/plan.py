"""What is left to compute: the runs of an experiment that this code has not stored yet,
and their CPU time estimated from earlier runs (``python -m uhs_lab experiment --plan``).

A study too big for one sitting (the thesis' corridor is about 40 CPU-hours on two cores)
is run in pieces; the plan says which configurations, and which claims, still wait, and
roughly what they cost, before a core is spent. It reads the store and the committed
``results.csv`` and writes nothing.

The estimate of a missing run is, in order: the run time of the same spec stored by
another code version (a recomputation after a change), else the mean run time of the
stored runs of its label, else unknown. Run times are wall seconds on one core of the
machine that made them; on a shared machine they vary by a factor of about two.
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uhs_lab.experiments.runner import RunSpec
from uhs_lab.experiments.store import code_version
from uhs_lab.experiments.sweep import read_table


@dataclass(frozen=True)
class LabelPlan:
    """One configuration: its planned and missing runs, and their estimated cost [s]
    (``estimated``: how many of the missing runs have an estimate)."""

    label: str
    planned: int
    missing: int
    seconds: float
    estimated: int


@dataclass(frozen=True)
class ExperimentPlan:
    """The configurations of one experiment (spec order) and the claims' waits:
    ``claims`` maps a claim's text to the labels with runs missing that it reads,
    ``parts`` a claim made of parts to its parts' (text to labels) likewise;
    ``reuse_stale``: runs of other code versions count as stored."""

    name: str
    code: str
    labels: tuple[LabelPlan, ...]
    claims: dict[str, tuple[str, ...]] = field(default_factory=dict)
    parts: dict[str, dict[str, tuple[str, ...]]] = field(default_factory=dict)
    reuse_stale: bool = False

    @property
    def missing(self) -> int:
        return sum(lp.missing for lp in self.labels)

    @property
    def seconds(self) -> float:
        return sum(lp.seconds for lp in self.labels)

    def claim_cost(self, text: str) -> tuple[int, float]:
        """Missing runs and estimated seconds of the configurations ``text`` waits for."""
        return self.cost(self.claims[text])

    def cost(self, labels: tuple[str, ...]) -> tuple[int, float]:
        """Missing runs and estimated seconds of the configurations ``labels``."""
        waits = [lp for lp in self.labels if lp.label in labels]
        return sum(lp.missing for lp in waits), sum(lp.seconds for lp in waits)

    def blind(self, labels: tuple[str, ...]) -> int:
        """How many missing runs of ``labels`` have no estimate."""
        return sum(lp.missing - lp.estimated for lp in self.labels if lp.label in labels)


def known_rows(out: str | Path) -> list[dict[str, Any]]:
    """Every run row in ``out``: the store's entries and the committed table's rows (a
    fresh clone has only the latter), any code version, one per entry."""
    out = Path(out)
    rows: dict[str, dict[str, Any]] = {}
    if (out / "results.csv").exists():
        for r in read_table(out):
            rows[str(r.get("entry") or r["key"])] = r
    for path in sorted((out / "runs").glob("*.json")) if (out / "runs").is_dir() else ():
        try:
            r = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError):
            continue  # the store moves a corrupt entry aside when it reads it
        if isinstance(r, dict) and "key" in r:
            rows[path.stem] = r
    return list(rows.values())


def plan_experiment(name: str, specs: list[RunSpec], out: str | Path, claims=(),
                    code: str | None = None, reuse_stale: bool = False) -> ExperimentPlan:
    """The plan of experiment ``name`` over its ``specs`` against the runs in ``out``:
    a spec is missing unless ``code`` (default: this code) stored it without failing —
    or, with ``reuse_stale``, any code version did (what a ``--reuse-stale`` runner
    computes).
    ``claims``: the experiment's :class:`~uhs_lab.experiments.claims.Claim` s (those
    reading none of the specs' labels are left out)."""
    code = code or code_version()
    by_key: dict[str, list[dict]] = defaultdict(list)
    by_label: dict[str, list[float]] = defaultdict(list)
    for r in known_rows(out):
        by_key[str(r["key"])].append(r)
        if r.get("experiment") == name and r.get("run_seconds") is not None:
            by_label[str(r.get("label"))].append(float(r["run_seconds"]))
    totals: dict[str, list[float]] = {}
    for s in specs:
        t = totals.setdefault(s.label, [0, 0, 0.0, 0])  # planned, missing, seconds, est.
        t[0] += 1
        stored = by_key.get(s.key(), [])
        if any(r.get("status") == "ok" and (reuse_stale or r.get("code_version") == code)
               for r in stored):
            continue
        t[1] += 1
        earlier = [float(r["run_seconds"]) for r in stored if r.get("run_seconds") is not None]
        same_label = by_label.get(s.label)
        if earlier:
            t[2] += max(earlier)
        elif same_label:
            t[2] += sum(same_label) / len(same_label)
        else:
            continue
        t[3] += 1
    labels = tuple(LabelPlan(lab, int(p), int(m), float(sec), int(e))
                   for lab, (p, m, sec, e) in totals.items())
    waiting = [lp.label for lp in labels if lp.missing]
    # a claim that reads none of the planned labels (excluded by --only) is not listed
    claims = [c for c in claims if c.reads(totals)]
    return ExperimentPlan(name, code, labels,
                          {c.text: tuple(c.reads(waiting)) for c in claims},
                          {c.text: {p.text: tuple(p.reads(waiting)) for p in c.parts}
                           for c in claims if c.parts}, reuse_stale)


def _hours(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} CPU-h"
    return f"{seconds / 60:.0f} CPU-min" if seconds >= 60 else f"{seconds:.0f} CPU-s"


def plan_text(p: ExperimentPlan) -> str:
    """The plan as the CLI prints it: a line per configuration with runs missing, then
    what each claim waits for."""
    planned = sum(lp.planned for lp in p.labels)
    by = "by this code or reused from earlier code" if p.reuse_stale else "by this code"
    if not p.missing:
        return f"{p.name}: all {planned} planned runs stored {by} ({p.code})"
    unknown = sum(lp.missing - lp.estimated for lp in p.labels)
    cost = "cost unknown (no earlier run to estimate from)" if unknown == p.missing else \
        f"about {_hours(p.seconds)}" + (
            f" (+ {unknown} runs with no earlier run to estimate from)" if unknown else "")
    reused = ", runs of earlier code reused" if p.reuse_stale else ""
    lines = [f"{p.name}: {p.missing} of {planned} planned runs to compute with this code "
             f"({p.code}{reused}), {cost}"]
    width = max(len(lp.label) for lp in p.labels)
    for lp in p.labels:
        if lp.missing:
            cost = "?" if not lp.estimated else _hours(lp.seconds) + (
                "" if lp.estimated == lp.missing else
                f" + {lp.missing - lp.estimated} runs not estimated")
            lines.append(f"  {lp.label:<{width}}  {lp.missing:4d} of {lp.planned:<4d} {cost}")
    for text, waits in p.claims.items():
        lines.append(f"  claim: {text}\n    " + (
            f"waits for {_waits_text(p, waits)}" if waits else f"its runs stored {by}"))
        if waits and text in p.parts:
            lines.append("    decided as soon as a part whose runs are complete does not "
                         "hold; by part:")
            lines += [f"      {part}: " + (f"waits for {_waits_text(p, w)}" if w else "complete")
                      for part, w in p.parts[text].items()]
    return "\n".join(lines)


def _waits_text(p: ExperimentPlan, waits: tuple[str, ...]) -> str:
    n, sec = p.cost(waits)
    blind = p.blind(waits)
    cost = "cost unknown" if blind == n else \
        f"about {_hours(sec)}" + (f" + {blind} runs not estimated" if blind else "")
    return f"{n} runs of {len(waits)} configurations, {cost}"
