"""Sigma-point rules and the unscented transform, with angle-aware moments.

Two rules (thesis §4.5, Appendix D):

* :class:`MerweScaled` — the scaled unscented transform (alpha, beta, kappa).
* :class:`CentralDifference` — Stirling interpolation of second order (the central
  difference / "second order Sterling polynomial interpolation" filter), ``h = sqrt(3)``.

Angles are handled explicitly: components listed as angles are averaged as angles (a
weighted mean of wrapped differences from the central point, exact for any weights
summing to one) and every deviation is wrapped.
"""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence

import numpy as np

from uhs_gym.geometry import wrap_angle


def psd_sqrt(cov: np.ndarray) -> np.ndarray:
    """A matrix square root ``A`` with ``A A^T = cov``: Cholesky when positive definite,
    else the symmetric eigen-decomposition (semi-definite covariances, e.g. a zero
    initial pose covariance)."""
    cov = 0.5 * (cov + cov.T)
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(cov)
        return v * np.sqrt(np.clip(w, 0.0, None))


def _wrap_cols(d: np.ndarray, angles: Sequence[int]) -> np.ndarray:
    for a in angles:
        d[..., a] = wrap_angle(d[..., a])
    return d


class SigmaRule(ABC):
    """A deterministic sampling rule: ``2n + 1`` points for an ``n``-dimensional Gaussian."""

    @abstractmethod
    def spread(self, n: int) -> float:
        """Distance (in standard deviations) of the outer points from the mean."""

    @abstractmethod
    def mean_weights(self, n: int) -> np.ndarray:
        """Weights ``(2n + 1,)`` of the mean."""

    def points(self, mean: np.ndarray, cov: np.ndarray,
               angles: Sequence[int] = ()) -> tuple[np.ndarray, np.ndarray]:
        """Sigma points ``(2n + 1, n)`` and the square root ``A`` used (``A A^T = cov``)."""
        n = mean.shape[0]
        a = psd_sqrt(cov)
        c = self.spread(n)
        pts = np.empty((2 * n + 1, n))
        pts[0] = mean
        pts[1: n + 1] = mean + c * a.T
        pts[n + 1:] = mean - c * a.T
        return _wrap_cols(pts, angles), a

    def transform(self, mean: np.ndarray, cov: np.ndarray,
                  fn: Callable[[np.ndarray], np.ndarray], in_angles: Sequence[int] = (),
                  out_angles: Sequence[int] = ()):
        """Unscented transform of ``y = fn(x)``, ``fn`` vectorised over rows.

        Returns ``(y_mean, P_yy, P_xy)``.
        """
        pts, a = self.points(mean, cov, in_angles)
        y = np.asarray(fn(pts), dtype=float)
        return self.moments(pts, a, y, out_angles)

    def moments(self, pts: np.ndarray, a: np.ndarray, y: np.ndarray,
                out_angles: Sequence[int] = ()):
        """``(y_mean, P_yy, P_xy)`` from propagated sigma points ``y (2n + 1, m)``."""
        n = pts.shape[1]
        wm = self.mean_weights(n)
        dy0 = _wrap_cols(y - y[0], out_angles)
        y_mean = y[0] + wm @ dy0
        _wrap_cols(y_mean[None], out_angles)
        return (y_mean,) + self._covariances(a, y, y_mean, out_angles)

    def batch_moments(self, pts: np.ndarray, a: np.ndarray, y: np.ndarray,
                      out_angles: Sequence[int] = ()):
        """:meth:`moments` for ``B`` outputs at once, ``y (2n + 1, B, m)``: each is the
        transform of its own function of the same points. Returns ``y_mean (B, m)``,
        ``P_yy (B, m, m)`` and ``P_xy (B, n, m)``; no cross-covariances between outputs."""
        n = pts.shape[1]
        wm = self.mean_weights(n)
        dy0 = _wrap_cols(y - y[0], out_angles)
        y_mean = y[0] + np.einsum("s,sbm->bm", wm, dy0)
        _wrap_cols(y_mean, out_angles)
        return (y_mean,) + self._batch_covariances(a, y, y_mean, out_angles)

    @abstractmethod
    def _covariances(self, a, y, y_mean, out_angles):
        """``(P_yy, P_xy)``."""

    @abstractmethod
    def _batch_covariances(self, a, y, y_mean, out_angles):
        """``(P_yy (B, m, m), P_xy (B, n, m))`` for ``y (2n + 1, B, m)``."""


class MerweScaled(SigmaRule):
    """Scaled unscented transform (van der Merwe): ``lambda = alpha^2 (n + kappa) - n``.

    Defaults ``alpha=1, beta=0, kappa=0`` (points at ``+-sqrt(n)`` standard deviations,
    zero central weight) keep every mean and covariance weight non-negative in any
    dimension, so covariances stay PSD; a tiny alpha gives huge opposite-signed weights
    that cost precision on angles, and ``beta=2`` over-weights the central point when
    ``alpha=1`` (it matched a Monte Carlo of the range/bearing "banana" worse).
    """

    def __init__(self, alpha: float = 1.0, beta: float = 0.0, kappa: float = 0.0) -> None:
        if not (math.isfinite(alpha) and 0 < alpha <= 1):
            raise ValueError(f"alpha must be in (0, 1], got {alpha!r}")
        if not math.isfinite(beta):
            raise ValueError(f"beta must be finite, got {beta!r}")
        if not math.isfinite(kappa):
            raise ValueError(f"kappa must be finite, got {kappa!r}")
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)

    def _lambda(self, n: int) -> float:
        lam = self.alpha**2 * (n + self.kappa) - n
        if n + lam <= 0:
            raise ValueError(f"alpha={self.alpha}, kappa={self.kappa} give n + lambda <= 0 "
                             f"for n={n}")
        return lam

    def spread(self, n: int) -> float:
        return math.sqrt(n + self._lambda(n))

    def mean_weights(self, n: int) -> np.ndarray:
        lam = self._lambda(n)
        w = np.full(2 * n + 1, 0.5 / (n + lam))
        w[0] = lam / (n + lam)
        return w

    def _covariances(self, a, y, y_mean, out_angles):
        n = a.shape[0]
        wc = self.mean_weights(n)
        wc[0] += 1.0 - self.alpha**2 + self.beta
        d = _wrap_cols(y - y_mean, out_angles)
        p_yy = (d * wc[:, None]).T @ d
        # x deviations of the points are +-spread * columns of A
        c = self.spread(n)
        dx = np.concatenate([np.zeros((1, n)), c * a.T, -c * a.T])
        p_xy = (dx * wc[:, None]).T @ d
        return 0.5 * (p_yy + p_yy.T), p_xy

    def _batch_covariances(self, a, y, y_mean, out_angles):
        n = a.shape[0]
        wc = self.mean_weights(n)
        wc[0] += 1.0 - self.alpha**2 + self.beta
        d = _wrap_cols(y - y_mean[None], out_angles)
        p_yy = np.einsum("s,sbi,sbj->bij", wc, d, d)
        c = self.spread(n)
        dx = np.concatenate([np.zeros((1, n)), c * a.T, -c * a.T])
        p_xy = np.einsum("s,si,sbj->bij", wc, dx, d)
        return 0.5 * (p_yy + np.swapaxes(p_yy, 1, 2)), p_xy


class CentralDifference(SigmaRule):
    """Second-order Stirling interpolation (central difference), step ``h`` (``sqrt(3)``
    is optimal for Gaussian priors)."""

    def __init__(self, h: float = math.sqrt(3.0)) -> None:
        if not (math.isfinite(h) and h > 1.0):
            raise ValueError(f"h must be > 1, got {h!r}")
        self.h = float(h)

    def spread(self, n: int) -> float:
        return self.h

    def mean_weights(self, n: int) -> np.ndarray:
        h2 = self.h**2
        w = np.full(2 * n + 1, 0.5 / h2)
        w[0] = (h2 - n) / h2
        return w

    def _covariances(self, a, y, y_mean, out_angles):
        n = a.shape[0]
        h2 = self.h**2
        dp = _wrap_cols(y[1: n + 1] - y[0], out_angles)
        dm = _wrap_cols(y[n + 1:] - y[0], out_angles)
        first = dp - dm                 # y_i+ - y_i-
        second = dp + dm                # y_i+ + y_i- - 2 y_0
        p_yy = first.T @ first / (4 * h2) + second.T @ second * ((h2 - 1) / (4 * h2 * h2))
        p_xy = a @ first / (2 * self.h)
        return 0.5 * (p_yy + p_yy.T), p_xy

    def _batch_covariances(self, a, y, y_mean, out_angles):
        n = a.shape[0]
        h2 = self.h**2
        dp = _wrap_cols(y[1: n + 1] - y[0], out_angles)
        dm = _wrap_cols(y[n + 1:] - y[0], out_angles)
        first, second = dp - dm, dp + dm   # (n, B, m)
        p_yy = (np.einsum("sbi,sbj->bij", first, first) / (4 * h2)
                + np.einsum("sbi,sbj->bij", second, second) * ((h2 - 1) / (4 * h2 * h2)))
        p_xy = np.einsum("ij,jbm->bim", a, first) / (2 * self.h)
        return 0.5 * (p_yy + np.swapaxes(p_yy, 1, 2)), p_xy


#: the options of each rule (``sigma_options``)
RULE_OPTIONS = {"merwe": ("alpha", "beta", "kappa"), "cdkf": ("h",)}


def make_rule(name: str, options: dict | None = None, *, min_dim: int = 1) -> SigmaRule:
    """``"merwe"`` -> :class:`MerweScaled`, ``"cdkf"`` -> :class:`CentralDifference`, with
    ``options`` (a dict of the rule's numbers, :data:`RULE_OPTIONS`) checked up front —
    including, for ``merwe``, that every transform of at least ``min_dim`` dimensions
    has ``n + lambda > 0`` (``kappa > -min_dim``)."""
    if name not in RULE_OPTIONS:
        raise ValueError(f"sigma_points must be one of {list(RULE_OPTIONS)}, got {name!r}")
    if options is None:
        options = {}
    if not isinstance(options, dict):
        raise ValueError(f"sigma_options must be a dict of {list(RULE_OPTIONS[name])}, got "
                         f"{type(options).__name__} {options!r}")
    unknown = sorted(set(options) - set(RULE_OPTIONS[name]))
    if unknown:
        raise ValueError(f"sigma_options {unknown} do not apply to sigma_points={name!r}; it "
                         f"takes {list(RULE_OPTIONS[name])}")
    for key, value in options.items():
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"sigma_options[{key!r}] must be a real number, got {value!r}")
    if name == "cdkf":
        return CentralDifference(**options)
    rule = MerweScaled(**options)
    if min_dim + rule.kappa <= 0:
        raise ValueError(f"sigma_options kappa={rule.kappa:g} gives n + lambda <= 0 for the "
                         f"{min_dim}-dimensional transforms of this filter; kappa must be "
                         f"> {-min_dim}")
    return rule
