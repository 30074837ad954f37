"""Shared fixtures: the recorded datasets, loaded once per session."""

from __future__ import annotations

import pytest

from tests.support import dataset_or_skip


@pytest.fixture(scope="session")
def acfr_run():
    """The ACFR car-park run (skips, naming what is missing, without the data)."""
    from uhs_gym.datasets import load_acfr_car_park

    return load_acfr_car_park(dataset_or_skip("acfr_car_park"))


@pytest.fixture(scope="session")
def victoria_run():
    """The Victoria Park run (skips without the data)."""
    from uhs_gym.datasets import load_victoria_park

    return load_victoria_park(dataset_or_skip("victoria_park"))


@pytest.fixture(scope="session")
def acfr_calibrated(acfr_run):
    """ACFR with the one shared odometry calibration: (run, filter kwargs, UKF-SLAM's
    RMSE with known ids)."""
    import math

    import numpy as np

    from filters import UKFSLAM
    from uhs_gym.calibration import calibrate_odometry
    from uhs_gym.datasets import replay

    cal = calibrate_odometry(acfr_run)
    run = cal.apply(acfr_run)
    common = dict(vehicle=run.vehicle, motion_noise_cov=cal.motion_noise_cov,
                  sensor_noise_cov=np.diag([0.1**2, math.radians(1.0) ** 2]))
    return run, common, replay(run, UKFSLAM(**common)).position_rmse
