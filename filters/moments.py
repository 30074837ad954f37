"""Gaussian export of a particle set: moment matching (thesis eq. 3.16–3.19).

Pure functions over arrays, shared by :class:`~filters.FastSLAM1`/``FastSLAM2`` (their
belief and :meth:`~filters.fastslam.FastSLAM.posterior_gaussian`) and through them by
the hybrid filters, which fuse the moment-matched submap into their global map.

Shapes: ``poses (N, 3)``, normalised ``weights (N,)``, per-particle pose covariances
``pose_covs (N, 3, 3)`` (zeros for FastSLAM 1.0), the landmark store's arrays
``means (N, C, 2)``, ``covs (N, C, 2, 2)``, ``labels (N, C)`` and a ``reported (N, C)``
mask of the slots that are part of the estimate.
"""

from __future__ import annotations

import numpy as np

from uhs_gym.geometry import wrap_angle


def sym(a: np.ndarray) -> np.ndarray:
    """The symmetric part of ``(..., n, n)`` matrices."""
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def spread_factor(ancestors: np.ndarray, weights: np.ndarray) -> float:
    """Small-sample factor for a particle spread, ``n_e / (n_e - 4)`` (at most 5).

    ``n_e = 1 / sum_g W_g^2`` counts the effectively independent samples: ``W_g`` is
    the weight of the particles descending from one particle at reset (their *Eve
    index* ``ancestors (N,)``, Lee & Whiteley 2018), because resampled siblings are not
    independent. A 3x3 covariance estimated from ``n`` Gaussian samples (scatter about
    the mean) has ``E[S^-1] = n / (n - 4) * Sigma^-1``: the NEES, the fusion gates and
    the fusion itself invert it, so uncorrected the estimate reads as overconfident by
    about that factor (with N = 100 particles and 2-s submaps, n_e is about 20).
    """
    groups = np.bincount(ancestors, weights=weights, minlength=len(weights))
    n_e = 1.0 / float(np.sum(groups**2))
    return n_e / (n_e - 4.0) if n_e > 5.0 else 5.0


def pose_moments(poses: np.ndarray, weights: np.ndarray, pose_covs: np.ndarray | None = None,
                 factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Weighted pose mean (heading as a circular mean about the first particle's) and
    covariance ``factor * spread + sum_n w_n pose_covs_n``."""
    p, w = poses, weights
    ref = p[0, 2]
    dphi = wrap_angle(p[:, 2] - ref)
    mean = np.array([w @ p[:, 0], w @ p[:, 1], wrap_angle(ref + w @ dphi)])
    d = np.stack([p[:, 0] - mean[0], p[:, 1] - mean[1], wrap_angle(p[:, 2] - mean[2])], 1)
    spread = (d * w[:, None]).T @ d
    if factor != 1.0:
        spread = spread * factor
    cov = spread if pose_covs is None else spread + np.einsum("n,nij->ij", w, pose_covs)
    return mean, sym(cov)


def label_moments(means: np.ndarray, covs: np.ndarray, labels: np.ndarray,
                  reported: np.ndarray, weights: np.ndarray, min_weight: float = 0.5):
    """Per label present in particles holding >= ``min_weight`` of the weight:
    ``(labels (K,), weighted means (K, 2), covs (K, 2, 2), (per-particle means
    (N, K, 2), per-particle covs (N, K, 2, 2)))`` — particles without the label get the
    mean and covariance of those with it. The last item is ``None`` when ``K = 0``."""
    w = weights
    found = np.unique(labels[reported])
    if found.size == 0:
        e = np.empty(0, dtype=np.int64)
        return e, np.empty((0, 2)), np.empty((0, 2, 2)), None
    # slot of each label in each particle (labels are unique within a particle)
    match = (labels[:, :, None] == found[None, None, :]) & reported[:, :, None]
    present = match.any(axis=1)  # (N, K)
    share = w @ present
    keep = share >= min_weight
    found, match, present = found[keep], match[:, :, keep], present[:, keep]
    slot = np.argmax(match, axis=1)  # (N, K)
    r = np.arange(len(w))[:, None]
    mu = means[r, slot]  # (N, K, 2)
    sig = covs[r, slot]
    wp = w[:, None] * present
    wp = wp / wp.sum(axis=0, keepdims=True)
    mu_bar = np.einsum("nk,nki->ki", wp, mu)
    sig_bar = np.einsum("nk,nkij->kij", wp, sig)
    mu = np.where(present[..., None], mu, mu_bar[None])
    sig = np.where(present[..., None, None], sig, sig_bar[None])
    d = mu - mu_bar[None]
    cov = np.einsum("n,nkij->kij", w, sig) + np.einsum("n,nki,nkj->kij", w, d, d)
    mu_all = np.einsum("n,nki->ki", w, mu)
    return found, mu_all, sym(cov), (mu, sig)


def moment_match(poses: np.ndarray, pose_covs: np.ndarray, weights: np.ndarray,
                 pose_mean: np.ndarray, per_particle, factor: float = 1.0,
                 block: str = "pose") -> tuple[np.ndarray, np.ndarray]:
    """One Gaussian over ``(pose, landmarks)`` (thesis eq. 3.16–3.19).

    ``s_n = (x_v^n, m_1^n .. m_K^n)``, ``C_n = blockdiag(P_v^n, Sigma_1^n ..)``; mean
    ``sum w_n s_n`` with the heading replaced by ``pose_mean``'s circular mean, and
    covariance ``sum w_n (C_n + d_n d_n^T)``. ``per_particle`` is the last item of
    :func:`label_moments` (``None``: no landmarks). ``block="pose"``: only the pose
    block of the spread is scaled by ``factor`` — the pose covariance is pure sample
    spread, while the landmark blocks of landmarks seen early are dominated by the
    particles' analytic EKF covariances; pose–landmark cross terms are left alone, so the
    regression of the pose on the landmarks (what a fusion uses to correct the pose) is
    unchanged and only the residual pose uncertainty grows. ``block="full"``: the whole
    spread is scaled — a landmark first seen late in a submap is placed from the
    particles' poses, so its position (and the submap's common offset) is sample spread
    too, with the same small-sample bias. Returns ``(mean (3 + 2K,), cov (3 + 2K,
    3 + 2K))``.
    """
    if block not in ("pose", "full"):
        raise ValueError(f"block must be 'pose' or 'full', got {block!r}")
    w = weights
    n = len(w)
    k = 0 if per_particle is None else per_particle[0].shape[1]
    s = np.zeros((n, 3 + 2 * k))
    s[:, :3] = poses
    blocks = np.zeros((n, 3 + 2 * k, 3 + 2 * k))
    blocks[:, :3, :3] = pose_covs
    if k:
        mu, sig = per_particle
        s[:, 3:] = mu.reshape(n, 2 * k)
        idx = np.arange(k)
        b = blocks[:, 3:, 3:].reshape(n, k, 2, k, 2)
        b[:, idx, :, idx, :] = np.swapaxes(sig, 0, 1)
        blocks[:, 3:, 3:] = b.reshape(n, 2 * k, 2 * k)
    mean = w @ s
    mean[:3] = pose_mean
    d = s - mean
    d[:, 2] = wrap_angle(d[:, 2])
    spread = (d * w[:, None]).T @ d
    if factor != 1.0:
        if block == "full":
            spread *= factor
        else:
            spread[:3, :3] *= factor
    cov = np.einsum("n,nij->ij", w, blocks) + spread
    return mean, sym(cov)
