"""Estimation metrics (DESIGN §9), pure functions of estimates and ground truth.

Per step: position error [m], orientation error [rad, wrapped], pose NEES (3 dof),
NIS of the scan's innovations (2 dof per associated observation), map RMSE over mapped
landmarks and the share of landmarks inside their 2-sigma ellipse. Monte Carlo
averages are judged against two-sided 95% chi-square bands.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2
from scipy.stats import t as student_t

from uhs_gym.geometry import wrap_angle

#: squared Mahalanobis radius of the 2-sigma ellipse in 2-D (86.5 % probability)
TWO_SIGMA_2D = 4.0


def pose_error(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """``true - est`` with the heading difference wrapped, ``(..., 3)``."""
    e = np.asarray(true, float) - np.asarray(est, float)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


def position_error(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Euclidean position error [m]."""
    e = np.asarray(true, float)[..., :2] - np.asarray(est, float)[..., :2]
    return np.hypot(e[..., 0], e[..., 1])


def orientation_error(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Absolute wrapped heading error [rad]."""
    return np.abs(wrap_angle(np.asarray(true, float)[..., 2] - np.asarray(est, float)[..., 2]))


def nees(error: np.ndarray, cov: np.ndarray) -> float:
    """Normalised estimation error squared ``e^T P^-1 e``; ``inf`` when ``P`` is not
    positive definite (a singular covariance claims certainty in some direction)."""
    try:
        chol = np.linalg.cholesky(0.5 * (cov + cov.T))
    except np.linalg.LinAlgError:
        return math.inf
    v = np.linalg.solve(chol, error)
    return float(v @ v)


def pose_nees(est: np.ndarray, cov: np.ndarray, true: np.ndarray) -> float:
    """Pose NEES (3 dof)."""
    return nees(pose_error(est, true), cov)


def nis(innovation: np.ndarray, s: np.ndarray) -> float:
    """Normalised innovation squared ``nu^T S^-1 nu`` (dof = len(nu))."""
    return nees(innovation, s)


def chi2_band(dof: int, n_runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band for the *average* of ``n_runs`` chi-square(dof) statistics."""
    lo = chi2.ppf((1 - confidence) / 2, dof * n_runs) / n_runs
    hi = chi2.ppf(1 - (1 - confidence) / 2, dof * n_runs) / n_runs
    return float(lo), float(hi)


def match_landmarks(belief, true_landmarks: np.ndarray, by: str = "ids",
                    max_distance: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(est_index, true_index)`` between mapped and true landmarks.

    ``by="ids"``: the belief's ids are true ids (known association). ``by="nearest"``:
    one-to-one assignment minimising distance (Hungarian), pairs farther than
    ``max_distance`` [m] dropped — what is left unmatched is spurious.
    """
    m = belief.landmark_means.shape[0]
    if m == 0:
        return np.empty(0, int), np.empty(0, int)
    if by == "ids":
        ids = np.asarray(belief.landmark_ids)
        ok = (ids >= 0) & (ids < len(true_landmarks))
        return np.flatnonzero(ok), ids[ok]
    if by != "nearest":
        raise ValueError(f"by must be 'ids' or 'nearest', got {by!r}")
    d = np.hypot(*(belief.landmark_means[:, None, :] - true_landmarks[None, :, :]).transpose(
        2, 0, 1))
    r, c = linear_sum_assignment(d)
    keep = d[r, c] <= max_distance
    return r[keep], c[keep]


#: an estimate within this distance [m] of its true landmark counts as accurately mapped
ACCURATE_WITHIN = 0.5


def map_metrics(belief, true_landmarks: np.ndarray, by: str = "ids",
                max_distance: float = 3.0, accurate_within: float = ACCURATE_WITHIN
                ) -> dict[str, float]:
    """``map_rmse`` [m], ``map_in_2sigma`` (share of matched landmarks whose truth lies in
    their 2-sigma ellipse), ``mapped``, ``matched`` and ``spurious`` counts, and
    ``accurately_mapped``: true landmarks whose estimate lies within ``accurate_within``
    [m] of them (the active-SLAM tasks' primary metric)."""
    est_i, true_i = match_landmarks(belief, true_landmarks, by, max_distance)
    m = belief.landmark_means.shape[0]
    out = {"mapped": float(m), "matched": float(len(est_i)), "spurious": float(m - len(est_i))}
    if len(est_i) == 0:
        out.update(map_rmse=math.nan, map_in_2sigma=math.nan, accurately_mapped=0.0)
        return out
    e = true_landmarks[true_i] - belief.landmark_means[est_i]
    dist = np.hypot(e[:, 0], e[:, 1])
    out["accurately_mapped"] = float(np.unique(true_i[dist <= accurate_within]).size)
    covs = belief.landmark_covs[est_i]
    d2 = np.einsum("ni,ni->n", e, np.linalg.solve(covs, e[..., None])[..., 0])
    out["map_rmse"] = float(np.sqrt(np.mean(np.sum(e * e, axis=1))))
    out["map_in_2sigma"] = float(np.mean(d2 <= TWO_SIGMA_2D))
    return out


def monte_carlo_summary(values: np.ndarray, confidence: float = 0.95) -> tuple[float, float]:
    """Mean and half-width of its ``confidence`` interval (Student t) over runs."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan
    if v.size == 1:
        return float(v[0]), math.nan
    half = student_t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size)
    return float(v.mean()), float(half)
