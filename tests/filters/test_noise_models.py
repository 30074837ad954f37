"""Noise models as filter inputs: true moments for the Gaussian filters, true sampling
and densities for FastSLAM, and better estimates than the nominal model in a biased
mixture world (paired over seeds)."""

import math

import numpy as np
import pytest

import filters
from filters.landmark_store import LandmarkBlock
from uhs_gym.geometry import wrap_angle
from uhs_gym.metrics import monte_carlo_summary
from uhs_gym.models.noise import Gaussian, Mixture, StudentT
from uhs_gym.models.sensor import observe
from uhs_gym.models.vehicle import VehicleParams, motion
from uhs_lab import make_slam_env, run_episode

MOTION = Mixture([0.1, math.radians(1.0)], weight=0.3, exp_scale=[0.5, math.radians(3.0)])
SENSOR = Mixture([0.05, math.radians(0.5)], weight=0.3, exp_scale=[0.3, math.radians(2.0)])


def test_a_model_replaces_its_covariance_and_removes_its_mean():
    """EKF given a biased model == EKF given the model's covariance with the control and
    the observation shifted by the model's means (exactly)."""
    a = filters.make("ekf", motion_noise=MOTION, sensor_noise=SENSOR)
    b = filters.make("ekf", motion_noise_cov=MOTION.cov, sensor_noise_cov=SENSOR.cov)
    for f in (a, b):
        f.reset(np.zeros(3), seed=0)
    z = np.array([[10.0, 0.2], [7.0, -0.4]])
    for _ in range(3):
        a.predict([2.0, 0.1], 0.1)
        b.predict(np.array([2.0, 0.1]) - MOTION.mean, 0.1)
        a.update(z, [1, 2])
        b.update(z - SENSOR.mean, [1, 2])
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)
    np.testing.assert_allclose(a.P, b.P, atol=1e-12)


def test_bad_noise_arguments():
    with pytest.raises(ValueError, match="not both"):
        filters.make("ekf", motion_noise=MOTION, motion_noise_cov=MOTION.cov)
    with pytest.raises(ValueError, match="dof > 2"):
        filters.make("fastslam1", sensor_noise=StudentT([0.1, 0.01], dof=2.0))
    with pytest.raises(ValueError, match="NoiseModel"):
        filters.make("ukf", sensor_noise=np.eye(2))
    with pytest.raises(ValueError, match="matched"):
        filters.make("ekf", env=make_slam_env("loop", filter="ekf").unwrapped, matched="exact")


def test_fastslam1_samples_the_true_motion_model():
    """After one predict from a point the particles are motion(u - n), n ~ model."""
    f = filters.make("fastslam1", n_particles=20000, motion_noise=MOTION)
    f.reset(np.zeros(3), seed=1)
    u, dt = np.array([3.0, 0.2]), 0.5
    f.predict(u, dt)
    n = MOTION.sample(np.random.default_rng(2), 200000)
    ref = motion(np.zeros(3), u - n, dt, VehicleParams())
    got = f.belief().particle_poses
    for k in range(3):
        se = ref[:, k].std() / math.sqrt(len(got))
        assert got[:, k].mean() == pytest.approx(ref[:, k].mean(), abs=5 * se)
        assert got[:, k].std() == pytest.approx(ref[:, k].std(), rel=0.05)


def test_fastslam1_weight_is_an_unbiased_estimate_of_the_true_likelihood():
    """E[exp(weight)] = int p_noise(z - h(x, m)) N(m; mu, Sigma) dm (Monte Carlo)."""
    f = filters.make("fastslam1", n_particles=1, sensor_noise=SENSOR)
    f.reset(np.zeros(3), seed=3)
    mu, sig = np.array([8.0, 1.0]), np.array([[0.04, 0.01], [0.01, 0.02]])
    z = observe(np.zeros(3), mu) + np.array([0.2, 0.02])
    k = 200000
    lm = LandmarkBlock.empty(1, k)
    lm.means[:], lm.covs[:] = mu, sig
    f.poses = np.zeros((k, 3))
    est = np.exp(f._true_density_loglik(z[None] - SENSOR.mean, lm))
    m = np.random.default_rng(4).multivariate_normal(mu, sig, 400000)
    nu = z - observe(np.zeros(3), m)
    nu[:, 1] = wrap_angle(nu[:, 1])
    ref = np.exp(SENSOR.logpdf(nu))
    assert est.mean() == pytest.approx(ref.mean(), rel=4 * est.std() / math.sqrt(k)
                                       / est.mean() + 0.01)


@pytest.mark.integration
@pytest.mark.parametrize("name,particles", [("ekf", None), ("fastslam1", 50)])
def test_the_true_model_beats_the_nominal_one_in_a_mixture_world(name, particles):
    """Paired over seeds (same world noise): RMSE(nominal) - RMSE(true) > 0 with 95 %."""
    rmse = {}
    for matched in ("nominal", "true"):
        rmse[matched] = []
        for seed in range(6):
            env = make_slam_env("loop", filter=name, matched=matched, motion_noise=MOTION,
                                sensor_noise=SENSOR, n_particles=particles,
                                info_joint_cov=False)
            rmse[matched].append(run_episode(env, seed=seed, max_steps=800)
                                 .summary["position_rmse"])
    d = np.array(rmse["nominal"]) - np.array(rmse["true"])
    mean, half = monte_carlo_summary(d)
    assert mean - half > 0, (rmse, mean, half)


def test_matched_true_hands_the_env_models_to_the_filter():
    env = make_slam_env("loop", filter="fastslam2", matched="true", motion_noise=MOTION,
                        sensor_noise=SENSOR, n_particles=10)
    f = filters.find_slam_wrapper(env).filter
    assert f.motion_noise == MOTION and f.sensor_noise == SENSOR
    np.testing.assert_allclose(f.motion_noise_cov, MOTION.cov)
    zero = make_slam_env("loop", filter="ekf", matched="true",
                         sensor_noise=Gaussian([0.0, 0.0]))
    assert np.all(filters.find_slam_wrapper(zero).filter.sensor_noise.sigma > 0)  # floored
