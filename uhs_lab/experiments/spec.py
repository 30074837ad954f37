"""What one run of an experiment is: :class:`RunSpec`, with its typed parts
:class:`NoiseSpec` (a world's noise model as plain data) and :class:`Replay` (a recorded
dataset instead of a simulated world).

A spec is plain, picklable data (it travels to process-pool and Ray workers) and names its
run by :meth:`RunSpec.key`, the first half of a results-store entry's name. The key is a
hash of the spec's *legacy dict* (:meth:`RunSpec.legacy_dict`): the untyped form in which
the stored runs were first keyed, so typed specs find every run stored before them.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from uhs_gym.models.noise import Gaussian, Mixture, NoiseModel, StudentT

NOISE_KINDS = ("gaussian", "mixture", "student_t")
MATCHED = ("nominal", "true")
SCALES = ("small", "full")
ID_MODES = ("known", "unknown")
ODOMETRY = ("raw", "calibrated")


def _floats(name: str, value) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of numbers, got {value!r}") from None
    if not out or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must hold finite numbers, got {value!r}")
    return out


@dataclass(frozen=True)
class NoiseSpec:
    """A noise model of :mod:`uhs_gym.models.noise` as data: ``kind`` ``"gaussian"``
    (``sigma``), ``"mixture"`` (``sigma``, ``weight``, ``exp_scale``, ``symmetric``) or
    ``"student_t"`` (``sigma``, ``dof``); ``sigma`` and ``exp_scale`` per component, in
    the quantity's units (m/s and rad for motion, m and rad for the laser)."""

    kind: str
    sigma: tuple[float, ...]
    weight: float | None = None
    exp_scale: tuple[float, ...] | None = None
    symmetric: bool | None = None
    dof: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in NOISE_KINDS:
            raise ValueError(f"kind must be one of {list(NOISE_KINDS)}, got {self.kind!r}")
        object.__setattr__(self, "sigma", _floats("sigma", self.sigma))
        if self.exp_scale is not None:
            object.__setattr__(self, "exp_scale", _floats("exp_scale", self.exp_scale))
        allowed = {"gaussian": (), "mixture": ("weight", "exp_scale", "symmetric"),
                   "student_t": ("dof",)}[self.kind]
        extra = [n for n in ("weight", "exp_scale", "symmetric", "dof")
                 if getattr(self, n) is not None and n not in allowed]
        if extra:
            raise ValueError(f"{', '.join(extra)} do not apply to kind={self.kind!r} "
                             f"(it takes sigma{''.join(', ' + a for a in allowed)})")
        self.build()  # the model's own checks, now rather than in a worker

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> NoiseSpec:
        """From the untyped form ``{"kind": ..., "sigma": [...], ...}``."""
        unknown = set(d) - {"kind", "sigma", "weight", "exp_scale", "symmetric", "dof"}
        if unknown:
            raise ValueError(f"noise spec keys must be among kind, sigma, weight, exp_scale, "
                             f"symmetric, dof; got {sorted(unknown)}")
        return cls(**{"kind": "gaussian", **d})

    def as_dict(self) -> dict[str, Any]:
        """The untyped form (lists, only the fields that are set): part of the legacy key."""
        out: dict[str, Any] = {"kind": self.kind, "sigma": list(self.sigma)}
        for name in ("weight", "exp_scale", "symmetric", "dof"):
            v = getattr(self, name)
            if v is not None:
                out[name] = list(v) if isinstance(v, tuple) else v
        return out

    def build(self) -> NoiseModel:
        """The :class:`~uhs_gym.models.noise.NoiseModel`."""
        kw = {k: v for k, v in self.as_dict().items() if k != "kind"}
        return {"gaussian": Gaussian, "mixture": Mixture, "student_t": StudentT}[self.kind](**kw)


@dataclass(frozen=True)
class Replay:
    """A recorded dataset replayed through a filter (instead of a simulated world).

    ``ids``: the filter is given the data's landmark ids (``"known"``) or not
    (``"unknown"``: the filter's own association). ``odometry``: ``"raw"`` (as recorded),
    ``"calibrated"`` (one shared correction, :func:`uhs_gym.calibration.calibrate_odometry`,
    whose motion noise replaces the filter's) or ``None`` (as recorded, and not a table
    column). ``max_range`` / ``min_range`` [m]: detections kept; ``duration`` [s]: of data
    from the run's start (``None``: all of it).
    """

    dataset: str
    ids: str = "known"
    odometry: str | None = None
    max_range: float | None = None
    min_range: float | None = None
    duration: float | None = None

    def __post_init__(self) -> None:
        if self.ids not in ID_MODES:
            raise ValueError(f"ids must be one of {list(ID_MODES)}, got {self.ids!r}")
        if self.odometry is not None and self.odometry not in ODOMETRY:
            raise ValueError(f"odometry must be one of {list(ODOMETRY)} or None, got "
                             f"{self.odometry!r}")
        for name in ("max_range", "min_range", "duration"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0 or None, got {v!r}")

    def columns(self) -> dict[str, Any]:
        """The table columns of the replay (``association`` is the ids mode)."""
        out: dict[str, Any] = {"association": self.ids}
        for name in ("odometry", "max_range", "min_range"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        out["duration"] = self.duration
        return out


#: identity columns of a table row (tags may not reuse them)
IDENTITY = ("key", "experiment", "label", "scenario", "filter", "seed", "n_particles")


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """One run: where (a scenario preset, or a recorded dataset's :class:`Replay`), with
    which filter and options, and which seed.

    ``scenario_kwargs`` / ``env_kwargs``: the preset's and ``gym.make``'s keyword
    arguments (plain data); ``motion_noise`` / ``sensor_noise``: the world's noise
    (:class:`NoiseSpec`); ``filter_options``: :func:`filters.make`'s options;
    ``matched``: what the filter is told of the world's noise (``"nominal"``: its Gaussian
    part; ``"true"``: the world's models, see :func:`filters.make`); ``max_steps``: the
    episode's length (``None``: the scenario's); ``scale``: ``"small"`` marks a smoke
    test's run (the report judges no claim on it); ``tags``: the table columns that say
    what the run varies — never read by :func:`~uhs_lab.experiments.runner.execute`.
    """

    experiment: str
    label: str
    filter: str
    seed: int
    scenario: str | None = None
    replay: Replay | None = None
    scenario_kwargs: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    motion_noise: NoiseSpec | None = None
    sensor_noise: NoiseSpec | None = None
    filter_options: dict = field(default_factory=dict)
    n_particles: int | None = None
    matched: str = "nominal"
    max_steps: int | None = None
    scale: str = "full"
    tags: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if (self.scenario is None) == (self.replay is None):
            raise ValueError("a run needs exactly one of scenario (a simulated world) and "
                             f"replay (a recorded dataset), got scenario={self.scenario!r}, "
                             f"replay={self.replay!r}")
        if self.matched not in MATCHED:
            raise ValueError(f"matched must be one of {list(MATCHED)}, got {self.matched!r}")
        if self.scale not in SCALES:
            raise ValueError(f"scale must be one of {list(SCALES)}, got {self.scale!r}")
        if "matched" in self.filter_options:
            raise ValueError("filter_options['matched'] is not a filter option: pass "
                             "RunSpec(matched=...)")
        noisy = {"motion_noise", "sensor_noise"} & set(self.env_kwargs)
        if noisy:
            raise ValueError(f"env_kwargs {sorted(noisy)}: pass RunSpec(motion_noise=, "
                             "sensor_noise=) as NoiseSpec")
        own = {"scale"} | (set(self.replay.columns()) if self.replay is not None else set())
        clash = (set(IDENTITY) | own) & set(self.tags)
        if clash:
            raise ValueError(f"tags {sorted(clash)} name columns the spec fills itself")
        if self.replay is not None and (self.scenario_kwargs or self.env_kwargs
                                        or self.motion_noise or self.sensor_noise
                                        or self.max_steps is not None):
            raise ValueError("a replay takes no scenario_kwargs, env_kwargs, noise or "
                             "max_steps (the data decide them)")

    @property
    def scenario_name(self) -> str:
        """The ``scenario`` column: the preset, or ``dataset:NAME`` for a replay."""
        return self.scenario if self.replay is None else f"dataset:{self.replay.dataset}"

    def columns(self) -> dict[str, Any]:
        """The table columns beyond the identity: the tags, the replay's, the scale's."""
        out = dict(self.tags)
        if self.replay is not None:
            out.update(self.replay.columns())
        if self.scale == "small":
            out["scale"] = "small"
        return out

    def identity(self) -> dict[str, Any]:
        """The columns that say which run a table row is."""
        return {"key": self.key(), "experiment": self.experiment, "label": self.label,
                "scenario": self.scenario_name, "filter": self.filter, "seed": self.seed,
                "n_particles": self.n_particles, **self.columns()}

    def legacy_dict(self) -> dict[str, Any]:
        """The spec in its untyped form (noise models and ``matched`` inside the option
        dicts, replay and tags as ``params``), from which :meth:`key` is computed."""
        env = dict(self.env_kwargs)
        for name in ("motion_noise", "sensor_noise"):
            if getattr(self, name) is not None:
                env[name] = getattr(self, name).as_dict()
        options = dict(self.filter_options)
        if self.matched != "nominal":
            options["matched"] = self.matched
        return {"experiment": self.experiment, "label": self.label,
                "scenario": self.scenario_name, "filter": self.filter, "seed": self.seed,
                "scenario_kwargs": dict(self.scenario_kwargs), "env_kwargs": env,
                "filter_options": options, "n_particles": self.n_particles,
                "max_steps": self.max_steps, "params": self.columns()}

    def key(self) -> str:
        """The run's name in a results store (16 hex digits)."""
        text = json.dumps(self.legacy_dict(), sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:16]
