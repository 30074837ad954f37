"""CarLikeSLAM-v0: API contract, determinism, sensing, dead reckoning, validation."""

import contextlib
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uhs_gym
from uhs_gym import Gaussian, Mixture, Scenario, StudentT
from uhs_gym.envs import CarLikeSLAMEnv
from uhs_gym.models import motion

CONFIGS = [
    dict(scenario="loop"),
    dict(scenario="clusters", expose_ids=False),
    dict(scenario="uniform", action_mode="accel", clutter_rate=2.0, detection_prob=0.8),
    dict(scenario="corridor", fov_deg=90.0),
    dict(scenario="dense_road", sensor_noise=Mixture([0.1, 0.01], weight=0.3)),
    dict(scenario="random", randomize_field=True, motion_noise=StudentT([0.3, 0.05], dof=4)),
]


@pytest.mark.parametrize("kwargs", CONFIGS, ids=lambda k: "-".join(map(str, k.values()))[:40])
def test_gymnasium_check_env(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(CarLikeSLAMEnv(**kwargs), skip_render_check=True)


@pytest.mark.parametrize("kwargs", CONFIGS[:4], ids=lambda k: k["scenario"])
def test_sb3_check_env(kwargs):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker",
                                      reason="stable-baselines3 is not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(CarLikeSLAMEnv(**kwargs), warn=True)


def test_registered_and_reachable_without_import():
    env = gym.make("uhs_gym:CarLikeSLAM-v0", scenario="clusters")
    assert isinstance(env.unwrapped, CarLikeSLAMEnv)
    spec = gym.spec("CarLikeSLAM-v0")
    assert spec.entry_point.endswith("CarLikeSLAMEnv")


def test_observation_space_is_flat_1d_float32():
    env = gym.make("CarLikeSLAM-v0")
    for key, space in env.observation_space.spaces.items():
        assert space.dtype == np.float32 and len(space.shape) == 1, key
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("CarLikeSLAM-v0", num_envs=2, vectorization_mode=mode, scenario="loop")
    obs, info = envs.reset(seed=[1, 2])
    assert obs["ranges"].shape == (2, envs.single_observation_space["ranges"].shape[0])
    action = np.tile(np.array([0.0, 0.2], np.float32), (2, 1))
    for _ in range(16):
        obs, reward, term, trunc, info = envs.step(action)
    assert obs["scan"].shape == (2, 1) and np.all(obs["scan"] == 1.0)  # step 16: a scan
    assert np.all(obs["mask"].sum(axis=1) > 0)
    assert info["true_pose"].shape == (2, 3)
    # both envs follow the same deterministic motion; their odometry noise differs by seed
    np.testing.assert_allclose(info["true_pose"][0], info["true_pose"][1])
    assert not np.allclose(obs["odometry"][0], obs["odometry"][1])
    envs.close()


def _rollout(seed, n=200, **kw):
    env = gym.make("CarLikeSLAM-v0", scenario="loop", clutter_rate=1.0, detection_prob=0.9, **kw)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(123)  # the same action sequence for every seed
    trace = [np.concatenate([v.ravel() for v in obs.values()])]
    poses = [info["true_pose"]]
    for _ in range(n):
        obs, *_, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        trace.append(np.concatenate([v.ravel() for v in obs.values()]))
        poses.append(info["true_pose"])
    return np.array(trace), np.array(poses)


def test_same_seed_same_episode_different_seed_differs():
    a_obs, a_pose = _rollout(7)
    b_obs, b_pose = _rollout(7)
    c_obs, c_pose = _rollout(8)
    np.testing.assert_array_equal(a_obs, b_obs)
    np.testing.assert_array_equal(a_pose, b_pose)
    assert not np.array_equal(a_obs, c_obs)
    # the true trajectory depends on actions only, never on the noise draws
    np.testing.assert_array_equal(a_pose, c_pose)


def test_randomize_field_draws_new_fields_from_the_seed():
    env = gym.make("CarLikeSLAM-v0", scenario="random", randomize_field=True)
    _, i1 = env.reset(seed=1)
    _, i2 = env.reset(seed=2)
    _, i3 = env.reset(seed=1)
    assert not np.allclose(i1["true_landmarks"], i2["true_landmarks"])
    np.testing.assert_array_equal(i1["true_landmarks"], i3["true_landmarks"])


def _dead_reckon(seed, motion_noise, steps=2000):
    env = gym.make("CarLikeSLAM-v0", scenario="loop", motion_noise=motion_noise)
    base = env.unwrapped
    from agents import WaypointController

    ctrl = WaypointController.from_env(env)
    obs, info = env.reset(seed=seed)
    est = info["true_pose"].copy()
    errors = []
    for _ in range(steps):
        obs, *_, info = env.step(ctrl.predict(obs)[0])
        est = motion(est, obs["odometry"].astype(float), base.dt, base.vehicle)
        errors.append(math.dist(est[:2], info["true_pose"][:2]))
    return np.array(errors)


def test_dead_reckoning_noise_free_is_exact_and_noise_makes_error_grow():
    exact = _dead_reckon(0, Gaussian([0.0, 0.0]))
    # float32 odometry of noise-free controls: the path agrees to float32 round-off
    assert exact.max() < 1e-3
    errs = np.array([_dead_reckon(s, Gaussian([0.3, math.radians(3)])) for s in range(6)])
    rms = np.sqrt((errs**2).mean(axis=0))
    assert rms[-1] > 3 * rms[200] > 0


def test_dead_reckoning_bit_exact_with_float64_controls():
    # the world moves with exactly the controls it reports when there is no noise
    env = CarLikeSLAMEnv(scenario="clusters", motion_noise=Gaussian([0.0, 0.0]))
    env.reset(seed=0)
    est = env.true_pose
    for k in range(500):
        env.step(np.array([0.1, math.sin(k / 40)], np.float32))
        est = motion(est, np.array([env.world.speed, env.world.steer]), env.dt, env.vehicle)
    np.testing.assert_allclose(est, env.true_pose, atol=1e-12)


def test_scan_period_ranges_bearings_and_ids():
    env = CarLikeSLAMEnv(scenario="loop", sensor_noise=Gaussian([0.0, 0.0]), sensor_period=0.1)
    obs, info = env.reset(seed=0)
    assert env.steps_per_scan == 4
    for k in range(1, 9):
        obs, _, _, _, info = env.step(np.array([0.0, 0.0], np.float32))
        assert obs["scan"][0] == (1.0 if k % 4 == 0 else 0.0)
    n = int(obs["mask"].sum())
    assert n > 0 and np.all(obs["mask"][:n] == 1) and np.all(obs["mask"][n:] == 0)
    ids = obs["ids"][:n].astype(int)
    assert info["scan"] and info["n_detected"] == n
    np.testing.assert_array_equal(ids, info["detected_ids"][:n])
    assert np.all(info["detected_ids"][n:] == -2)  # empty slots, not clutter (-1)
    pose, lms = info["true_pose"], info["true_landmarks"][ids]
    d = lms - pose[:2]
    np.testing.assert_allclose(obs["ranges"][:n], np.hypot(*d.T), rtol=1e-6)
    np.testing.assert_allclose(obs["bearings"][:n],
                               uhs_gym.wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2]),
                               atol=1e-6)
    assert np.all(np.diff(obs["ranges"][:n]) >= 0)  # nearest first
    # everything in range is detected (p_d = 1, 360 deg)
    all_d = np.hypot(*(info["true_landmarks"] - pose[:2]).T)
    assert n == min(int(np.sum(all_d <= env.sensor.max_range)), env.max_detections)


def test_fov_detection_prob_clutter_and_kmax():
    # collision_radius=0: a sensing test; the car may drive through landmarks
    env = CarLikeSLAMEnv(scenario="uniform", fov_deg=90.0, max_detections=3, clutter_rate=0.0,
                         collision_radius=0.0)
    env.reset(seed=0)
    counts = []
    for _ in range(400):
        obs, *_ = env.step(np.array([0.0, 0.3], np.float32))
        if obs["scan"][0]:
            counts.append(obs["mask"].sum())
            assert np.all(np.abs(obs["bearings"][obs["mask"] > 0]) <= math.radians(45) + 0.1)
    assert max(counts) == 3  # K_max truncation
    cl = CarLikeSLAMEnv(scenario="clusters", clutter_rate=5.0, max_detections=40)
    cl.reset(seed=0)
    n_clutter = []
    for _ in range(8 * 50):
        obs, *_ = cl.step(np.array([-1.0, 0.0], np.float32))  # standing still
        if obs["scan"][0]:
            n_clutter.append(np.sum((obs["ids"] == -1) & (obs["mask"] > 0)))
    assert 4.0 < np.mean(n_clutter) < 6.0  # Poisson(5)
    pd = CarLikeSLAMEnv(scenario="uniform", detection_prob=0.5, max_detections=64)
    full = CarLikeSLAMEnv(scenario="uniform", detection_prob=1.0, max_detections=64)
    got = []
    for e in (pd, full):
        e.reset(seed=0)
        tot = 0.0
        for _ in range(8 * 40):
            obs, *_ = e.step(np.array([-1.0, 0.0], np.float32))
            tot += obs["mask"].sum()
        got.append(tot)
    assert 0.4 < got[0] / got[1] < 0.6


def test_reward_discovery_counts_each_landmark_once_and_crash_terminates():
    env = CarLikeSLAMEnv(scenario="clusters", control_cost=0.0)
    env.reset(seed=0)
    total_new, total_r = 0, 0.0
    for _ in range(600):
        _, r, term, trunc, info = env.step(np.array([-0.2, 0.0], np.float32))
        total_new += info["new_landmarks"]
        total_r += r
    assert total_new == info["n_seen"] == pytest.approx(total_r)
    assert 0 < total_new <= env.n_landmarks
    # drive straight out of the arena
    env = CarLikeSLAMEnv(scenario="clusters", arena=(-5, 5, -5, 5))
    env.reset(seed=0)
    for _ in range(1000):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term:
            break
    assert term and info["event"] == "left_arena" and r < -5
    # drive into a landmark
    lm = Scenario(landmarks=[[10.0, 0.0]], waypoints=[[20.0, 0.0]], start_pose=[0, 0, 0])
    env = CarLikeSLAMEnv(scenario=lm, collision_radius=0.5)
    env.reset(seed=0)
    for _ in range(1000):
        _, r, term, trunc, info = env.step(np.array([0.0, 0.0], np.float32))
        if term:
            break
    assert term and info["event"] == "collision"
    assert math.dist(info["true_pose"][:2], (10.0, 0.0)) < 0.5 + 0.1


def test_truncation_at_max_steps():
    env = gym.make("CarLikeSLAM-v0", scenario="clusters", max_steps=10)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[3] for _ in range(10)]
    assert flags == [False] * 9 + [True]
    env = gym.make("CarLikeSLAM-v0", scenario="clusters", max_episode_steps=5)
    env.reset(seed=0)
    assert [env.step(np.zeros(2, np.float32))[3] for _ in range(5)][-1]


def test_info_carries_ground_truth_not_in_observation():
    env = gym.make("CarLikeSLAM-v0", scenario="loop", expose_ids=False)
    obs, info = env.reset(seed=0)
    assert "ids" not in obs
    assert info["true_pose"].shape == (3,) and info["true_landmarks"].shape == (75, 2)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf]])
def test_nonfinite_action_raises(bad):
    env = gym.make("CarLikeSLAM-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(np.array(bad, np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.unwrapped.step(np.zeros(3, np.float32))


@pytest.mark.parametrize("kwargs, name", [
    (dict(scenario="nope"), "scenario"),
    (dict(sensor_range=-1.0), "sensor_range"),
    (dict(fov_deg=0.0), "fov_deg"),
    (dict(fov_deg=400.0), "fov_deg"),
    (dict(max_detections=0), "max_detections"),
    (dict(detection_prob=1.5), "detection_prob"),
    (dict(clutter_rate=-1), "clutter_rate"),
    (dict(dt=0.0), "dt"),
    (dict(sensor_period=0.03), "sensor_period"),
    (dict(action_mode="torque"), "action_mode"),
    (dict(arena=(0, -1, 0, 1)), "arena"),
    (dict(collision_radius=-0.1), "collision_radius"),
    (dict(max_steps=0), "max_steps"),
    (dict(motion_noise=0.3), "motion_noise"),
    (dict(sensor_noise=Gaussian([0.1, 0.1, 0.1])), "sensor_noise"),
    (dict(render_mode="ascii"), "render_mode"),
    (dict(scenario="loop", scenario_kwargs={"bogus": 1}), "scenario_kwargs"),
    (dict(scenario="loop", scenario_kwargs={"n_landmarks": 0}), "n_landmarks"),
    (dict(vehicle={"wheelbase": 3}), "vehicle"),
])
def test_invalid_config_names_the_parameter(kwargs, name):
    # gymnasium itself warns about an unknown render mode before the env rejects it
    warns = (pytest.warns(UserWarning, match="render_mode='ascii'") if "render_mode" in kwargs
             else contextlib.nullcontext())
    with warns, pytest.raises(ValueError, match=name):
        gym.make("CarLikeSLAM-v0", **kwargs)


def test_rgb_array_frames():
    from uhs_gym.rendering import Renderer

    env = gym.make("CarLikeSLAM-v0", scenario="loop", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    assert f0.dtype == np.uint8 and f0.ndim == 3 and f0.shape[2] == 3
    assert f0.shape[:2] == Renderer(env.unwrapped.arena).size[::-1]
    from uhs_gym.rendering import LANDMARK_COLOUR

    lm_pixels = np.all(f0 == np.array(LANDMARK_COLOUR, np.uint8), axis=-1).sum()
    assert lm_pixels >= 75 * 9  # every landmark is a 5x5 square, some may overlap
    for _ in range(40):
        env.step(np.array([0.5, 0.3], np.float32))
    f1 = env.render()
    assert f1.shape == f0.shape and np.any(f1 != f0)
    # a landmark-free field shows no landmark pixels: the pixel test can fail
    empty = gym.make("CarLikeSLAM-v0", render_mode="rgb_array", scenario=Scenario(
        landmarks=np.empty((0, 2)), waypoints=[[10.0, 0.0]], start_pose=[0, 0, 0]))
    empty.reset(seed=0)
    assert not np.any(np.all(empty.render() == np.array(LANDMARK_COLOUR, np.uint8), axis=-1))


def test_render_layers_are_drawn():
    from uhs_gym.rendering import RenderLayer

    env = gym.make("CarLikeSLAM-v0", scenario="loop", render_mode="rgb_array")
    env.reset(seed=0)
    before = env.render()
    colour = (255, 0, 255)
    env.unwrapped.set_render_layer("estimate", RenderLayer(
        path=np.array([[-30.0, -30.0], [30.0, 30.0]]), ellipse_means=np.array([[0.0, 0.0]]),
        ellipse_covs=np.array([np.diag([25.0, 4.0])]), points=np.zeros((3, 2)), color=colour))
    after = env.render()
    assert np.all(after == np.array(colour, np.uint8), axis=-1).sum() > 50
    assert not np.any(np.all(before == np.array(colour, np.uint8), axis=-1))
    with pytest.raises(ValueError, match="layer"):
        env.unwrapped.set_render_layer("bad", "not a layer")


def test_human_render_headless():
    import pygame

    from uhs_gym.rendering import Renderer

    env = gym.make("CarLikeSLAM-v0", scenario="clusters", render_mode="human")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    assert env.render() is None  # human mode draws to a window and returns nothing
    window = pygame.display.get_surface()
    assert window is not None and window.get_size() == Renderer(env.unwrapped.arena).size
    pixels = pygame.surfarray.array3d(window)
    assert pixels.std() > 0  # something was drawn
    env.close()
    assert not pygame.display.get_init()
