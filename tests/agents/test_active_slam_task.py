"""CarLikeSLAM-ActiveSLAM-v0: its reward's potential, the confidence gate on discovery,
the accurately-mapped metric and the active loop-closing baseline."""

import math

import gymnasium as gym
import numpy as np
import pytest

import agents  # noqa: F401  (registers the tasks)
from agents.baselines import ActiveLoopCloser, FrontierExplorer, make_baselines
from agents.rewards import position_uncertainty
from filters import Belief
from uhs_gym.metrics import map_metrics


def test_position_uncertainty_is_the_log_geometric_mean_std():
    cov = np.diag([4.0, 0.25, 0.1])  # stds 2 m and 0.5 m: geometric mean 1 m
    assert position_uncertainty(cov) == pytest.approx(0.0, abs=1e-12)
    assert position_uncertainty(np.diag([0.01, 0.01, 1.0])) == pytest.approx(math.log(0.1))
    assert position_uncertainty(np.zeros((3, 3))) == pytest.approx(math.log(1e-6))


def test_uncertainty_term_telescopes_and_discovery_is_gated():
    env = gym.make("CarLikeSLAM-ActiveSLAM-v0", max_steps=1600)
    obs, info = env.reset(seed=3)
    phi0 = math.exp(2 * position_uncertainty(info["belief"].pose_cov))
    total, paid, mapped = 0.0, 0.0, 0
    rng = np.random.default_rng(0)
    while True:
        obs, r, term, trunc, info = env.step(np.array([0.0, rng.uniform(-0.3, 0.3)],
                                                     np.float32))
        t = info["reward_terms"]
        assert r == pytest.approx(sum(t.values()))
        total += t["uncertainty"]
        paid += t["discovery"]
        if term or trunc:
            break
    phi_end = math.exp(2 * position_uncertainty(info["belief"].pose_cov))
    assert total == pytest.approx(10.0 * (phi0 - phi_end), rel=1e-9, abs=1e-9)
    mapped = info["belief"].n_landmarks
    assert 0 < paid <= mapped


def test_accurately_mapped_counts_estimates_within_half_a_metre():
    truth = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    b = Belief(pose_mean=np.zeros(3), pose_cov=np.eye(3), landmark_ids=np.array([0, 1, 2]),
               landmark_means=truth + [[0.3, 0.3], [0.6, 0.0], [0.0, -0.49]],
               landmark_covs=np.tile(np.eye(2), (3, 1, 1)), joint_cov=None, counters={})
    assert map_metrics(b, truth)["accurately_mapped"] == 2.0
    assert map_metrics(b, truth, accurate_within=0.1)["accurately_mapped"] == 0.0


def test_frontier_steers_at_the_decision_rate():
    env = gym.make("CarLikeSLAM-ActiveSLAM-v0")
    pol = FrontierExplorer(env)
    assert pol.steer.dt == pytest.approx(8 * env.unwrapped.dt)


def test_the_loop_closer_closes_loops_and_refuses_bad_thresholds():
    env = gym.make("CarLikeSLAM-ActiveSLAM-v0", max_steps=4800)
    pol = make_baselines(env)["loop_closer"]
    assert isinstance(pol, ActiveLoopCloser) and pol.margin == 10.0
    obs, _ = env.reset(seed=10_000)
    pol.reset()
    while True:
        a, _ = pol.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert pol.closures >= 1 and info["event"] is None
    with pytest.raises(ValueError, match="low < high"):
        ActiveLoopCloser(env, high=0.3, low=0.5)
