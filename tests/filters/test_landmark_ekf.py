"""The closed-form landmark EKF against the matrix formulas, finite differences and the
exact Gaussian density; the stores' batched slot access against per-slot access."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from filters.landmark_ekf import RangeBearingEKF
from filters.landmark_store import DenseStore, TreeStore
from uhs_gym.geometry import wrap_angle
from uhs_gym.models.sensor import observe, observe_with_jacobians

R = np.array([[0.04, 0.001], [0.001, 3e-4]])


def _batch(rng, shape):
    poses = np.concatenate([rng.uniform(-5, 5, shape + (2,)),
                            rng.uniform(-np.pi, np.pi, shape + (1,))], axis=-1)
    mu = poses[..., :2] + rng.uniform(2, 20, shape + (1,)) * np.stack(
        [np.cos(a := rng.uniform(-np.pi, np.pi, shape)), np.sin(a)], axis=-1)
    a = rng.normal(size=shape + (2, 2)) * 0.3
    sig = a @ np.swapaxes(a, -1, -2) + 0.01 * np.eye(2)
    b = rng.normal(size=shape + (3, 3)) * 0.1
    pcov = b @ np.swapaxes(b, -1, -2)
    z = observe(poses, mu) + rng.normal(0, [0.2, 0.02], shape + (2,))
    z[..., 1] = wrap_angle(z[..., 1])
    return poses, mu, sig, pcov, z


@pytest.mark.parametrize("with_pose", [False, True])
def test_innovation_and_its_covariance_match_the_matrix_formulas(with_pose):
    poses, mu, sig, pcov, z = _batch(np.random.default_rng(0), (7, 5))
    ekf = RangeBearingEKF(poses, mu, sig, z, R, pose_cov=pcov if with_pose else None)
    zhat, hx, hm = observe_with_jacobians(poses, mu)
    s = hm @ sig @ np.swapaxes(hm, -1, -2) + R
    if with_pose:
        s = s + hx @ pcov @ np.swapaxes(hx, -1, -2)
    nu = z - zhat
    nu[..., 1] = wrap_angle(nu[..., 1])
    np.testing.assert_allclose(ekf.nu, nu, atol=1e-12)
    np.testing.assert_allclose(ekf.s(), s, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ekf.hx(), hx, rtol=1e-12, atol=1e-15)
    ref = np.array([multivariate_normal(np.zeros(2), s[i, j]).logpdf(nu[i, j])
                    for i in range(7) for j in range(5)]).reshape(7, 5)
    np.testing.assert_allclose(ekf.loglik(), ref, rtol=1e-10)


def test_jacobians_match_finite_differences():
    poses, mu, sig, _, z = _batch(np.random.default_rng(1), (6,))
    ekf = RangeBearingEKF(poses, mu, sig, z, R)
    hm = np.stack([np.stack([ekf.h00, ekf.h01], -1), np.stack([ekf.h10, ekf.h11], -1)], -2)
    eps = 1e-6
    for j in range(2):
        d = np.zeros(2)
        d[j] = eps
        diff = observe(poses, mu + d) - observe(poses, mu - d)
        diff[:, 1] = wrap_angle(diff[:, 1])
        np.testing.assert_allclose(hm[:, :, j], diff / (2 * eps), rtol=1e-6, atol=1e-8)
    hx = ekf.hx()
    for j in range(3):
        d = np.zeros(3)
        d[j] = eps
        diff = observe(poses + d, mu) - observe(poses - d, mu)
        diff[:, 1] = wrap_angle(diff[:, 1])
        np.testing.assert_allclose(hx[:, :, j], diff / (2 * eps), rtol=1e-6, atol=1e-8)


def test_landmark_posterior_is_the_kalman_update():
    poses, mu, sig, _, z = _batch(np.random.default_rng(2), (4, 9))
    mu_new, sig_new = RangeBearingEKF(poses, mu, sig, z, R).posterior()
    zhat, _, h = observe_with_jacobians(poses, mu)
    s = h @ sig @ np.swapaxes(h, -1, -2) + R
    k = sig @ np.swapaxes(h, -1, -2) @ np.linalg.inv(s)
    nu = z - zhat
    nu[..., 1] = wrap_angle(nu[..., 1])
    np.testing.assert_allclose(mu_new, mu + np.einsum("...ij,...j->...i", k, nu), atol=1e-12)
    ident = np.eye(2) - k @ h  # Joseph form: a different, exact expression
    joseph = ident @ sig @ np.swapaxes(ident, -1, -2) + k @ R @ np.swapaxes(k, -1, -2)
    np.testing.assert_allclose(sig_new, joseph, rtol=1e-9, atol=1e-14)
    np.testing.assert_array_equal(sig_new, np.swapaxes(sig_new, -1, -2))


def test_pose_conditioning_is_the_kalman_update_and_handles_a_singular_prior():
    poses, mu, sig, pcov, z = _batch(np.random.default_rng(3), (8,))
    pcov[0] = 0.0  # singular prior: the pose must stay where it is
    ekf = RangeBearingEKF(poses, mu, sig, z, R, pose_cov=pcov)
    x, p = ekf.condition_pose(poses)
    _, hx, _ = observe_with_jacobians(poses, mu)
    g = pcov @ np.swapaxes(hx, -1, -2) @ np.linalg.inv(ekf.s())
    ref_x = poses + np.einsum("nij,nj->ni", g, ekf.nu)
    ref_x[:, 2] = wrap_angle(ref_x[:, 2])
    np.testing.assert_allclose(x, ref_x, atol=1e-12)
    np.testing.assert_allclose(p, pcov - g @ hx @ pcov, atol=1e-14)
    np.testing.assert_array_equal(x[0], poses[0])
    assert np.all(np.linalg.eigvalsh(p) > -1e-15)
    with pytest.raises(ValueError, match="pose_cov"):
        RangeBearingEKF(poses, mu, sig, z, R).condition_pose(poses)


@pytest.mark.parametrize("store_cls", [DenseStore, TreeStore])
def test_batched_slot_access_agrees_with_per_slot_access(store_cls):
    rng = np.random.default_rng(4)
    n, slots = 13, np.array([5, 0, 17, 9])
    store = store_cls(n)
    store.ensure(20)
    vals = {"means": rng.normal(size=(4, n, 2)), "covs": rng.normal(size=(4, n, 2, 2)),
            "logodds": rng.normal(size=(4, n)), "active": rng.random((4, n)) < 0.5,
            "labels": rng.integers(0, 99, (4, n))}
    store.set_slots(slots, **vals)
    got = store.get_slots(slots)
    for k, v in vals.items():
        np.testing.assert_array_equal(getattr(got, k), v)
        for j, s in enumerate(slots):
            np.testing.assert_array_equal(getattr(store.get(int(s)), k), v[j])
    idx = rng.integers(0, n, n)
    store.resample(idx)
    for k, v in vals.items():
        np.testing.assert_array_equal(getattr(store.get_slots(slots), k), v[:, idx])
    assert not store.get_slots(np.array([3])).active.any()  # untouched slot
