"""The iSAM2 reference under hostile input: refused degenerate observations, transactional
updates, pickling."""

import math
import pickle

import numpy as np
import pytest

from tests.support import needs_gtsam
from uhs_gym.models import observe
from uhs_lab import make_slam_env

R = np.diag([0.1**2, math.radians(1.0) ** 2])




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
