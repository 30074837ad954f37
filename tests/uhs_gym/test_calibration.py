"""Odometry noise calibration recovers the noise that generated a synthetic run."""

import math

import numpy as np
import pytest

from uhs_gym.calibration import calibrate_motion_noise, calibrate_odometry
from uhs_gym.datasets import RecordedRun
from uhs_gym.models.vehicle import VehicleParams, motion


def _synthetic_run(sigma_v, sigma_steer, seconds=400.0, dt=0.025, seed=0,
                   speed_scale=1.0, steer_scale=1.0, steer_offset=0.0):
    """Measured odometry = true controls minus white noise of the given sigmas, recorded
    through a linkage: true speed = ``speed_scale`` x measured, true steering =
    ``steer_scale`` x measured + ``steer_offset``; the reference is the true path (time,
    x, y, heading)."""
    rng = np.random.default_rng(seed)
    veh = VehicleParams.acfr()
    t = np.arange(0.0, seconds, dt)
    u_true = np.column_stack([2.0 + 0.5 * np.sin(t / 7.0), 0.25 * np.sin(t / 5.0)])
    u_meas = u_true - rng.normal(0.0, [sigma_v, sigma_steer], u_true.shape)
    u_meas = np.column_stack([u_meas[:, 0] / speed_scale,
                              (u_meas[:, 1] - steer_offset) / steer_scale])
    poses = np.zeros((len(t), 3))
    for k in range(1, len(t)):
        poses[k] = motion(poses[k - 1], u_true[k - 1], dt, veh)
    gt = np.column_stack([t, poses])
    return RecordedRun(name="synthetic", odometry=np.column_stack([t, u_meas]),
                       scan_times=t[::8], detections=np.zeros((0, 5)),
                       reference=gt[:, :3], start_pose=poses[0], vehicle=veh,
                       landmarks=None, landmark_ids=None,
                       extras={"gt_pose": gt, "start_time": 0.0})


@pytest.mark.parametrize("window", [1.0, 4.0])
def test_white_odometry_noise_is_recovered_at_every_window(window):
    sv, sa = 0.2, math.radians(3.0)
    c = calibrate_motion_noise(_synthetic_run(sv, sa), window, reference_sigma=(1e-4, 1e-5))
    assert c.sigma_v == pytest.approx(sv, rel=0.25)
    assert c.sigma_steer == pytest.approx(sa, rel=0.25)
    assert c.mean_nees == pytest.approx(3.0, rel=0.3)  # consistent: 3 dof


def test_calibration_refuses_runs_without_reference_headings():
    run = _synthetic_run(0.1, 0.01, seconds=20.0)
    run.extras.pop("gt_pose")
    with pytest.raises(ValueError, match="headings"):
        calibrate_motion_noise(run)
    with pytest.raises(ValueError, match="window"):
        calibrate_motion_noise(_synthetic_run(0.1, 0.01, seconds=20.0), window=-1.0)


@pytest.mark.integration
def test_odometry_calibration_recovers_the_linkage_and_the_white_noise():
    """A speed scale, steering scale and steering offset (the error that grows faster
    than white noise) and the white noise under them are recovered; after the
    correction dead reckoning is consistent at every window length."""
    sv, sa = 0.1, math.radians(2.0)
    run = _synthetic_run(sv, sa, seconds=300.0, speed_scale=1.03, steer_scale=0.95,
                         steer_offset=math.radians(0.8))
    c = calibrate_odometry(run, windows=(1.0, 4.0), reference_sigma=(1e-4, 1e-5))
    assert c.speed_scale == pytest.approx(1.03, abs=0.01)
    assert c.steer_scale == pytest.approx(0.95, abs=0.02)
    assert math.degrees(c.steer_offset) == pytest.approx(0.8, abs=0.1)
    assert c.sigma_v == pytest.approx(sv, rel=0.3)
    assert c.sigma_steer == pytest.approx(sa, rel=0.3)
    assert c.n_windows[0] > c.n_windows[1] > 10
    for nees in c.mean_nees:
        assert nees == pytest.approx(3.0, rel=0.35)
    # without the correction the long windows are far from consistent under a white Q
    assert c.mean_nees_prior[1] > 2 * c.mean_nees[1]
    corrected = c.apply(run)
    assert corrected.odometry[:, 1] == pytest.approx(1.03 * run.odometry[:, 1], rel=0.01)
    assert run.odometry is not corrected.odometry  # the run itself is left as it was
    assert calibrate_motion_noise(corrected, 4.0, reference_sigma=(1e-4, 1e-5)).mean_nees \
        == pytest.approx(3.0, rel=0.35)


def test_odometry_calibration_rejects_bad_input():
    run = _synthetic_run(0.1, 0.01, seconds=20.0)
    with pytest.raises(ValueError, match="windows must be seconds > 0"):
        calibrate_odometry(run, windows=(1.0, 0.0))
    with pytest.raises(ValueError, match="too few"):
        calibrate_odometry(run, windows=(15.0,))
    run.extras.pop("gt_pose")
    with pytest.raises(ValueError, match="headings"):
        calibrate_odometry(run)
