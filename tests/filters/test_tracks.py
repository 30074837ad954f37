"""Gaussian track management: landmarks confirmed, expired and deleted on negative
evidence, and clutter kept out of the map (soaks in the ``slow`` tier)."""

import math

import numpy as np
import pytest

from agents import WaypointController
from filters import EKFSLAM, UKFSLAM
from filters.logodds import LogOdds
from filters.tracks import Tracks, TrackSettings
from uhs_gym.models import observe
from uhs_lab import make_slam_env

R = np.diag([0.1**2, math.radians(1.0) ** 2])


def test_tracks_confirm_expire_and_delete_on_negative_evidence():
    t = Tracks(TrackSettings(confirm_hits=2, confirm_window=3,
                                logodds=LogOdds(miss=0.6, minimum=-1.5)))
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
        LogOdds(minimum=0.5)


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
    from uhs_lab.soak import bench_soak

    (r,) = bench_soak([name], 100_000)
    assert r["max_mapped"] <= 1.5 * r["seen"] and not r["nan"]
    assert r["min_eig_rel"] >= -1e-9 and r["max_asym_rel"] <= 1e-12
    assert r["rss_end_mb"] - r["rss_start_mb"] <= 50
    assert r["rate_end"] >= 0.5 * r["rate_start"]
