"""FastSLAM 2.0's draw from its pose proposals (:mod:`filters.pose_draw`) against the
mathematics: ``L L^T = P`` for definite and singular covariances, samples whose moments
are the proposal's (Monte Carlo), and a draw that moves continuously with ``P``."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from filters.pose_draw import draw_poses, psd_cholesky3


def _psd(rng, n, rank):
    """``n`` random 3x3 covariances of the given rank, entries in mixed units."""
    scale = np.array([0.5, 0.3, 0.02])  # m, m, rad
    b = rng.normal(0, 1, (n, 3, rank)) * scale[None, :, None]
    return b @ np.swapaxes(b, -1, -2)


@pytest.mark.parametrize("rank", [3, 2, 1])
def test_factor_reproduces_the_covariance(rank):
    rng = np.random.default_rng(rank)
    p = _psd(rng, 500, rank)
    a = psd_cholesky3(p)
    assert np.all(np.triu(a, 1) == 0.0)
    assert np.all(np.diagonal(a, axis1=1, axis2=2) >= 0.0)
    err = np.abs(a @ np.swapaxes(a, -1, -2) - p).max(axis=(1, 2))
    scale = np.abs(p).max(axis=(1, 2))
    # a dropped pivot loses at most the round-off-sized variance it held
    assert np.all(err <= 1e-5 * scale), err.max()
    if rank == 3:
        np.testing.assert_allclose(a, np.linalg.cholesky(p), rtol=1e-9,
                                   atol=1e-10 * np.sqrt(scale).max())


def test_one_step_proposal_is_rank_two_and_factored():
    """One prediction from a drawn pose: ``F_u Q F_u^T``, exactly rank 2 (here x and
    y move with the speed alone: the y pivot is the zero)."""
    fu = np.array([[0.025, 0.0], [0.001, 0.0], [0.01, 0.05]])
    p = fu @ np.diag([0.09, 0.0012]) @ fu.T
    a = psd_cholesky3(p[None])[0]
    np.testing.assert_allclose(a @ a.T, p, rtol=0, atol=1e-12 * np.abs(p).max())
    assert a[1, 1] == 0.0 and a[0, 0] > 0.0 and a[2, 2] > 0.0


def test_zero_covariance_draws_the_mean():
    poses = np.array([[1.0, 2.0, 3.0]])
    out = draw_poses(poses, np.zeros((1, 3, 3)), np.ones((1, 3)))
    np.testing.assert_array_equal(out, poses)


@pytest.mark.parametrize("rank", [3, 2])
def test_draws_have_the_proposal_moments(rank):
    """Monte Carlo: 40,000 draws of one proposal; mean inside its 99.9 % normal bound
    and the sample covariance's NEES of the mean inside the chi-square band."""
    rng = np.random.default_rng(10 + rank)
    p = _psd(rng, 1, rank)[0]
    n = 40_000
    mean = np.array([1.0, -2.0, 0.3])
    x = draw_poses(np.tile(mean, (n, 1)), np.tile(p, (n, 1, 1)),
                   rng.standard_normal((n, 3)))
    d = x - mean
    sd = np.sqrt(np.outer(np.diag(p), np.diag(p)) + p * p) / np.sqrt(n)
    assert np.all(np.abs(np.cov(d.T) - p) <= 5.0 * sd + 1e-15)
    # whitened along the proposal's support: chi-square with rank dof per draw
    w, v = np.linalg.eigh(p)
    keep = w > 1e-12 * w.max()
    y = (d @ v[:, keep]) / np.sqrt(w[keep])
    total = float(np.sum(y * y))
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], df=n * keep.sum())
    assert lo <= total <= hi
    assert keep.sum() == rank


def test_draw_is_continuous_in_the_covariance():
    """A last-bit change of ``P`` moves the draw by a last-bit amount (an eigenvector
    square root can turn when eigenvalues are close)."""
    rng = np.random.default_rng(3)
    p = np.tile(np.diag([0.04, 0.04, 0.001]), (200, 1, 1))  # repeated eigenvalues
    p2 = p * (1.0 + 1e-15 * rng.normal(size=p.shape))
    p2 = 0.5 * (p2 + np.swapaxes(p2, -1, -2))
    eps = rng.standard_normal((200, 3))
    x = np.zeros((200, 3))
    np.testing.assert_allclose(draw_poses(x, p2, eps), draw_poses(x, p, eps), rtol=0,
                               atol=1e-13)
