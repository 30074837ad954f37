"""The filter registry: build any SLAM filter by name, optionally matched to an env.

    >>> import filters
    >>> filters.available()[:4]
    ['ekf', 'ukf', 'fastslam1', 'fastslam2']
    >>> f = filters.make("ukf", sigma_points="cdkf")
    >>> type(f).__name__
    'UKFSLAM'

With an ``env`` (a ``CarLikeSLAM-v0``, possibly wrapped) the filter gets the env's
vehicle, noise covariances matched to the world's (:func:`matched_noise_covs`) and the
laser's footprint (``max_range``, ``fov_deg`` and ``max_detections``, for the filters that
take them); every one of these is overridden by an explicit option.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import inspect
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from filters.base import SLAMFilter

#: name -> "module:ClassName" of the built-in filters (imported when made)
_BUILTIN: dict[str, str] = {
    "ekf": "filters.ekf:EKFSLAM",
    "ukf": "filters.ukf:UKFSLAM",
    "fastslam1": "filters.fastslam:FastSLAM1",
    "fastslam2": "filters.fastslam:FastSLAM2",
    "hybrid": "filters.hybrid:HybridSLAM",
    "uhs": "filters.hybrid:UnscentedHybridSLAM",
    "isam2": "filters.smoothing:ISAM2SLAM",
}
#: the built-in names, installed or not (``isam2`` needs gtsam)
BUILTIN_NAMES: tuple[str, ...] = tuple(_BUILTIN)
#: names whose filter needs an optional package: name -> (module, extra)
_OPTIONAL = {"isam2": ("gtsam", "gtsam")}
_USER: dict[str, Callable[..., SLAMFilter]] = {}



def available() -> list[str]:
    """Names :func:`make` accepts here (``isam2`` only when gtsam is installed)."""
    names = [n for n in _BUILTIN
             if n not in _OPTIONAL or importlib.util.find_spec(_OPTIONAL[n][0]) is not None]
    return names + [n for n in _USER if n not in names]


def register(name: str, factory: Callable[..., SLAMFilter]) -> None:
    """Make a user filter buildable by name (``factory(**options)`` returns a
    :class:`~filters.SLAMFilter`); built-in names cannot be replaced."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    if name in _BUILTIN:
        raise ValueError(f"name {name!r} is a built-in filter; choose another name")
    if not callable(factory):
        raise ValueError(f"factory must be callable, got {factory!r}")
    _USER[name] = factory


def filter_class(name: str) -> Callable[..., SLAMFilter]:
    """The class (or registered factory) behind ``name``."""
    if name in _USER:
        return _USER[name]
    if name not in _BUILTIN:
        raise ValueError(f"filter must be one of {available()}, got {name!r}")
    if name in _OPTIONAL and importlib.util.find_spec(_OPTIONAL[name][0]) is None:
        module, extra = _OPTIONAL[name]
        raise ImportError(f"filter {name!r} needs the optional package {module!r}: "
                          f'pip install -c constraints.txt -e ".[{extra}]"')
    module, cls_name = _BUILTIN[name].split(":")
    return getattr(importlib.import_module(module), cls_name)


def accepted_options(factory: Callable[..., Any]) -> set[str] | None:
    """Keyword options a filter class accepts (following ``**options`` up its bases);
    ``None`` when it takes any keyword."""
    names: set[str] = set()
    chain = factory.__mro__ if inspect.isclass(factory) else (factory,)
    for owner in chain:
        fn = owner.__init__ if inspect.isclass(owner) else owner
        if inspect.isclass(owner) and "__init__" not in owner.__dict__:
            continue
        params = inspect.signature(fn).parameters.values()
        names |= {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            names.discard("self")
            return names
    return None


def matched_noise_covs(env) -> tuple[np.ndarray, np.ndarray]:
    """The filter noise covariances that match the env's world noise (its nominal
    Gaussian part), floored so that a noise-free world still gives a proper filter:
    ``(0.01 m/s, 0.1 deg)`` on odometry and ``(0.01 m, 0.1 deg)`` on the laser.
    Returns ``(Q_u (2, 2), R (2, 2))``."""
    base = env.unwrapped
    q = base.motion_noise.nominal_cov.copy()
    r = base.sensor_noise.nominal_cov.copy()
    q_floor = np.array([0.01**2, math.radians(0.1) ** 2])
    r_floor = np.array([0.01**2, math.radians(0.1) ** 2])
    q[np.diag_indices(2)] = np.maximum(np.diag(q), q_floor)
    r[np.diag_indices(2)] = np.maximum(np.diag(r), r_floor)
    return q, r


def matched_noise_models(env):
    """The env's own noise models (true moments, true densities) with every ``sigma``
    floored as in :func:`matched_noise_covs`, so a noise-free world still gives a proper
    filter. Returns ``(motion model, sensor model)``."""
    base = env.unwrapped
    out = []
    for model, floor in ((base.motion_noise, (0.01, math.radians(0.1))),
                         (base.sensor_noise, (0.01, math.radians(0.1)))):
        sigma = np.maximum(model.sigma, floor)
        out.append(model if np.array_equal(sigma, model.sigma)
                   else dataclasses.replace(model, sigma=sigma))
    return out[0], out[1]


MATCHED = ("nominal", "true")


def merge_options(filter_options: dict | None, **named: Any) -> dict:
    """``filter_options`` (a dict or ``None``) with the settings passed as named arguments
    (those that are not ``None``) added — the one place where a convenience argument such
    as ``n_particles=`` meets the options dict. A setting given both ways with different
    values is a ``ValueError`` naming it; the caller's dict is not changed.

    >>> merge_options({"association": "nn"}, n_particles=50)
    {'association': 'nn', 'n_particles': 50}
    """
    if filter_options is not None and not isinstance(filter_options, dict):
        raise ValueError(f"filter_options must be a dict or None, got "
                         f"{type(filter_options).__name__} {filter_options!r}")
    out = dict(filter_options or {})
    for key, value in named.items():
        if value is None:
            continue
        if key in out and out[key] != value:
            raise ValueError(f"{key} is given twice: {key}={value!r} and "
                             f"filter_options[{key!r}]={out[key]!r}; give it once")
        out[key] = value
    return out


def make(name: str, env=None, matched: str = "nominal", **options: Any) -> SLAMFilter:
    """Build filter ``name`` (one of :func:`available`) with ``options``.

    Args:
        name: ``"ekf"``, ``"ukf"``, ``"fastslam1"``, ``"fastslam2"``, ``"hybrid"``,
            ``"uhs"``, ``"isam2"`` (needs gtsam) or a :func:`register`-ed name.
        env: a ``CarLikeSLAM-v0`` env to match: its vehicle, its noise, the laser's
            ``max_range``, ``fov_deg`` and ``max_detections``.
        matched: how the filter learns the env's noise: ``"nominal"`` — the covariance
            of its Gaussian part (:func:`matched_noise_covs`; a mis-specified model for a
            mixture or Student-t world) — or ``"true"`` — the noise models themselves
            (:func:`matched_noise_models`: true mean and covariance for the Gaussian
            filters, the densities for the particle filters).
        **options: the filter's constructor options; they override the env's values.

    Raises:
        ValueError: unknown name, an option the filter does not take, or
            ``association="known"`` on an env that hides the landmark ids.
        ImportError: ``isam2`` without gtsam (the message names the extra to install).
    """
    if matched not in MATCHED:
        raise ValueError(f"matched must be one of {list(MATCHED)}, got {matched!r}")
    factory = filter_class(name)
    accepted = accepted_options(factory)
    if env is not None:
        base = getattr(env, "unwrapped", env)
        for attr in ("vehicle", "motion_noise", "sensor_noise", "sensor", "expose_ids"):
            if not hasattr(base, attr):
                raise ValueError(f"env must be a CarLikeSLAM-v0 environment (missing {attr!r})")
        if matched == "true":
            qm, rm = matched_noise_models(env)
            if "motion_noise_cov" not in options:
                options.setdefault("motion_noise", qm)
            if "sensor_noise_cov" not in options:
                options.setdefault("sensor_noise", rm)
        else:
            q, r = matched_noise_covs(env)
            if "motion_noise" not in options:
                options.setdefault("motion_noise_cov", q)
            if "sensor_noise" not in options:
                options.setdefault("sensor_noise_cov", r)
        options.setdefault("vehicle", base.vehicle)
        footprint = {"max_range": base.sensor.max_range, "fov_deg": base.sensor.fov_deg,
                     "max_detections": base.max_detections}
        for opt, value in footprint.items():
            if accepted is None or opt in accepted:
                options.setdefault(opt, value)
        if options.get("association", "known") == "known" and not base.expose_ids:
            raise ValueError("association='known' needs expose_ids=True; pass association='nn' "
                             "or 'jcbb' (or 'ml' for particle filters)")
    if accepted is not None:
        unknown = sorted(set(options) - accepted)
        if unknown:
            raise ValueError(f"filter {name!r} does not take option(s) {unknown}; it takes "
                             f"{sorted(accepted)}")
    return factory(**options)
