"""Detection probability of a recorded detector, on a synthetic run with known rates."""

import math

import numpy as np
import pytest

from uhs_gym.datasets import RecordedRun
from uhs_gym.detection import detection_probability
from uhs_gym.models.vehicle import VehicleParams


def _run(p_by_landmark, scans=2000, seed=0):
    """A car standing at the origin facing +x; each landmark reported with its rate,
    plus one clutter detection per scan far from every landmark."""
    rng = np.random.default_rng(seed)
    lms = np.array([[3.0, 0.3], [7.0, 3.5], [11.0, -3.4], [-5.0, 0.0]])  # the last behind
    r, b = np.hypot(lms[:, 0], lms[:, 1]), np.arctan2(lms[:, 1], lms[:, 0])
    rows = []
    for s in range(scans):
        for j, p in enumerate(p_by_landmark):
            if rng.random() < p:
                rows.append([s, 0.1 * s, r[j] + rng.normal(0, 0.05), b[j], -1])
        rows.append([s, 0.1 * s, 15.0, 0.9, -1])
    times = 0.1 * np.arange(scans)
    run = RecordedRun(name="synthetic", odometry=np.column_stack([times, 0 * times, 0 * times]),
                      scan_times=times, detections=np.array(rows, dtype=float),
                      reference=np.column_stack([times, 0 * times, 0 * times]),
                      start_pose=np.zeros(3), vehicle=VehicleParams())
    track = np.column_stack([times, 0 * times, 0 * times, 0 * times])
    return run, track, lms


def test_detection_probability_recovers_known_rates_by_range():
    rates = [0.8, 0.5, 0.2, 0.9]
    run, track, lms = _run(rates)
    est = detection_probability(run, track, lms, max_range=14.0, fov_deg=180.0,
                                match_radius=0.5, bin_width=2.0)
    p, n = est.p, est.visible
    for j, rng_m in enumerate((3.02, 7.83, 11.51)):
        k = int(rng_m // 2)
        assert n[k] == 2000  # seen from every scan; the landmark behind is out of view
        assert p[k] == pytest.approx(rates[j], abs=4 * math.sqrt(rates[j] * (1 - rates[j])
                                                                 / 2000))
    assert n.sum() == 3 * 2000 and np.isnan(p[n == 0]).all()
    assert est.overall == pytest.approx(np.mean(rates[:3]), abs=0.03)
    assert est.miss_logodds == pytest.approx(-math.log(1 - est.overall))
    # 360°: the landmark behind counts too
    assert detection_probability(run, track, lms, max_range=14.0).visible.sum() == 4 * 2000


def test_detection_probability_rejects_bad_arguments():
    run, track, lms = _run([0.5, 0.5, 0.5, 0.5], scans=10)
    with pytest.raises(ValueError, match="track"):
        detection_probability(run, track[:, :3], lms, max_range=10.0)
    with pytest.raises(ValueError, match="max_range"):
        detection_probability(run, track, lms, max_range=-1.0)
    with pytest.raises(ValueError, match="fov_deg"):
        detection_probability(run, track, lms, max_range=10.0, fov_deg=0.0)
