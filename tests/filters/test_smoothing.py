"""The GTSAM iSAM2 smoothing reference (skipped when gtsam is not installed)."""

import numpy as np
import pytest

pytest.importorskip("gtsam", reason="gtsam is not installed (extra 'gtsam')")

from filters.smoothing import ISAM2SLAM  # noqa: E402
from uhs_lab import make_slam_env, run_episode  # noqa: E402


@pytest.mark.integration
def test_isam2_is_at_least_as_accurate_as_ekf_and_consistent():
    recs = {f: [run_episode(make_slam_env("loop", filter=f), seed=s, max_steps=1600)
                for s in range(2)] for f in ("isam2", "ekf")}

    def mean(f, k):
        return np.mean([r.summary[k] for r in recs[f]])

    assert mean("isam2", "position_rmse") <= 1.05 * mean("ekf", "position_rmse")
    assert mean("isam2", "map_rmse") <= 1.05 * mean("ekf", "map_rmse")
    assert 1.0 < mean("isam2", "mean_nees") < 6.0
    assert recs["isam2"][0].summary["mapped"] == recs["ekf"][0].summary["mapped"]


def test_isam2_interface_and_bad_input():
    f = ISAM2SLAM()
    f.reset(np.zeros(3), seed=0)
    for _ in range(8):
        f.predict([2.0, 0.05], 0.025)
    f.update(np.array([[10.0, 0.3], [5.0, -1.0]]), ids=[4, 9])
    b = f.belief()
    assert b.landmark_ids.tolist() == [4, 9] and b.landmark_covs.shape == (2, 2, 2)
    assert np.all(np.linalg.eigvalsh(b.pose_cov) > 0)
    with pytest.raises(ValueError, match="association"):
        ISAM2SLAM(association="nn")
    before = f.belief()
    with pytest.raises(ValueError, match="dt"):
        f.predict([1.0, 0.0], -1.0)
    assert f.belief() == before
