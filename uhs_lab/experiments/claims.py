"""Claims and experiments: what a study runs and what it says it tests.

An :class:`Experiment` lists its runs (``specs(runs, scale)``) and its :class:`Claim` s; a
claim's ``judge`` turns the results table into a
:class:`~uhs_lab.experiments.verdicts.Judgement`. A claim made of several comparisons
(:func:`all_of`) names each part's configurations, so an interim report can decide it
before the last of them is complete.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Literal

from uhs_lab.experiments.labels import label_matches
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.verdicts import Judge, Judgement, Label, Rows, Verdict, join, label_of


def _needs(needs: Iterable[Label]) -> tuple[str, ...]:
    return tuple(label_of(n) for n in needs)


@dataclass(frozen=True)
class Claim:
    """A claim and how to judge it: ``judge(rows) -> Judgement``; ``needs``: the label
    prefixes its judgement reads, whole parts between ``/`` (:func:`label_matches`;
    configurations or labels; empty: every label of the experiment) — an interim report
    judges it once those configurations are complete. ``parts``: the comparisons of a
    claim made of several (:func:`all_of`), each a claim with its own ``needs``."""

    text: str
    judge: Judge
    needs: tuple[str, ...] = ()
    parts: tuple[Claim, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "needs", _needs(self.needs))

    def reads(self, labels: Iterable[str]) -> list[str]:
        """The ``labels`` this claim's judgement reads (of those given)."""
        return [lab for lab in labels
                if not self.needs or any(label_matches(lab, p) for p in self.needs)]

    def complete_parts(self, incomplete: Iterable[str]) -> list[Claim]:
        """The ``parts`` that read none of the ``incomplete`` labels."""
        incomplete = list(incomplete)
        return [p for p in self.parts if not p.reads(incomplete)]

    def judge_early(self, rows: Rows, incomplete: Iterable[str]) -> Judgement | None:
        """The judgement of a claim made of ``parts`` while some of their configurations
        are ``incomplete``, where the complete ones already decide it: *does not hold*
        when a part whose configurations are all complete does not hold (no run of the
        others can make every part hold), its text naming what it did not wait for.
        ``None`` otherwise, and when a complete part is *not run* (failed runs)."""
        incomplete = list(incomplete)
        waiting = self.reads(incomplete)
        done = self.complete_parts(incomplete)
        if not waiting or not done:
            return None
        judged = [(p.text, p.judge(rows)) for p in done]
        verdicts = [j.verdict for _, j in judged]
        if Verdict.DOES_NOT_HOLD not in verdicts or Verdict.NOT_RUN in verdicts:
            return None
        pending = [p.text for p in self.parts if p not in done]
        return Judgement(f"{join(judged).measured}; decided without {', '.join(pending)} "
                         f"(waits for {', '.join(waiting)}, which cannot make the claim hold)",
                         Verdict.DOES_NOT_HOLD)

    def judged_parts(self, rows: Rows, incomplete: Iterable[str]) -> str:
        """The measured text of the parts whose configurations are complete (``part text:
        measured (verdict)``, joined by semicolons), shown while the claim waits for the
        others; empty for a claim without parts or with none complete."""
        done = self.complete_parts(incomplete)
        if not done or len(done) == len(self.parts):
            return ""
        return join([(p.text, p.judge(rows)) for p in done]).measured


def all_of(text: str, *parts: Claim) -> Claim:
    """A claim that holds when every one of ``parts`` holds and does not hold when any
    does not (:func:`~uhs_lab.experiments.verdicts.combine`); its measured text is the
    parts' (``part text: measured (verdict)``). Each part names its ``needs``, so an
    interim report can decide the claim before the last configuration is complete
    (:meth:`Claim.judge_early`)."""
    if not parts or any(not p.needs for p in parts):
        raise ValueError(f"parts: {len(parts)} given, {sum(not p.needs for p in parts)} "
                         "without needs; all_of needs at least one part, each with needs")

    def judge(rows: Rows) -> Judgement:
        return join([(p.text, p.judge(rows)) for p in parts])

    needs = tuple(dict.fromkeys(n for p in parts for n in p.needs))
    return Claim(text, judge, needs, parts)


#: what an experiment tests: the thesis' claims, the project's extension of them, or the
#: project's own claims on recorded data
Kind = Literal["thesis", "extension", "real_data"]
KINDS = ("thesis", "extension", "real_data")


@dataclass(frozen=True)
class Experiment:
    """A study: ``specs(runs, scale) -> [RunSpec]`` (``runs`` seeds per configuration;
    ``scale`` ``"full"`` or ``"small"``, a smoke test's shortened runs), the ``claims`` it
    tests, ``notes`` (markdown printed under its heading in REPORT.md: set-up, named
    deviations, diagnosis), ``runs`` (seeds per configuration by default: 30 where a run
    costs under a CPU-minute, else 10, the verdict rule's minimum), ``kind`` and the
    thesis ``section`` it reproduces (``None`` for real data)."""

    name: str
    section: str | None
    description: str
    specs: Callable[[int, str], list[RunSpec]]
    claims: tuple[Claim, ...] = field(default_factory=tuple)
    notes: str = ""
    runs: int = 10
    kind: Kind = "thesis"
    #: the table columns (beside the scenario) that a configuration shares with its iSAM2
    #: reference in the report's *RMSE / smoother* column: the world and what the filters
    #: are told of it
    reference_columns: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {list(KINDS)}, got {self.kind!r}")
        if (self.section is None) != (self.kind == "real_data"):
            raise ValueError(f"section: a thesis section for kind {self.kind!r}, None for "
                             f"real data; got {self.section!r}")
