"""SLAMBelief wrapper contract, make_slam_env and the metrics module."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from agents import WaypointController
from filters import EKFSLAM, UKFSLAM, SLAMBelief
from uhs_gym.metrics import (
    chi2_band,
    map_metrics,
    monte_carlo_summary,
    nees,
    orientation_error,
)
from uhs_lab import EpisodeRecord, make_slam_env, run_episode

WRAPPED_CHECK = ".*different from the unwrapped.*"


@pytest.mark.parametrize("filter_name, kw", [("ekf", {}), ("ukf", {"flatten": True}),
                                             ("ekf", {"expose": ("pose_mean", "pose_cov")})])
def test_wrapper_passes_gymnasium_and_sb3_checkers(filter_name, kw):
    env = make_slam_env("loop", filter=filter_name, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=WRAPPED_CHECK)
        check_env(env, skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker",
                              reason="stable-baselines3 is not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(make_slam_env("loop", filter=filter_name, **kw), warn=True)


def test_shapes_fixed_as_landmarks_accumulate_and_info_matches_obs():
    env = make_slam_env("loop", filter="ekf", k_nearest=4)
    ctrl = WaypointController.from_env(env)
    obs, info = env.reset(seed=0)
    shapes = {k: v.shape for k, v in obs.items()}
    for _ in range(800):
        obs, _, _, _, info = env.step(ctrl.predict(obs)[0])
        assert {k: v.shape for k, v in obs.items()} == shapes
        assert env.observation_space.contains(obs)
    b = info["belief"]
    assert b.n_landmarks > 4  # more than k_nearest mapped
    np.testing.assert_allclose(obs["pose_mean"], b.pose_mean, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(obs["pose_cov"], b.pose_cov[np.triu_indices(3)], rtol=1e-5,
                               atol=1e-9)
    assert obs["n_landmarks"][0] == b.n_landmarks and obs["landmark_mask"].sum() == 4
    assert obs["has_particles"][0] == 0 and obs["ess"][0] == 0
    # the four nearest landmarks, in the robot frame, nearest first (independent check)
    x, y, phi = b.pose_mean
    d = np.hypot(*(b.landmark_means - (x, y)).T)
    near = np.argsort(d)[:4]
    c, s = math.cos(phi), math.sin(phi)
    rel = [((mx - x) * c + (my - y) * s, -(mx - x) * s + (my - y) * c)
           for mx, my in b.landmark_means[near]]
    np.testing.assert_allclose(obs["landmarks"].reshape(4, 2), rel, atol=1e-4)
    # rotated covariance keeps its determinant
    cov_r = obs["landmark_covs"].reshape(4, 3)
    det_r = cov_r[:, 0] * cov_r[:, 2] - cov_r[:, 1] ** 2
    np.testing.assert_allclose(det_r, np.linalg.det(b.landmark_covs[near]), rtol=1e-3)


def test_attaching_a_filter_never_changes_the_true_trajectory():
    def poses(env):
        ctrl = WaypointController.from_env(env)
        obs, info = env.reset(seed=5)
        out = [info["true_pose"]]
        for _ in range(300):
            obs, *_, info = env.step(ctrl.predict(obs)[0])
            out.append(info["true_pose"])
        return np.array(out), obs

    raw, raw_obs = poses(gym.make("CarLikeSLAM-v0", scenario="loop", clutter_rate=1.0))
    wrapped, _ = poses(make_slam_env("loop", filter="ukf", clutter_rate=1.0))
    np.testing.assert_array_equal(raw, wrapped)


def test_dead_reckoning_is_the_odometry_integrated_from_the_start():
    """Without motion noise the odometry is the true control: dead reckoning follows the
    true path (to the observation's float32 rounding); with it, it drifts, and the
    episode records that drift beside the filter's error."""
    exact = run_episode(make_slam_env("dense_road", filter="ekf"), seed=0, max_steps=300)
    assert np.max(exact.steps["dead_reckoning_error"]) < 1e-3
    noisy = run_episode(make_slam_env("loop", filter="ekf"), seed=0, max_steps=300)
    dr = noisy.steps["dead_reckoning_error"]
    assert dr[0] < 0.01 and dr[-1] > 0.05 and np.all(np.isfinite(dr))
    assert noisy.summary["dead_reckoning_rmse"] == pytest.approx(np.sqrt(np.mean(dr**2)))


def test_same_seed_same_belief():
    beliefs = []
    for _ in range(2):
        rec = run_episode(make_slam_env("clusters", filter="ekf"), seed=11)
        beliefs.append(rec.steps["est_pose"])
    np.testing.assert_array_equal(beliefs[0], beliefs[1])


def test_wrapper_validation():
    env = gym.make("CarLikeSLAM-v0")
    with pytest.raises(ValueError, match="filter must be a filter name"):
        SLAMBelief(env, 42)
    with pytest.raises(ValueError, match="filter_options applies to a filter given by name"):
        SLAMBelief(env, EKFSLAM(), filter_options={"association": "nn"})
    with pytest.raises(ValueError, match="k_nearest"):
        SLAMBelief(env, EKFSLAM(), k_nearest=0)
    with pytest.raises(ValueError, match="expose"):
        SLAMBelief(env, EKFSLAM(), expose=("pose", "magic"))
    with pytest.raises(ValueError, match="expose_ids"):
        SLAMBelief(gym.make("CarLikeSLAM-v0", expose_ids=False), EKFSLAM())
    with pytest.raises(ValueError, match="filter must be one of"):
        make_slam_env("loop", filter="magic")


def test_wrapper_renders_estimate():
    env = make_slam_env("loop", filter="ekf", render_mode="rgb_array")
    ctrl = WaypointController.from_env(env)
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        obs, *_ = env.step(ctrl.predict(obs)[0])
    frame = env.render()
    assert np.all(frame == np.array([200, 0, 160], np.uint8), axis=-1).sum() > 20


def test_async_vector_env_with_wrapper_is_picklable():
    envs = gym.vector.AsyncVectorEnv(
        [lambda: make_slam_env("clusters", filter="ekf") for _ in range(2)])
    obs, _ = envs.reset(seed=[0, 1])
    for _ in range(10):
        obs, *_ = envs.step(np.zeros((2, 2), np.float32))
    assert obs["pose_mean"].shape == (2, 3)
    envs.close()


def test_metrics_against_hand_computed_values():
    assert orientation_error(np.array([0, 0, math.pi - 0.1]),
                             np.array([0, 0, -math.pi + 0.1])) == pytest.approx(0.2)
    assert nees(np.array([1.0, 2.0]), np.diag([1.0, 4.0])) == pytest.approx(2.0)
    lo, hi = chi2_band(2, 1)
    assert lo == pytest.approx(0.0506, abs=1e-3) and hi == pytest.approx(7.378, abs=1e-3)
    lo, hi = chi2_band(3, 50)
    assert lo < 3 < hi and hi - lo < 1.5
    mean, half = monte_carlo_summary(np.array([1.0, 2.0, 3.0, np.nan]))
    assert mean == 2.0 and half == pytest.approx(4.303 * 1.0 / math.sqrt(3), rel=1e-3)


def test_map_metrics_nearest_matching_counts_spurious():
    from filters.base import Belief

    true = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    est = np.array([[0.1, 0.0], [10.0, 0.5], [50.0, 50.0]])
    b = Belief(pose_mean=np.zeros(3), pose_cov=np.eye(3), landmark_ids=np.arange(3),
               landmark_means=est, landmark_covs=np.tile(np.eye(2) * 0.01, (3, 1, 1)))
    mm = map_metrics(b, true, by="nearest")
    assert mm["matched"] == 2 and mm["spurious"] == 1
    assert mm["map_rmse"] == pytest.approx(math.sqrt((0.01 + 0.25) / 2))
    assert mm["map_in_2sigma"] == 0.5  # 0.1 m is 1 sigma, 0.5 m is 5 sigma


def test_run_episode_record_round_trip(tmp_path):
    rec = run_episode(make_slam_env("clusters", filter="ukf"), seed=1, max_steps=300)
    assert rec.steps["nees"].shape == (300,) and rec.summary["steps"] == 300
    path = rec.save(tmp_path / "run")
    back = EpisodeRecord.load(path)
    np.testing.assert_array_equal(back.steps["est_pose"], rec.steps["est_pose"])
    assert rec.steps["pose_cov"].shape == (300, 3, 3)
    np.testing.assert_allclose(np.sqrt(np.diagonal(rec.steps["pose_cov"], axis1=1, axis2=2)),
                               rec.steps["pose_std"])
    assert set(back.final_map) == {"landmark_means", "landmark_covs", "true_landmarks"}
    assert "final_landmark_means" not in back.steps
    np.testing.assert_array_equal(back.final_map["landmark_covs"],
                                  rec.final_map["landmark_covs"])
    assert rec.final_map["landmark_covs"].shape == (len(rec.final_map["landmark_means"]), 2, 2)
    assert back.summary["position_rmse"] == pytest.approx(rec.summary["position_rmse"])
    # a raw env plus a filter works the same as the helper
    rec2 = run_episode(gym.make("CarLikeSLAM-v0", scenario="clusters"), UKFSLAM(), seed=1,
                       max_steps=50)
    assert rec2.summary["steps"] == 50
    with pytest.raises(ValueError, match="filter"):
        run_episode(gym.make("CarLikeSLAM-v0", scenario="clusters"))


def test_nees_is_never_negative_and_inf_for_singular_covariance():
    assert nees(np.array([1.0, 0.0]), np.diag([1.0, 0.0])) == math.inf
    assert nees(np.array([1.0, 1.0]), np.array([[1.0, 1.0], [1.0, 1.0 - 1e-18]])) == math.inf
    assert nees(np.array([0.3, -0.2, 0.1]), np.eye(3) * 0.01) == pytest.approx(14.0)


def test_infinite_nees_steps_are_counted_not_hidden():
    import numpy as np

    from uhs_lab import make_slam_env, run_episode

    rec = run_episode(make_slam_env("loop", filter="ekf"), seed=0, max_steps=200)
    ne = rec.steps["nees"]
    assert rec.summary["nees_nonfinite_share"] == np.mean(~np.isfinite(ne))
    assert rec.summary["nees_nonfinite_share"] > 0  # the first step's rank-2 covariance
    assert rec.summary["mean_nees"] == np.mean(ne[np.isfinite(ne)])
