"""``BatchedEKFSLAM`` and ``SLAMBeliefVectorEnv`` against their single-env originals
(``EKFSLAM`` is itself held to finite differences and the exact Kalman solution in
``test_gaussian_filters``): the same inputs give the same states to round-off."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import filters
import uhs_gym  # noqa: F401
from filters import EKFSLAM
from filters.batched_ekf import BatchedEKFSLAM
from filters.vector_belief import SLAMBeliefVectorEnv

RANDOM = dict(scenario="random", randomize_field=True, collision_radius=0.25, max_steps=10**6,
              scenario_kwargs={"n_landmarks": 60}, clutter_rate=1.0)


def _drive(b=4, steps=700, seed=0):
    """Single EKFs and one batched EKF fed the same odometry and scans (resets on
    collisions included); yields both after every step."""
    envs = [gym.make("CarLikeSLAM-v0", **{**RANDOM, "collision_radius": 1.0}) for _ in range(b)]
    singles = [filters.make("ekf", e) for e in envs]
    batched = BatchedEKFSLAM(b, 60, singles[0])
    for i, e in enumerate(envs):
        _, info = e.reset(seed=seed + i)
        singles[i].reset(info["true_pose"])
        batched.reset(i, info["true_pose"])
    rng = np.random.default_rng(seed)
    k = envs[0].unwrapped.max_detections
    for _ in range(steps):
        a = rng.uniform(-1, 1, (b, 2))
        a[:, 0] = 0.6 * np.abs(a[:, 0])
        z, ids = np.zeros((b, k, 2)), np.full((b, k), -1)
        valid, u, active = np.zeros((b, k), bool), np.zeros((b, 2)), np.ones(b, bool)
        for i, e in enumerate(envs):
            obs, _, terminated, _, info = e.step(a[i])
            if terminated:
                _, info = e.reset()
                singles[i].reset(info["true_pose"])
                batched.reset(i, info["true_pose"])
                active[i] = False
                continue
            u[i] = obs["odometry"].astype(float)
            singles[i].predict(u[i], 0.025)
            if obs["scan"][0] > 0:
                m = obs["mask"] > 0
                zz = np.stack([obs["ranges"][m], obs["bearings"][m]], 1).astype(float)
                ii = obs["ids"][m].astype(int)
                singles[i].update(zz, ii)
                z[i, :len(zz)], ids[i, :len(zz)], valid[i, :len(zz)] = zz, ii, True
        batched.predict(u, 0.025, active)
        if valid.any():
            batched.update(z, ids, valid)
        yield singles, batched


def test_batched_ekf_equals_single_ekfs():
    worst, mapped = 0.0, 0
    for t, (singles, batched) in enumerate(_drive()):
        if t % 50 == 49:
            for i, f in enumerate(singles):
                n = f.n
                worst = max(worst, np.abs(f.x - batched.x[i, :n]).max(),
                            np.abs(f.P - batched.P[i, :n, :n]).max())
                np.testing.assert_array_equal(f.ids, batched.ids[i, :f.n_landmarks])
                assert not batched.P[i, n:].any() and not batched.x[i, n:].any()
                mapped = max(mapped, f.n_landmarks)
    assert worst < 1e-9 and mapped >= 15


def test_repeated_new_ids_in_one_scan_start_one_landmark():
    single, batched = EKFSLAM(), BatchedEKFSLAM(1, 10, EKFSLAM())
    single.reset(np.zeros(3))
    batched.reset(0, np.zeros(3))
    z = np.array([[10.0, 0.3], [10.2, 0.31], [7.0, -0.5]])
    ids = np.array([4, 4, 2])
    single.update(z, ids)
    batched.update(z[None], ids[None], np.ones((1, 3), bool))
    np.testing.assert_allclose(batched.x[0, :single.n], single.x, atol=1e-12)
    np.testing.assert_allclose(batched.P[0, :single.n, :single.n], single.P, atol=1e-12)
    assert batched.last_association.tolist() == [[4, -1, 2]]
    # both observed again: a duplicate of a known landmark is used twice
    single.update(z, ids)
    batched.update(z[None], ids[None], np.ones((1, 3), bool))
    np.testing.assert_allclose(batched.P[0, :single.n, :single.n], single.P, atol=1e-12)


def test_filters_grouped_by_map_size_with_only_new_landmarks_in_a_group():
    """32 filters: 16 with large maps that see only known landmarks, 16 fresh ones that
    see only new landmarks, so one size group (of at least 16) has nothing to correct."""
    b = 32
    singles = [EKFSLAM() for _ in range(b)]
    batched = BatchedEKFSLAM(b, 40, singles[0])
    rng = np.random.default_rng(4)
    for i, f in enumerate(singles):
        f.reset(np.zeros(3))
        batched.reset(i, np.zeros(3))
    z0 = np.stack([rng.uniform(5, 30, 30), rng.uniform(-3, 3, 30)], 1)
    ids0 = np.arange(30)
    big = np.arange(16)
    for i in big:  # the large maps
        singles[i].update(z0, ids0)
    zb = np.zeros((b, 30, 2))
    zb[:16] = z0
    valid = np.zeros((b, 30), bool)
    valid[:16] = True
    batched.update(zb, np.tile(ids0, (b, 1)), valid)
    z1 = z0[:5] + 0.01
    zs = np.tile(z1, (b, 1, 1))
    ids1 = np.tile(np.arange(5), (b, 1))
    for f in singles:
        f.update(z1, ids1[0])
    batched.update(zs, ids1, np.ones((b, 5), bool))
    for i, f in enumerate(singles):
        np.testing.assert_allclose(batched.x[i, :f.n], f.x, atol=1e-12)
        np.testing.assert_allclose(batched.P[i, :f.n, :f.n], f.P, atol=1e-12)


def test_refuses_what_it_does_not_batch():
    with pytest.raises(ValueError, match="known association"):
        BatchedEKFSLAM(2, 10, EKFSLAM(association="nn"))
    f = BatchedEKFSLAM(1, 5, EKFSLAM())
    f.reset(0, np.zeros(3))
    with pytest.raises(ValueError, match="capacity"):
        f.update(np.array([[[5.0, 0.0]]]), np.array([[7]]), np.ones((1, 1), bool))
    with pytest.raises(ValueError, match="filter must be 'ekf'"):
        SLAMBeliefVectorEnv(2, filter="ukf")


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_belief_env_equals_slam_belief_envs(mode):
    kwargs = {**RANDOM, "max_steps": 240, "collision_radius": 1.0}
    b = 3
    ref = gym.vector.SyncVectorEnv(
        [lambda: filters.SLAMBelief(gym.make("CarLikeSLAM-v0", **kwargs), "ekf",
                                    info_joint_cov=False, decision_period=8)] * b,
        autoreset_mode=mode)
    bat = SLAMBeliefVectorEnv(b, autoreset_mode=mode, **kwargs)
    o1, _ = ref.reset(seed=11)
    o2, _ = bat.reset(seed=11)
    rng = np.random.default_rng(2)
    ends = 0
    for _ in range(90):
        for key in o1:
            np.testing.assert_allclose(o2[key], o1[key], atol=1e-9, rtol=0)
        a = rng.uniform(-1, 1, (b, 2))
        a[:, 0] = np.abs(a[:, 0])
        o1, r1, te1, tr1, i1 = ref.step(a)
        o2, r2, te2, tr2, i2 = bat.step(a)
        np.testing.assert_allclose(r2, r1, atol=1e-9, rtol=0)
        np.testing.assert_array_equal(te2 | tr2, te1 | tr1)
        for i in np.flatnonzero(i1["_belief"]):
            bel = i1["belief"][i]
            np.testing.assert_allclose(i2["belief"]["pose_mean"][i], bel.pose_mean, atol=1e-9)
            np.testing.assert_allclose(i2["belief"]["pose_cov"][i], bel.pose_cov, atol=1e-9)
            assert i2["belief"]["n_landmarks"][i] == bel.n_landmarks
        ends += int(np.sum(te1 | tr1))
    assert ends >= 3
