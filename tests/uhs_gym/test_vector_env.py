"""The natively batched ``CarLikeSLAM-v0`` (``vector_entry_point``) against B single envs
under Gymnasium's ``SyncVectorEnv``: the same seeds and actions must give the same
observations, rewards, terminations and infos — through collisions, exits, autoresets,
clutter, missed detections and non-Gaussian noise."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import uhs_gym
from uhs_gym.envs.carlike_slam_vector import CarLikeSLAMVectorEnv

RANDOM = dict(scenario="random", randomize_field=True, collision_radius=0.25, max_steps=150,
              scenario_kwargs={"n_landmarks": 60})
INFO = ("true_pose", "n_detected", "detected_ids", "new_landmarks", "n_seen", "time")


def _actions(rng, b):
    a = rng.uniform(-1, 1, (b, 2)).astype(np.float32)
    a[:, 0] = np.abs(a[:, 0])
    return a


def _compare(kwargs, steps=400, b=3, mode=AutoresetMode.NEXT_STEP, seed=3):
    ref = gym.make_vec("CarLikeSLAM-v0", num_envs=b, vectorization_mode="sync",
                       vector_kwargs={"autoreset_mode": mode}, **kwargs)
    bat = gym.make_vec("CarLikeSLAM-v0", num_envs=b, autoreset_mode=mode, **kwargs)
    assert isinstance(bat.unwrapped, CarLikeSLAMVectorEnv)
    o1, i1 = ref.reset(seed=seed)
    o2, i2 = bat.reset(seed=seed)
    rng = np.random.default_rng(0)
    events = ends = 0
    for _ in range(steps):
        for k in o1:
            np.testing.assert_allclose(o2[k], o1[k], atol=1e-9, rtol=0)
        for k in INFO:
            np.testing.assert_allclose(i2[k], i1[k], atol=1e-9, rtol=0, err_msg=k)
        a = _actions(rng, b)
        o1, r1, te1, tr1, i1 = ref.step(a)
        o2, r2, te2, tr2, i2 = bat.step(a)
        np.testing.assert_allclose(r2, r1, atol=1e-9, rtol=0)
        np.testing.assert_array_equal(te2, te1)
        np.testing.assert_array_equal(tr2, tr1)
        assert list(i2["event"]) == list(i1["event"])
        assert bat.observation_space.contains(o2)
        if mode == AutoresetMode.SAME_STEP and (te1 | tr1).any():
            for i in np.flatnonzero(te1 | tr1):
                for k in o1:
                    np.testing.assert_allclose(i2["final_obs"][i][k], i1["final_obs"][i][k],
                                               atol=1e-9, rtol=0)
                np.testing.assert_allclose(i2["final_info"]["true_pose"][i],
                                           i1["final_info"]["true_pose"][i], atol=1e-9)
        events += sum(e is not None for e in i1["event"])
        ends += int(np.sum(te1 | tr1))
    return events, ends


def test_equals_single_envs_through_truncations_and_autoresets():
    events, ends = _compare(RANDOM)
    assert ends >= 6  # every env truncates twice: the episodes after autoreset match too


def test_equals_single_envs_through_collisions_mid_cycle():
    # a 2 m collision radius in a dense field ends episodes between scans, where the
    # batched env must rewind its drawn-ahead odometry noise
    events, _ = _compare({**RANDOM, "collision_radius": 2.0, "max_steps": 400}, steps=500)
    assert events >= 3


def test_equals_single_envs_with_clutter_missed_detections_and_a_mixture():
    kwargs = {**RANDOM, "clutter_rate": 3.0, "detection_prob": 0.8,
              "motion_noise": uhs_gym.Mixture(sigma=[0.3, 0.05], weight=0.2,
                                              exp_scale=[0.5, 0.02]),
              "sensor_noise": uhs_gym.StudentT(sigma=[0.1, 0.02], dof=4.0)}
    _compare(kwargs, steps=300)


def test_equals_single_envs_in_same_step_mode_and_accel_mode():
    _compare({**RANDOM, "action_mode": "accel", "collision_radius": 1.0}, steps=350,
             mode=AutoresetMode.SAME_STEP)


def test_preset_fields_and_a_limited_field_of_view():
    _compare(dict(scenario="loop", fov_deg=180.0, max_steps=300), steps=320, b=2)


def test_make_vec_modes_and_metadata():
    env = gym.make_vec("CarLikeSLAM-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       scenario="loop")
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and info["_true_pose"].all()
    assert "true_landmarks" not in info  # read env.true_landmarks(i) instead
    assert env.unwrapped.true_landmarks(1).shape == (env.unwrapped.single_env.n_landmarks, 2)
    with pytest.raises(ValueError, match="render_mode"):
        CarLikeSLAMVectorEnv(2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="autoreset_mode"):
        CarLikeSLAMVectorEnv(2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="sensor_range"):
        CarLikeSLAMVectorEnv(2, sensor_range=-1.0)


def test_bad_actions_raise_and_change_nothing():
    env = CarLikeSLAMVectorEnv(2, scenario="loop")
    twin = CarLikeSLAMVectorEnv(2, scenario="loop")
    env.reset(seed=1)
    twin.reset(seed=1)
    for bad, match in ((np.zeros((3, 2)), "shape"), (np.array([[0.0, np.nan], [0, 0]]),
                                                      "finite"),
                       (np.array([["a", "b"], ["c", "d"]]), "real")):
        with pytest.raises(ValueError, match=match):
            env.step(bad)
    a = np.array([[0.5, 0.2], [0.1, -0.3]])
    for _ in range(20):
        o1, *_ = env.step(a)
        o2, *_ = twin.step(a)
    for k in o1:
        np.testing.assert_array_equal(o1[k], o2[k])


def test_disabled_autoreset_needs_a_masked_reset():
    env = CarLikeSLAMVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED, scenario="loop",
                               max_steps=5)
    env.reset(seed=0)
    for _ in range(5):
        *_, truncated, _ = env.step(np.zeros((2, 2)))
    assert truncated.all()
    env.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(RuntimeError, match="finished"):
        env.step(np.zeros((2, 2)))
    env.reset(options={"reset_mask": np.array([False, True])})
    env.step(np.zeros((2, 2)))
