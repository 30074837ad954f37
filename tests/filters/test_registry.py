"""The filter registry (names, options, the env's defaults, user filters) and the public
seams between filters (what a hybrid uses of its parts)."""

import ast
import importlib.util

import gymnasium as gym
import numpy as np
import pytest

import filters
import uhs_gym  # noqa: F401
from filters import EKFSLAM, UKFSLAM, FastSLAM2, SLAMBelief, UnscentedHybridSLAM
from tests.support import ROOT


def test_available_names_and_classes():
    names = filters.available()
    assert names[:6] == ["ekf", "ukf", "fastslam1", "fastslam2", "hybrid", "uhs"]
    assert ("isam2" in names) == (importlib.util.find_spec("gtsam") is not None)
    expected = {"ekf": "EKFSLAM", "ukf": "UKFSLAM", "fastslam1": "FastSLAM1",
                "fastslam2": "FastSLAM2", "hybrid": "HybridSLAM", "uhs": "UnscentedHybridSLAM",
                "isam2": "ISAM2SLAM"}
    for name in names:
        assert type(filters.make(name)).__name__ == expected[name]


def test_make_matches_the_env():
    env = gym.make("CarLikeSLAM-v0", scenario="loop", fov_deg=180.0,
                   vehicle=uhs_gym.VehicleParams(wheelbase=2.83))
    q, r = filters.matched_noise_covs(env)
    f = filters.make("fastslam2", env, n_particles=7)
    assert f.vehicle == env.unwrapped.vehicle and f.n_particles == 7
    np.testing.assert_array_equal(f.motion_noise_cov, q)
    np.testing.assert_array_equal(f.sensor_noise_cov, r)
    assert f.max_range == env.unwrapped.sensor.max_range
    assert f.half_fov == pytest.approx(np.radians(90.0))
    assert f.max_detections == env.unwrapped.max_detections
    # explicit options win over the env's
    g = filters.make("ekf", env, max_range=5.0, sensor_noise_cov=np.eye(2))
    assert g.max_range == 5.0 and np.array_equal(g.sensor_noise_cov, np.eye(2))
    # the matched covariances are the world's nominal Gaussian part, floored
    np.testing.assert_allclose(q, env.unwrapped.motion_noise.nominal_cov)
    quiet = gym.make("CarLikeSLAM-v0", scenario="loop", motion_noise=uhs_gym.Gaussian([0, 0]))
    np.testing.assert_allclose(np.diag(filters.matched_noise_covs(quiet)[0]),
                               [0.01**2, np.radians(0.1) ** 2])


def test_make_rejects_bad_names_options_and_hidden_ids():
    with pytest.raises(ValueError, match=r"filter must be one of \['ekf', 'ukf'"):
        filters.make("magic")
    with pytest.raises(ValueError, match=r"'ekf' does not take option\(s\) \['n_particles'\]"):
        filters.make("ekf", n_particles=10)
    with pytest.raises(ValueError, match="sigma_point"):  # UKF options follow **options
        filters.make("ukf", sigma_pointz="cdkf")
    hidden = gym.make("CarLikeSLAM-v0", expose_ids=False)
    with pytest.raises(ValueError, match="expose_ids"):
        filters.make("ukf", hidden)
    assert filters.make("ukf", hidden, association="nn").association == "nn"
    with pytest.raises(ValueError, match="CarLikeSLAM-v0"):
        filters.make("ekf", env=object())


def test_isam2_without_gtsam_names_the_extra(monkeypatch):
    import filters.registry as reg

    real = importlib.util.find_spec
    monkeypatch.setattr(reg.importlib.util, "find_spec",
                        lambda name, *a: None if name == "gtsam" else real(name, *a))
    assert "isam2" not in filters.available()
    with pytest.raises(ImportError, match=r'pip install -c constraints.txt -e "\.\[gtsam\]"'):
        filters.make("isam2")


def test_register_a_user_filter():
    class Mine(EKFSLAM):
        pass

    filters.register("mine_ekf", Mine)
    assert "mine_ekf" in filters.available()
    env = SLAMBelief(gym.make("CarLikeSLAM-v0", scenario="clusters"), "mine_ekf")
    assert type(env.filter) is Mine
    with pytest.raises(ValueError, match="built-in"):
        filters.register("ekf", Mine)


def test_belief_wrapper_spec_rebuilds_a_fresh_filter():
    env = SLAMBelief(gym.make("CarLikeSLAM-v0", scenario="clusters"), "fastslam2",
                     filter_options={"n_particles": 12})
    wrapper_spec = env.spec.additional_wrappers[-1]
    assert wrapper_spec.kwargs["filter"] == "fastslam2"
    assert wrapper_spec.kwargs["filter_options"] == {"n_particles": 12}
    copy = env.spec.make()
    assert copy.filter is not env.filter and copy.filter.n_particles == 12
    a, _ = env.reset(seed=4)
    b, _ = copy.reset(seed=4)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


# ------------------------------------------------------------------ public seams

def test_gaussian_set_state_is_validated_and_transactional():
    f = UKFSLAM()
    f.reset(np.zeros(3))
    f.update(np.array([[10.0, 0.2], [12.0, -0.4]]), ids=[3, 8])
    before = f.belief()
    for bad in (dict(x=np.zeros(6), P=np.eye(6), ids=[1]),
                dict(x=np.zeros(7), P=np.eye(6), ids=[1, 2]),
                dict(x=np.zeros(7), P=np.eye(7), ids=[1, 1]),
                dict(x=np.full(7, np.nan), P=np.eye(7), ids=[1, 2])):
        with pytest.raises(ValueError):
            f.set_state(**bad)
        assert f.belief() == before
    f.set_state(np.arange(7.0), np.eye(7), [5, 9], next_id=12)
    assert f.ids.tolist() == [5, 9] and f.next_id == 12 and f.n_landmarks == 2
    f.set_state(np.arange(7.0), np.eye(7), [5, 9], next_id=3)  # never moves back
    assert f.next_id == 12


def test_fastslam_pose_moments_and_resample():
    f = FastSLAM2(n_particles=50)
    f.reset(np.zeros(3), np.diag([1.0, 0.5, 0.01]), seed=0)
    mean, cov = f.pose_moments()
    w = f.weights
    np.testing.assert_allclose(mean[:2], w @ f.poses[:, :2])
    d = f.poses[:, :2] - mean[:2]
    np.testing.assert_allclose(cov[:2, :2], (d * w[:, None]).T @ d + np.einsum(
        "n,nij->ij", w, f.pose_covs)[:2, :2], atol=1e-12)
    with pytest.raises(ValueError, match="idx"):
        f.resample(np.arange(49))
    with pytest.raises(ValueError, match="idx"):
        f.resample(np.full(50, 50))
    f.resample(np.zeros(50, dtype=np.int64))
    assert np.all(f.poses == f.poses[0]) and f.resample_count == 1


def test_hybrid_uses_only_public_api_of_its_parts():
    path = ROOT / "filters" / "hybrid.py"
    tree = ast.parse(path.read_text())
    private = sorted({f"{ast.unparse(n.value)}.{n.attr}" for n in ast.walk(tree)
                      if isinstance(n, ast.Attribute) and n.attr.startswith("_")
                      and not n.attr.startswith("__")
                      and ast.unparse(n.value) not in ("self", "cls", "super()")})
    assert not private, private
    f = UnscentedHybridSLAM(n_particles=10, submap_steps=2)
    f.reset(np.zeros(3), seed=0)
    for _ in range(2):
        f.predict([1.0, 0.0], 0.1)
    f.update(np.array([[8.0, 0.1]]), ids=[2])
    assert f.global_.ids.tolist() == [2] and f.counters["fusions"] == 1
