"""The fusion diagnostics against mathematics: the projected NEES is chi-square with the
projection's dof, the rigid-offset projection reads a rigid error exactly, and the
recorder logs every fusion of a run (and the oracle fuses at the truth)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from uhs_gym.geometry import compose_point, compose_pose
from uhs_lab.fusion_diagnostics import (
    projected_nees,
    record_fusions,
    rigid_offset_nees,
    rigid_offset_projection,
    submap_truth,
)


def test_projected_nees_is_chi_square_with_the_projections_dof():
    rng = np.random.default_rng(0)
    k = 6
    n = 3 + 2 * k
    a = rng.normal(size=(n, n))
    cov = a @ a.T + 0.1 * np.eye(n)
    chol = np.linalg.cholesky(cov)
    proj = rigid_offset_projection(k)
    draws = 4000
    nees = np.array([projected_nees(chol @ rng.normal(size=n), cov, proj)
                     for _ in range(draws)])
    lo, hi = chi2.ppf([0.0005, 0.9995], 3 * draws) / draws
    assert lo < nees.mean() < hi
    # an overconfident covariance (the common mode 2x too small in variance) is seen
    over = np.array([projected_nees(chol @ rng.normal(size=n), cov / 2.0, proj)
                     for _ in range(draws)])
    assert over.mean() > hi


def test_the_rigid_offset_projection_reads_a_rigid_error_exactly():
    k = 4
    a = rigid_offset_projection(k)
    e = np.zeros(3 + 2 * k)
    e[3::2], e[4::2], e[2] = 0.3, -0.2, 0.01  # every landmark 0.3, -0.2 off; heading
    np.testing.assert_allclose(a @ e, [0.3, -0.2, 0.01])
    a0 = rigid_offset_projection(0)
    np.testing.assert_allclose(a0, np.eye(3))
    with pytest.raises(ValueError, match="n_landmarks"):
        rigid_offset_projection(-1)
    with pytest.raises(ValueError, match="must agree"):
        projected_nees(np.zeros(3), np.eye(4), np.eye(3))


def test_submap_truth_is_the_relative_state_and_nees_sees_an_offset():
    start = np.array([2.0, -1.0, 0.4])
    rel_end = np.array([3.0, 0.5, 0.2])
    rel_lm = np.array([[4.0, 1.0], [6.0, -2.0]])
    end = compose_pose(start, rel_end)
    landmarks = compose_point(start[None], rel_lm)
    truth = submap_truth(start, end, landmarks, np.array([0, 1]))
    np.testing.assert_allclose(truth, np.concatenate([rel_end, rel_lm.ravel()]), atol=1e-12)
    cov = np.eye(7) * 0.01
    assert rigid_offset_nees(truth, cov, truth) == 0.0
    shifted = truth.copy()
    shifted[3::2] += 0.1
    assert rigid_offset_nees(shifted, cov, truth) == pytest.approx(0.01 / (0.01 / 2), rel=1e-9)


def _env():
    from uhs_lab import make_slam_env

    return make_slam_env("loop", filter="uhs", n_particles=30)


def test_the_recorder_logs_every_fusion_and_the_oracle_fuses_at_the_truth():
    from uhs_lab import run_episode

    runs = {}
    for oracle in (False, True):
        env = _env()
        rec = record_fusions(env, oracle=oracle)
        run_episode(env, seed=0, max_steps=600)
        runs[oracle] = (rec, env.filter.counters["fusions"],
                        env.filter.belief().pose_mean.copy())
        env.close()
    for rec, fusions, _ in runs.values():
        assert len(rec) == fusions > 3
        assert all(np.isfinite([r.offset_nees, r.nees_before, r.nees_after]).all()
                   for r in rec)
        assert all(r.k >= 0 and r.steps > 0 and r.factor >= 1.0 for r in rec)
    # the oracle changes the estimate (not the truth): its fusions differ
    assert not np.allclose(runs[False][2], runs[True][2])
    with pytest.raises(ValueError, match="needs a hybrid filter"):
        from uhs_lab import make_slam_env

        record_fusions(make_slam_env("loop", filter="ekf"))
