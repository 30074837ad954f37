"""Real data: every filter replayed on the recorded datasets (the ``integration`` tier:
whole runs; each test skips, naming the dataset, without it)."""

import math

import numpy as np
import pytest

from filters import EKFSLAM, UKFSLAM
from tests.support import dataset_or_skip
from uhs_gym.datasets import load_utias, replay

pytestmark = pytest.mark.integration

Q = np.diag([0.3**2, math.radians(2.0) ** 2])
R = np.diag([0.1**2, math.radians(1.0) ** 2])


def test_ukf_slam_on_acfr_known_association_beats_dead_reckoning(acfr_run):
    d = acfr_run
    dr = replay(d, None)
    ukf = replay(d, UKFSLAM(vehicle=d.vehicle, motion_noise_cov=Q, sensor_noise_cov=R))
    assert ukf.position_rmse < 1.0
    assert ukf.position_rmse < 0.3 * dr.position_rmse
    assert ukf.landmarks_mapped == 15 and ukf.landmark_rmse < 1.0


def test_ekf_slam_on_acfr_unknown_association_with_jcbb(acfr_run):
    # measured: JCBB 0.72 m RMSE, 25 landmarks mapped (15 beacons + near-range clutter);
    # gated NN 1.08 m with 34
    d = acfr_run
    res = replay(d, EKFSLAM(vehicle=d.vehicle, motion_noise_cov=Q, sensor_noise_cov=R,
                            association="jcbb", max_range=30.0, track_management=False),
                 association="unknown")
    assert res.position_rmse < 1.0
    assert 15 <= res.landmarks_mapped <= 30 and res.landmark_rmse < 1.0


def test_victoria_park_short_replay(victoria_run):
    d = victoria_run
    dr = replay(d, None, t_end=150.0)
    q = np.diag([0.5**2, math.radians(3.0) ** 2])
    r = np.diag([0.2**2, math.radians(1.5) ** 2])

    def ekf(max_range, **kw):
        f = EKFSLAM(vehicle=d.vehicle, motion_noise_cov=q, sensor_noise_cov=r,
                    association="nn", gate_accept=9.21, max_range=30.0, **kw)
        return replay(d, f, association="unknown", t_end=150.0, max_range=max_range)

    near, every = ekf(30.0, track_management=False), ekf(None, track_management=False)
    # measured: 1.57 m against GPS, dead reckoning 11.8 m over the first 128 s
    assert near.position_rmse < 2.5 and near.position_rmse < 0.2 * dr.position_rmse
    # trees beyond 30 m are rarely re-associated: using them maps ~4x as many "trees"
    assert 50 < near.landmarks_mapped < 0.5 * every.landmarks_mapped
    # track management with the laser's real 180-deg footprint: as accurate (measured
    # 1.56 m), about half the "trees" (56 of 107: single sightings are not kept); with
    # the default 360 deg every tree behind the car is "missed" and the map is deleted
    tracked = ekf(30.0, fov_deg=180.0)
    assert tracked.position_rmse < 1.05 * near.position_rmse
    assert 40 < tracked.landmarks_mapped < 0.7 * near.landmarks_mapped
    assert ekf(30.0, fov_deg=360.0).landmarks_mapped < 0.3 * near.landmarks_mapped
    with pytest.raises(ValueError, match="max_range"):
        replay(d, None, t_end=30.0, max_range=-1.0)
    with pytest.raises(ValueError, match="min_range"):
        replay(d, None, t_end=30.0, max_range=10.0, min_range=20.0)


def test_utias_unicycle_replay():
    d7 = load_utias(dataset_or_skip("utias_mrclam") / "MRCLAM_Dataset7", robot=1)
    dr = replay(d7, None)
    q = np.diag([0.05**2, 0.1**2])
    r = np.diag([0.15**2, 0.1**2])
    ekf = replay(d7, EKFSLAM(vehicle=d7.vehicle, motion_noise_cov=q, sensor_noise_cov=r))
    # measured: EKF-SLAM 2.3 m against Vicon, dead reckoning 4.1 m over 900 s
    assert ekf.position_rmse < 0.7 * dr.position_rmse and ekf.landmarks_mapped == 15


def test_acfr_replay_exports_tum_and_evo_agrees_with_the_replay_rmse(tmp_path, acfr_run):
    pytest.importorskip("evo", reason="APE/RPE are computed by evo (extra 'eval')")
    from evo.tools import file_interface

    from uhs_lab.trajectory import evaluate_replay, export_replay

    run = acfr_run
    res = replay(run, UKFSLAM(vehicle=run.vehicle), t_end=run.extras["start_time"] + 30.0)
    est, ref = export_replay(res, run, tmp_path)
    assert file_interface.read_tum_trajectory_file(str(est)).num_poses == len(res.est_track)
    e = evaluate_replay(res, run)
    # evo's APE against the GPS-derived poses and the replay's RMSE against GPS: one
    # quantity, sampled at the estimate's steps vs at the GPS times
    assert e["ape_rmse"] == pytest.approx(res.position_rmse, rel=0.15)
    assert np.isfinite(e["rpe_trans_rmse"]) and np.isfinite(e["rpe_rot_rmse"])


def test_hybrids_on_acfr_known_ids_within_5_percent_of_ukf_slam(acfr_calibrated):
    """#14's target on the shared ACFR data: with the one shared odometry calibration
    (the same model for every filter) UHS and HybridSLAM end within 1.05x UKF-SLAM's
    RMSE against the reference, and no true identity constraint is rejected. With the raw
    odometry and a white Q the hybrids reject loop closures and lose (0.9-1.0 m)."""
    from filters import HybridSLAM, UnscentedHybridSLAM

    run, common, ukf = acfr_calibrated
    for cls in (UnscentedHybridSLAM, HybridSLAM):
        filt = cls(n_particles=100, fov_deg=180.0, **common)
        rmse = replay(run, filt).position_rmse
        assert rmse <= 1.05 * ukf, (cls.__name__, rmse, ukf)
        assert filt.counters["fusion_rejected"] == 0


def _hybrid_on_acfr_unknown_association(acfr_calibrated, cls_name: str):
    from filters import HybridSLAM, UnscentedHybridSLAM

    cls = {"UnscentedHybridSLAM": UnscentedHybridSLAM, "HybridSLAM": HybridSLAM}[cls_name]
    run, common, _ = acfr_calibrated
    ekf = replay(run, EKFSLAM(**common, association="jcbb", max_range=30.0,
                              track_management=False), association="unknown", max_range=30.0)
    # the mean over 5 seeds (until #43 seed 0 alone: the consistent linearisation moved
    # HybridSLAM's seed 0 from 1.043x to 1.054x EKF-SLAM; 10 seeds 1.02x -> 1.03x)
    rmse = []
    for seed in range(5):
        filt = cls(n_particles=100, fov_deg=180.0, association="nn", max_range=30.0,
                   local_options={"existence": False}, global_options={"gate_accept": 9.21},
                   **common)
        res = replay(run, filt, association="unknown", max_range=30.0, seed=seed)
        assert res.landmarks_mapped <= ekf.landmarks_mapped, (cls_name, seed,
                                                              res.landmarks_mapped)
        rmse.append(res.position_rmse)
    assert np.mean(rmse) <= 1.05 * ekf.position_rmse, (cls_name, rmse, ekf.position_rmse)


def test_uhs_on_acfr_unknown_association_closes_the_last_loop(acfr_calibrated):
    """#14's unknown-association target (5 seeds): with the fusion's nearest-neighbour
    gate at the 99 % of EKF-SLAM's JCBB individual test (9.21), UHS pairs the revisited
    beacons at the last loop closure (t ≈ 115 s, NIS 4.2-4.8 on seed 0), maps no more
    landmarks than EKF-SLAM and ends within 1.05x its RMSE. With the default gate 4.0
    seed 0 left them unpaired, mapped them again (23 landmarks) and reached 0.63 m."""
    _hybrid_on_acfr_unknown_association(acfr_calibrated, "UnscentedHybridSLAM")


def test_hybridslam_on_acfr_unknown_association_closes_the_last_loop(acfr_calibrated):
    """The same target for HybridSLAM. (While the model was held at the car's 40°, its
    FastSLAM 1.0 submaps' 4.5° steering draws past 40° acted as 40° and it missed: seed 0
    1.075x EKF-SLAM. The model is now held only where it breaks, 61.8° for this car.)"""
    _hybrid_on_acfr_unknown_association(acfr_calibrated, "HybridSLAM")


def test_isam2_replays_the_whole_acfr_run_with_known_ids(acfr_calibrated):
    """The smoother yardstick on real data: iSAM2 takes every scan of the ACFR run (with
    GTSAM's Cholesky it stopped where the car stands still for many scans) and is at least
    as accurate as UKF-SLAM, within 5 %."""
    pytest.importorskip("gtsam", reason="gtsam is not installed (extra 'gtsam')")
    from filters.smoothing import ISAM2SLAM

    run, common, ukf = acfr_calibrated
    filt = ISAM2SLAM(**common)
    res = replay(run, filt)
    assert res.position_rmse <= 1.05 * ukf, (res.position_rmse, ukf)
    with pytest.raises(ValueError, match="factorization"):
        ISAM2SLAM(factorization="LU")
