"""UKF-SLAM's batched initialisation of new landmarks against Monte Carlo and the joint
unscented transform."""

import math

import numpy as np
import pytest

from filters import UKFSLAM
from filters.sigma_points import CentralDifference, MerweScaled
from uhs_gym.models import inverse_observe

R = np.diag([0.1**2, math.radians(1.0) ** 2])


@pytest.mark.parametrize("rule", ["merwe", "cdkf"])
def test_ukf_new_landmarks_match_monte_carlo_including_cross_terms(rule):
    pose = np.array([1.0, -2.0, 0.4])
    pvv = np.diag([0.3**2, 0.2**2, math.radians(4.0) ** 2])
    r = np.diag([0.3**2, math.radians(3.0) ** 2])
    z = np.array([[12.0, 0.5], [20.0, -0.8], [6.0, 2.0]])
    f = UKFSLAM(sensor_noise_cov=r, sigma_points=rule)
    f.reset(pose, pvv)
    f.update(z, ids=[0, 1, 2])
    rng = np.random.default_rng(0)
    n = 400_000
    poses = rng.multivariate_normal(pose, pvv, n)
    zs = z[None] + rng.multivariate_normal(np.zeros(2), r, (n, 3))
    lm = inverse_observe(poses[:, None, :], zs).reshape(n, 6)
    joint = np.cov(np.hstack([poses, lm]).T)
    np.testing.assert_allclose(f.x[3:], lm.mean(axis=0), atol=0.02)
    sd = np.sqrt(np.diag(joint))
    # every block: landmark marginals, landmark-landmark (through the pose) and pose cross
    np.testing.assert_allclose(f.P, joint, atol=0.04 * np.outer(sd, sd).max() ** 0.5 * 0.25,
                               rtol=0.06)


def test_ukf_single_new_landmark_is_the_joint_unscented_transform():
    rule = MerweScaled()
    pose = np.array([0.5, 0.2, -0.3])
    pvv = np.diag([0.04, 0.09, 0.002])
    z = np.array([[15.0, 0.7]])
    f = UKFSLAM(sensor_noise_cov=R)
    f.reset(pose, pvv)
    f.update(z, ids=[4])
    cov = np.zeros((5, 5))
    cov[:3, :3], cov[3:, 3:] = pvv, R
    mean, p_ll, p_xl = rule.transform(np.concatenate([pose, z[0]]), cov,
                                      lambda p: inverse_observe(p[:, :3], p[:, 3:]))
    np.testing.assert_allclose(f.x[3:], mean, rtol=1e-12)
    np.testing.assert_allclose(f.P[3:, 3:], p_ll, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(f.P[:3, 3:], p_xl[:3], rtol=1e-10, atol=1e-14)


def test_batch_moments_equal_one_transform_per_output():
    for rule in (MerweScaled(), CentralDifference()):
        mean, cov = np.array([1.0, 2.0]), np.array([[0.5, 0.1], [0.1, 0.3]])
        pts, a = rule.points(mean, cov)
        y = np.stack([np.sin(pts), pts**2, np.exp(0.1 * pts)], axis=1)  # (2n+1, 3, 2)
        m, pyy, pxy = rule.batch_moments(pts, a, y)
        for b in range(3):
            m1, pyy1, pxy1 = rule.moments(pts, a, y[:, b])
            np.testing.assert_allclose(m[b], m1, rtol=1e-12)
            np.testing.assert_allclose(pyy[b], pyy1, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(pxy[b], pxy1, rtol=1e-12, atol=1e-15)
