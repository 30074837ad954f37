"""Resampling of weighted particles (vectorised, no loop over particles)."""

from __future__ import annotations

import numpy as np

RESAMPLERS = ("systematic", "stratified", "multinomial")


def effective_sample_size(weights: np.ndarray) -> float:
    """``1 / sum(w^2)`` for normalised weights."""
    return float(1.0 / np.sum(weights * weights))


def normalise_log_weights(logw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(logw - logsumexp(logw), exp(...))``: normalised log-weights and weights."""
    m = np.max(logw)
    if not np.isfinite(m):
        # every particle has zero likelihood: fall back to uniform rather than NaN
        logw = np.zeros_like(logw)
        m = 0.0
    w = np.exp(logw - m)
    s = w.sum()
    return logw - m - np.log(s), w / s


def resample_indices(weights: np.ndarray, rng: np.random.Generator,
                     method: str = "systematic") -> np.ndarray:
    """Indices ``(N,)`` of the particles to keep.

    ``systematic``: one uniform offset, ``N`` evenly spaced points; ``stratified``: one
    uniform draw per stratum; ``multinomial``: ``N`` independent draws.
    """
    n = weights.shape[0]
    if method == "systematic":
        points = (rng.random() + np.arange(n)) / n
    elif method == "stratified":
        points = (rng.random(n) + np.arange(n)) / n
    elif method == "multinomial":
        points = np.sort(rng.random(n))
    else:
        raise ValueError(f"resampling must be one of {list(RESAMPLERS)}, got {method!r}")
    cdf = np.cumsum(weights)
    cdf[-1] = 1.0  # guard against round-off below 1
    return np.minimum(np.searchsorted(cdf, points, side="right"), n - 1)
