"""Hostile input and long runs: bounded maps under clutter, batched UKF initialisation,
transactional iSAM2, episode boundaries."""

import importlib.util
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import filters
import uhs_gym
from agents import WaypointController
from filters import EKFSLAM, UKFSLAM
from filters.sigma_points import CentralDifference, MerweScaled
from filters.tracks import Tracks, TrackSettings
from uhs_gym import Scenario
from uhs_gym.envs import CarLikeSLAMEnv
from uhs_gym.models import inverse_observe, observe
from uhs_lab import make_slam_env

R = np.diag([0.1**2, math.radians(1.0) ** 2])

# ------------------------------------------------------------------ 1. track management


def test_tracks_confirm_expire_and_delete_on_negative_evidence():
    t = Tracks(TrackSettings(confirm_hits=2, confirm_window=3, miss=0.6, minimum=-1.5))
    t.add(3)
    none = np.zeros(3, bool)
    # landmark 0 seen on the next two scans: confirmed; 1 never again: expires after 3
    # scans; 2 missed three times in the footprint: log-odds -1.8 < -1.5, deleted
    assert not t.scan_done(np.array([True, False, False]), np.array([False, False, True])).any()
    assert not t.scan_done(np.array([True, False, False]), np.array([False, False, True])).any()
    remove = t.scan_done(none, np.array([False, False, True]))
    assert remove.tolist() == [False, False, True] and t.confirmed.tolist() == [True, False,
                                                                                  False]
    t.keep(~remove)
    assert t.scan_done(np.zeros(2, bool), np.zeros(2, bool)).tolist() == [False, True]
    with pytest.raises(ValueError, match="confirm_hits"):
        TrackSettings(confirm_hits=0)
    with pytest.raises(ValueError, match="logodds_min"):
        TrackSettings(minimum=0.5)


def test_deleting_a_landmark_removes_exactly_its_rows_and_columns():
    f = EKFSLAM(association="nn", confirm_hits=1, confirm_window=2)
    f.reset(np.zeros(3), np.diag([0.01, 0.01, 1e-3]), seed=0)
    lms = np.array([[10.0, 0.0], [0.0, 12.0], [-8.0, -3.0]])
    f.update(observe(np.zeros(3), lms), None)
    ids0 = f.ids
    f.update(observe(np.zeros(3), lms[[0, 2]]), None)  # confirms 0 and 2
    x1, P1 = f.x.copy(), f.P.copy()
    # an empty scan changes no estimate; landmark 1's window has passed: it goes, alone
    f.update(np.empty((0, 2)), None)
    assert f.ids.tolist() == [ids0[0], ids0[2]] and f.counters["deleted"] == 1
    keep = np.r_[0:5, 7:9]
    np.testing.assert_array_equal(f.x, x1[keep])
    np.testing.assert_array_equal(f.P, P1[np.ix_(keep, keep)])
    assert f.belief().landmark_ids.tolist() == [ids0[0], ids0[2]]


def test_belief_reports_confirmed_landmarks_with_a_matching_joint_covariance():
    f = UKFSLAM(association="nn")
    f.reset(np.zeros(3), np.diag([0.01, 0.01, 1e-3]), seed=0)
    lms = np.array([[10.0, 0.0], [0.0, 12.0]])
    f.update(observe(np.zeros(3), lms), None)
    b = f.belief()
    assert b.n_landmarks == 0 and b.counters["tentative"] == 2 and b.joint_cov.shape == (3, 3)
    f.update(observe(np.zeros(3), lms[:1]), None)
    f.update(observe(np.zeros(3), lms[:1]), None)  # two associations confirm landmark 0
    b = f.belief()
    assert b.n_landmarks == 1 and b.joint_cov.shape == (5, 5)
    np.testing.assert_array_equal(b.joint_cov[3:, 3:], b.landmark_covs[0])
    assert not EKFSLAM(association="known").track_management  # known ids: no clutter
    assert EKFSLAM(association="jcbb").track_management


@pytest.mark.parametrize("cls", [EKFSLAM, UKFSLAM])
@pytest.mark.parametrize("max_detections, survives", [(None, False), (3, False), (2, True)])
def test_track_management_spares_landmarks_beyond_a_full_scans_farthest_detection(
        cls, max_detections, survives):
    """Gaussian track management: landmarks 10 m and 20 m ahead are confirmed, then a
    third one 5 m away takes the 20-m one's place in a laser that keeps its nearest
    ``max_detections``: only when that limit made the scan stop short of it (2) is not
    seeing the 20-m landmark no evidence against it."""
    f = cls(association="nn", max_range=50.0, fov_deg=180.0, max_detections=max_detections,
            sensor_noise_cov=np.diag([0.01, 1e-4]))
    f.reset(np.zeros(3), np.diag([1e-4, 1e-4, 1e-6]), seed=0)
    mid, far, near = np.array([10.0, 1.0]), np.array([20.0, -4.0]), np.array([5.0, 2.0])
    for _ in range(3):
        f.update(observe(np.zeros(3), np.stack([mid, far])), None)
    assert f.belief().n_landmarks == 2
    for _ in range(12):
        f.update(observe(np.zeros(3), np.stack([near, mid])), None)
    kept = bool(np.hypot(*(f.belief().landmark_means - far).T).min() < 0.5)
    assert kept is survives


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_clutter_stays_out_of_the_gaussian_map(name):
    def run(**kw):
        env = make_slam_env("random", filter=name, clutter_rate=1.0, expose_ids=False,
                            filter_options={"association": "nn", **kw}, info_joint_cov=False)
        ctrl = WaypointController.from_env(env)
        obs, _ = env.reset(seed=1)
        for _ in range(2500):
            obs, *_, info = env.step(ctrl.predict(obs)[0])
        return info["belief"].n_landmarks, int(env.unwrapped.seen.sum())

    mapped, seen = run()
    without, _ = run(track_management=False)
    assert mapped <= 1.5 * seen
    assert without > 2 * seen  # the test can fail: clutter piles up without it


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ekf", "ukf", "fastslam1", "fastslam2", "hybrid", "uhs"])
def test_soak_1e5_steps_with_clutter_stays_bounded_and_healthy(name):
    from uhs_lab.bench import bench_soak

    (r,) = bench_soak([name], 100_000)
    assert r["max_mapped"] <= 1.5 * r["seen"] and not r["nan"]
    assert r["min_eig_rel"] >= -1e-9 and r["max_asym_rel"] <= 1e-12
    assert r["rss_end_mb"] - r["rss_start_mb"] <= 50
    assert r["rate_end"] >= 0.5 * r["rate_start"]


# ------------------------------------------------------------------ 2. batched UKF init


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


# ------------------------------------------------------------------ 3. iSAM2

needs_gtsam = pytest.mark.skipif(importlib.util.find_spec("gtsam") is None,
                                 reason="gtsam is not installed (the 'gtsam' extra)")


def _isam2_with_scans(n_scans=4):
    from filters.smoothing import ISAM2SLAM

    f = ISAM2SLAM(sensor_noise_cov=R)
    f.reset(np.zeros(3), seed=0)
    lms = np.array([[10.0, 2.0], [12.0, -3.0], [8.0, 5.0]])
    for _ in range(n_scans):
        for _ in range(8):
            f.predict([2.0, 0.02], 0.025)
        f.update(observe(f.belief().pose_mean, lms), [0, 1, 2])
    return f, lms


@needs_gtsam
def test_isam2_refuses_degenerate_observations_and_stays_usable():
    f, lms = _isam2_with_scans()
    before = f.belief()
    with pytest.raises(ValueError, match="z ranges must be >= 0.001 m"):
        f.update(np.array([[0.0, 0.1], [5.0, 0.2]]), [7, 8])
    assert f.belief() == before
    f.predict([2.0, 0.0], 0.2)
    f.update(observe(f.belief().pose_mean, lms), [0, 1, 2])  # no "key already exists"
    assert f.belief().counters["pose_nodes"] == before.counters["pose_nodes"] + 1


@needs_gtsam
def test_isam2_update_is_transactional_when_gtsam_fails():
    f, lms = _isam2_with_scans()
    ref, _ = _isam2_with_scans()

    class Failing:
        def __init__(self, isam):
            self.isam = isam

        def update(self, *args):
            self.isam.update(*args)  # gtsam has taken part of it when it fails
            raise RuntimeError("Indeterminate linear system")

        def __getattr__(self, name):
            return getattr(self.isam, name)

    f.isam = Failing(f.isam)
    for g in (f, ref):
        g.predict([2.0, 0.0], 0.2)
    before = f.belief()
    with pytest.raises(ValueError, match="unchanged"):
        f.update(observe(f.belief().pose_mean, lms), [0, 1, 2])
    assert not isinstance(f.isam, Failing)  # rebuilt from the factor log
    assert f.belief() == before
    # the failed scan left no trace: the same next scan gives what a filter that never
    # saw it gives
    for g in (f, ref):
        g.predict([2.0, 0.0], 0.2)
        g.update(observe(g.belief().pose_mean, lms), [0, 1, 2])
    np.testing.assert_allclose(f.belief().pose_mean, ref.belief().pose_mean, atol=1e-9)
    np.testing.assert_allclose(f.belief().landmark_covs, ref.belief().landmark_covs,
                               atol=1e-9)
    assert before.counters["pose_nodes"] + 1 == f.belief().counters["pose_nodes"]


@needs_gtsam
def test_isam2_pickles_and_continues_like_the_original():
    f, lms = _isam2_with_scans()
    g = pickle.loads(pickle.dumps(f))
    assert g.belief() == f.belief()
    for h in (f, g):
        h.predict([2.0, 0.05], 0.2)
        h.update(observe(h.belief().pose_mean, lms), [0, 1, 2])
    np.testing.assert_allclose(g.belief().pose_mean, f.belief().pose_mean, atol=1e-9)
    np.testing.assert_allclose(g.belief().pose_cov, f.belief().pose_cov, atol=1e-9)
    env = make_slam_env("clusters", filter="isam2")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.array([-0.2, 0.0], np.float32))
    copy = pickle.loads(pickle.dumps(env))
    assert copy.filter.belief() == env.filter.belief()


# ------------------------------------------------------------------ 6. episode boundaries


def test_raw_env_refuses_steps_before_reset_and_after_termination():
    env = CarLikeSLAMEnv(scenario="clusters")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    term = False
    for _ in range(5000):  # full speed ahead until the car leaves the arena or crashes
        *_, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term:
            break
    assert term and info["event"] in ("left_arena", "collision")
    with pytest.raises(RuntimeError, match="terminated"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=1)
    env.step(np.zeros(2, np.float32))  # a new episode steps again


def test_scenarios_reject_duplicate_landmarks_and_a_landmark_at_the_start():
    with pytest.raises(ValueError, match=r"landmarks \[0, 2\] are all at \[5.0, 1.0\]"):
        Scenario(landmarks=[[5, 1], [7, 2], [5, 1]], waypoints=[[20, 0]])
    scen = Scenario(landmarks=[[0.3, 0.0], [7, 2]], waypoints=[[20, 0]], start_pose=[0, 0, 0])
    with pytest.raises(ValueError, match="collision_radius"):
        gym.make("CarLikeSLAM-v0", scenario=scen)
    gym.make("CarLikeSLAM-v0", scenario=scen, collision_radius=0.2).reset(seed=0)


def test_filters_make_passes_the_field_of_view_to_every_filter_that_takes_it():
    env = gym.make("CarLikeSLAM-v0", fov_deg=180.0)
    for name in ("ekf", "ukf", "fastslam2", "uhs"):
        f = filters.make(name, env, association="known")
        half = getattr(f, "half_fov", None) or f.local.half_fov
        assert half == pytest.approx(math.pi / 2), name
        k = getattr(f, "max_detections", None) or f.local.max_detections
        assert k == env.unwrapped.max_detections, name
    assert uhs_gym is not None


# ------------------------------------------------------------------ 5. limits on settings


@pytest.mark.parametrize("kwargs, message", [
    (dict(clutter_rate=1e9), r"clutter_rate must be in \[0, 1000\]"),
    (dict(max_detections=10**9), r"max_detections must be an integer in \[1, 10000\]"),
    (dict(sensor_range=1e300), r"sensor_range must be in \(0, 10000\]"),
    (dict(dt=1e-12), r"dt must be in \[0.0001, 1"),
    (dict(dt="0.025"), r"dt must be a real number"),
    (dict(sensor_period=1e4), r"sensor_period must be in \(0, 60\]"),
    (dict(collision_radius=1e9), r"collision_radius must be in \[0, 100\]"),
    (dict(max_steps=10**12), r"max_steps must be an integer in \[1, 1000000000\]"),
    (dict(control_cost=1e300), r"control_cost must be in \[0, 1e\+06\]"),
    (dict(scenario_seed=-1), r"scenario_seed must be an integer in \[0, inf\]"),
    (dict(scenario="random", scenario_kwargs={"n_landmarks": 10**9}), r"n_landmarks must be"),
    (dict(vehicle=uhs_gym.VehicleParams(max_speed=50.0), ), None),
])
def test_env_settings_have_documented_ranges(kwargs, message):
    if message is None:  # a valid setting, kept for contrast
        gym.make("CarLikeSLAM-v0", **{k: v for k, v in kwargs.items() if v is not None})
        return
    with pytest.raises(ValueError, match=message):
        gym.make("CarLikeSLAM-v0", **kwargs)


def test_noise_and_vehicle_ranges():
    with pytest.raises(ValueError, match=r"sigma must be in \[0, 1000\]"):
        uhs_gym.Gaussian([1e300, 0.1])
    with pytest.raises(ValueError, match="sigma must be real numbers"):
        uhs_gym.Gaussian(["a", "b"])
    with pytest.raises(ValueError, match=r"max_speed must be in \(0, 100\]"):
        uhs_gym.VehicleParams(max_speed=1e9)


@pytest.mark.parametrize("action", [["a", "b"], [1 + 1j, 0.0], [True, False]])
def test_non_numeric_or_complex_actions_are_refused(action):
    env = gym.make("CarLikeSLAM-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be 2 real numbers"):
        env.unwrapped.step(np.array(action))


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
