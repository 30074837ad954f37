"""Every filter's inputs: the footprint passed by the registry, degenerate noise and bad
types refused, option ranges, pickling mid-run."""

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import filters
import uhs_gym
from agents import WaypointController
from tests.support import needs_gtsam
from uhs_lab import make_slam_env


def test_filters_make_passes_the_field_of_view_to_every_filter_that_takes_it():
    env = gym.make("CarLikeSLAM-v0", fov_deg=180.0)
    for name in ("ekf", "ukf", "fastslam2", "uhs"):
        f = filters.make(name, env, association="known")
        half = getattr(f, "half_fov", None) or f.local.half_fov
        assert half == pytest.approx(math.pi / 2), name
        k = getattr(f, "max_detections", None) or f.local.max_detections
        assert k == env.unwrapped.max_detections, name
    assert uhs_gym is not None


@pytest.mark.parametrize("name", ["ekf", "ukf", "fastslam1", "fastslam2", "hybrid", "uhs",
                                  pytest.param("isam2", marks=needs_gtsam)])
def test_every_filter_refuses_degenerate_noise_and_bad_types(name):
    for cov, message in ((1e-300 * np.eye(2), "sensor_noise_cov must be positive definite "
                                              r"with eigenvalues >= 1e-12"),
                         (1e300 * np.eye(2), r"sensor_noise_cov eigenvalues must be <= 1e\+06")):
        with pytest.raises(ValueError, match=message):
            filters.make(name, sensor_noise_cov=cov)
    f = filters.make(name)
    f.reset(np.zeros(3), seed=0)
    before = f.belief()
    for call, message in ((lambda: f.predict([1.0, 0.0], "0.1"), "dt must be a real number"),
                          (lambda: f.predict([1.0, 0.0], 1e9), r"dt must be in \[0, 3600\]"),
                          (lambda: f.update(np.array([[5.0, 0.1]]), ["a"]),
                           "ids must be integers"),
                          (lambda: f.update(np.array([["5", "0.1"]]), [1]), "z must be")):
        with pytest.raises(ValueError, match=message):
            call()
        assert f.belief() == before


@pytest.mark.parametrize("name, options, message", [
    ("fastslam2", dict(n_particles=10**9), r"n_particles must be an integer in \[1, 1000000\]"),
    ("ekf", dict(gate_accept=1e300), r"gate_accept must be in \(0, 1e\+06\]"),
    ("ukf", dict(max_range=1e300), r"max_range must be in \(0, 10000\]"),
    ("uhs", dict(submap_steps=10**12), r"submap_steps must be an integer in"),
    ("hybrid", dict(fusion_gate="13"), "fusion_gate must be a real number"),
    ("fastslam1", dict(fov_deg=1e9), r"fov_deg must be in \(0.0, 360.0\]"),
    ("fastslam2", dict(max_detections=0), r"max_detections must be an integer in \[1, 10000\]"),
    ("ekf", dict(max_detections=2.5), "max_detections must be an integer"),
    ("uhs", dict(max_detections=10**5), r"max_detections must be an integer in \[1, 10000\]"),
])
def test_filter_options_have_ranges(name, options, message):
    with pytest.raises(ValueError, match=message):
        filters.make(name, **options)


@pytest.mark.parametrize("name", ["ekf", "ukf", "fastslam1", "fastslam2", "hybrid", "uhs",
                                  pytest.param("isam2", marks=needs_gtsam)])
def test_envs_with_every_filter_pickle_and_copy_mid_run(name):
    import copy

    env = make_slam_env("clusters", filter=name, **({} if name in ("ekf", "ukf", "isam2")
                                                     else {"n_particles": 20}))
    ctrl = WaypointController.from_env(env)
    obs, _ = env.reset(seed=2)
    for _ in range(120):
        obs, *_ = env.step(ctrl.predict(obs)[0])
    twins = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    actions = [ctrl.predict(obs)[0] for _ in range(60)]
    for e in [env, *twins]:
        for a in actions:
            *_, info = e.step(a)
        e.final = info["belief"]
    for twin in twins:
        if name == "isam2":
            # the copy's graph is linearised afresh at the estimates; iSAM2's lazy
            # relinearisation (threshold 0.01) then drifts apart by micrometres
            np.testing.assert_allclose(twin.final.pose_mean, env.final.pose_mean, atol=1e-4)
        else:
            assert twin.final == env.final


@pytest.mark.parametrize("options, message", [
    ({"alpha": "1"}, r"sigma_options\['alpha'\] must be a real number"),
    ([1, 2], "sigma_options must be a dict"),
    ({"bogus": 1}, r"sigma_options \['bogus'\] do not apply"),
    ({"kappa": -10.0}, "kappa must be > -5"),
    ({"h": 2.0}, r"\['h'\] do not apply to sigma_points='merwe'"),
])
def test_sigma_options_are_checked_when_the_filter_is_built(options, message):
    env = gym.make("CarLikeSLAM-v0", scenario="loop")
    with pytest.raises(ValueError, match=message):
        filters.make("ukf", env, sigma_options=options)
    filters.make("ukf", env, sigma_options={"kappa": -4.0})  # n + lambda > 0 at n = 5
    filters.make("ukf", env, sigma_points="cdkf", sigma_options={"h": 2.0})


def test_a_setting_given_twice_is_refused():
    from uhs_lab import make_slam_env

    with pytest.raises(ValueError, match="n_particles is given twice"):
        make_slam_env("loop", filter="fastslam1", n_particles=10,
                      filter_options={"n_particles": 20})
    make_slam_env("loop", filter="fastslam1", n_particles=10,
                  filter_options={"n_particles": 10})  # the same value twice is one
    with pytest.raises(ValueError, match="filter_options must be a dict"):
        gym.make("CarLikeSLAM-Explore-v0", filter="fastslam2",
                 filter_options=[("n_particles", 10)])


def test_a_filter_instance_runs_in_one_wrapper():
    from filters import SLAMBelief

    f = filters.make("ekf", gym.make("CarLikeSLAM-v0", scenario="loop"))
    a = SLAMBelief(gym.make("CarLikeSLAM-v0", scenario="loop"), f)
    with pytest.raises(ValueError, match="already runs in another SLAMBelief"):
        SLAMBelief(gym.make("CarLikeSLAM-v0", scenario="loop"), f)
    with pytest.raises(ValueError, match="already wrapped in a SLAMBelief"):
        SLAMBelief(a, "ekf")
    a.reset(seed=0)
    copy.deepcopy(a).reset(seed=1)  # a copy runs its own copy of the filter
    pickle.loads(pickle.dumps(a)).reset(seed=2)
