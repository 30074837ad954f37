"""Configuration labels: :class:`Config` makes every label of a study, and
:func:`label_matches` is the one rule by which a label prefix names configurations.

A label is the ``/``-joined name of a configuration in the results table
(``known/fastslam1/1000``, ``uhs/600/nospread``). Studies declare each configuration once
as a :class:`Config` and use the object in their specs, their judges and their claims'
``needs``, so a label is never spelled twice and a typo is a ``NameError``, not a claim
that silently reads no runs.
"""

from __future__ import annotations

from dataclasses import dataclass


def _parts(name: str, value) -> tuple[str, ...]:
    value = (value,) if isinstance(value, str) else tuple(value)
    bad = [p for p in value if not isinstance(p, str) or not p or "/" in p]
    if bad:
        raise ValueError(f"{name} must be non-empty strings without '/', got {bad!r}")
    return value


@dataclass(frozen=True)
class Config:
    """One configuration of a study: its filter and the settings that tell it apart.

    ``label`` is ``group / filter / setting / count / variant`` (empty parts left out):
    ``group`` names the world before the filter (``known``, ``zero_motion``,
    ``domestic``), ``setting`` what follows it (``mixture/nominal``, ``nn``, ``600``),
    ``count`` the particle count where the label shows it, ``variant`` an ablation after
    it (``nospread``, ``raw``, ``fastslam1-local``).

    >>> Config("fastslam1", 1000, group="known").label
    'known/fastslam1/1000'
    >>> Config("uhs", setting="600", variant="nospread").label
    'uhs/600/nospread'
    """

    filter: str
    count: int | None = None
    group: tuple[str, ...] | str = ()
    setting: tuple[str, ...] | str = ()
    variant: tuple[str, ...] | str = ()

    def __post_init__(self) -> None:
        _parts("filter", self.filter)
        for name in ("group", "setting", "variant"):
            object.__setattr__(self, name, _parts(name, getattr(self, name)))
        if self.count is not None and (isinstance(self.count, bool) or
                                       not isinstance(self.count, int) or self.count < 1):
            raise ValueError(f"count must be an integer >= 1 or None, got {self.count!r}")

    @property
    def label(self) -> str:
        count = () if self.count is None else (str(self.count),)
        return "/".join((*self.group, self.filter, *self.setting, *count, *self.variant))

    def __str__(self) -> str:
        return self.label


def label_matches(label: str, prefix: str) -> bool:
    """Whether ``prefix`` names the leading ``/``-separated parts of ``label`` whole:
    ``known/fastslam1/100`` matches itself and ``known/fastslam1/100/nospread``, not
    ``known/fastslam1/1000``; ``uhs`` and ``uhs/`` match ``uhs/60``, not ``uhsx``.

    >>> label_matches("known/fastslam1/100/nospread", "known/fastslam1/100")
    True
    >>> label_matches("known/fastslam1/1000", "known/fastslam1/100")
    False
    """
    head = str(prefix).rstrip("/")
    return bool(head) and (label == head or label.startswith(head + "/"))
