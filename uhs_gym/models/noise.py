"""Noise models for motion (on ``(v_e, alpha)``) and observations (on ``(range, bearing)``).

DESIGN §4 / thesis §5.1.1. Each model is a small frozen object with
``sample(rng, shape) -> array of shape shape + (dim,)`` drawing from a caller-owned
``np.random.Generator`` and ``logpdf(x) -> array of shape x.shape[:-1]``, the log
density of a draw (components are independent). ``nominal_cov`` is the covariance of the
Gaussian part — what a filter is usually told — while ``mean``/``cov`` are the true
moments of the draw, which differ for the biased mixture and the heavy-tailed Student-t.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from uhs_gym.validation import check_positive

#: largest noise scale accepted (standard deviation, exponential scale) [m, rad, m/s]
MAX_SCALE = 1e3


def _as_vector(name: str, value, *, allow_zero: bool = True) -> np.ndarray:
    if np.asarray(value).dtype.kind not in "iuf":
        raise ValueError(f"{name} must be real numbers, got {value!r}")
    arr = np.atleast_1d(np.array(value, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a scalar or 1-D sequence, got {value!r}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or (
            not allow_zero and np.any(arr == 0)) or np.any(arr > MAX_SCALE):
        bound = "[0, " if allow_zero else "(0, "
        raise ValueError(f"{name} must be in {bound}{MAX_SCALE:g}], got {value!r}")
    arr.setflags(write=False)
    return arr


class NoiseModel(ABC):
    """Base class: additive, zero-mean-in-its-Gaussian-part noise of dimension ``dim``."""

    sigma: np.ndarray

    @property
    def dim(self) -> int:
        return int(self.sigma.shape[0])

    @property
    def nominal_cov(self) -> np.ndarray:
        """``diag(sigma^2)``: the Gaussian covariance a filter assumes."""
        return np.diag(self.sigma**2)

    @abstractmethod
    def sample(self, rng: np.random.Generator, shape=()) -> np.ndarray:
        """Draw noise of shape ``shape + (dim,)`` from ``rng``."""

    @abstractmethod
    def logpdf(self, x) -> np.ndarray:
        """Log density [log of 1/units] of draws ``x (..., dim)``: an array ``x.shape[:-1]``.
        Needs every ``sigma > 0`` (a zero component has no density)."""

    def _checked(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != self.dim:
            raise ValueError(f"x must have shape (..., {self.dim}), got {x.shape}")
        if np.any(self.sigma == 0):
            raise ValueError(f"logpdf needs every sigma > 0 (a zero component is a point "
                             f"mass), got sigma={self.sigma.tolist()}")
        return x

    @property
    def is_zero(self) -> bool:
        return bool(np.all(self.sigma == 0)) and not self._has_extra()

    def _has_extra(self) -> bool:
        return False


def _shape(shape) -> tuple[int, ...]:
    return (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)


@dataclass(frozen=True)
class Gaussian(NoiseModel):
    """Zero-mean Gaussian with per-component standard deviations ``sigma`` (units of the
    quantity: m/s and rad for motion, m and rad for the laser)."""

    sigma: np.ndarray = field()

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", _as_vector("sigma", self.sigma))

    def sample(self, rng: np.random.Generator, shape=()) -> np.ndarray:
        return rng.standard_normal(_shape(shape) + (self.dim,)) * self.sigma

    def logpdf(self, x) -> np.ndarray:
        return np.sum(stats.norm.logpdf(self._checked(x), scale=self.sigma), axis=-1)

    @property
    def mean(self) -> np.ndarray:
        return np.zeros(self.dim)

    @property
    def cov(self) -> np.ndarray:
        return self.nominal_cov


@dataclass(frozen=True)
class Mixture(NoiseModel):
    """Gaussian plus, with probability ``weight``, an exponential term ``Exp(exp_scale)``.

    One-sided by default (the noise is biased: its mean is ``weight * exp_scale``);
    ``symmetric=True`` gives the exponential term a random sign (zero mean, as the
    thesis assumes of every noise, §4.4.4: the study's §5.1.1 mixture).
    """

    sigma: np.ndarray = field()
    weight: float = 0.2
    exp_scale: np.ndarray = field(default=None)  # type: ignore[assignment]
    symmetric: bool = False

    def __post_init__(self) -> None:
        sigma = _as_vector("sigma", self.sigma)
        object.__setattr__(self, "sigma", sigma)
        w = float(self.weight)
        if not 0.0 <= w <= 1.0:
            raise ValueError(f"weight must be in [0, 1], got {self.weight!r}")
        object.__setattr__(self, "weight", w)
        scale = sigma * 3.0 if self.exp_scale is None else self.exp_scale
        scale = _as_vector("exp_scale", scale)
        if scale.size == 1:
            scale = np.full(sigma.size, scale[0])
            scale.setflags(write=False)
        if scale.size != sigma.size:
            raise ValueError(
                f"exp_scale must have {sigma.size} components like sigma, got {self.exp_scale!r}"
            )
        object.__setattr__(self, "exp_scale", scale)

    def _has_extra(self) -> bool:
        return self.weight > 0 and bool(np.any(self.exp_scale > 0))

    def sample(self, rng: np.random.Generator, shape=()) -> np.ndarray:
        full = _shape(shape) + (self.dim,)
        out = rng.standard_normal(full) * self.sigma
        extra = rng.exponential(1.0, full) * self.exp_scale
        extra *= rng.random(full) < self.weight
        if self.symmetric:
            extra *= rng.choice(np.array([-1.0, 1.0]), size=full)
        return out + extra

    def logpdf(self, x) -> np.ndarray:
        """``(1 - w) N(x; 0, sigma^2) + w EMG(x)`` per component, where the exponentially
        modified Gaussian ``EMG`` is the density of ``N(0, sigma^2) + Exp(exp_scale)``
        (averaged with its mirror image when ``symmetric``); summed over components."""
        x = self._checked(x)
        sig, scale, w = self.sigma, self.exp_scale, self.weight
        log_g = stats.norm.logpdf(x, scale=sig)
        with np.errstate(divide="ignore"):  # a zero exponential scale: no extra term
            k = np.where(scale > 0, scale / np.where(sig > 0, sig, 1.0), 1.0)
            log_e = np.where(scale > 0, stats.exponnorm.logpdf(x, k, scale=sig), -np.inf)
            if self.symmetric:
                log_e = np.logaddexp(log_e, np.where(
                    scale > 0, stats.exponnorm.logpdf(-x, k, scale=sig), -np.inf)) - np.log(2)
            log_terms = np.logaddexp(np.log1p(-w) + log_g if w < 1 else -np.inf,
                                     np.log(w) + log_e if w > 0 else -np.inf)
        return np.sum(log_terms, axis=-1)

    @property
    def mean(self) -> np.ndarray:
        return np.zeros(self.dim) if self.symmetric else self.weight * self.exp_scale

    @property
    def cov(self) -> np.ndarray:
        second = self.weight * 2.0 * self.exp_scale**2  # E[(B E)^2] with E ~ Exp(scale)
        mean_extra = 0.0 if self.symmetric else self.weight * self.exp_scale
        return np.diag(self.sigma**2 + second - mean_extra**2)


@dataclass(frozen=True)
class StudentT(NoiseModel):
    """Student-t with ``dof`` degrees of freedom scaled by ``sigma`` (heavy tails)."""

    sigma: np.ndarray = field()
    dof: float = 3.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", _as_vector("sigma", self.sigma))
        check_positive("dof", self.dof, maximum=1e6)
        object.__setattr__(self, "dof", float(self.dof))

    def sample(self, rng: np.random.Generator, shape=()) -> np.ndarray:
        return rng.standard_t(self.dof, _shape(shape) + (self.dim,)) * self.sigma

    def logpdf(self, x) -> np.ndarray:
        return np.sum(stats.t.logpdf(self._checked(x), self.dof, scale=self.sigma), axis=-1)

    @property
    def mean(self) -> np.ndarray:
        return np.zeros(self.dim)

    @property
    def cov(self) -> np.ndarray:
        if self.dof <= 2:
            return np.diag(np.full(self.dim, np.inf))  # infinite variances, no NaN
        return self.nominal_cov * (self.dof / (self.dof - 2.0))


def default_motion_noise() -> Gaussian:
    """Thesis default control noise: ``sigma_v = 0.3 m/s``, ``sigma_alpha = 3 deg``."""
    return Gaussian(np.array([0.3, np.deg2rad(3.0)]))


def default_sensor_noise() -> Gaussian:
    """Thesis default laser noise: ``sigma_r = 0.1 m``, ``sigma_b = 1 deg``."""
    return Gaussian(np.array([0.1, np.deg2rad(1.0)]))


def check_noise(name: str, noise, dim: int = 2) -> NoiseModel:
    """Validate a noise model argument (``ValueError`` naming ``name``)."""
    if not isinstance(noise, NoiseModel):
        raise ValueError(
            f"{name} must be a NoiseModel (Gaussian, Mixture or StudentT), got {noise!r}"
        )
    if noise.dim != dim:
        raise ValueError(f"{name} must have dimension {dim}, got {noise.dim} (sigma={noise.sigma})")
    return noise
