"""The env's boundaries and settings: steps before reset or after termination, scenario
checks, documented ranges, refused actions."""

import gymnasium as gym
import numpy as np
import pytest

import uhs_gym
from uhs_gym import Scenario
from uhs_gym.envs import CarLikeSLAMEnv


def test_raw_env_refuses_steps_before_reset_and_after_termination():
    env = CarLikeSLAMEnv(scenario="clusters")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    term = False
    for _ in range(5000):  # full speed ahead until the car leaves the arena or crashes
        *_, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term:
            break
    assert term and info["event"] in ("left_arena", "collision")
    with pytest.raises(RuntimeError, match="terminated"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=1)
    env.step(np.zeros(2, np.float32))  # a new episode steps again


def test_scenarios_reject_duplicate_landmarks_and_a_landmark_at_the_start():
    with pytest.raises(ValueError, match=r"landmarks \[0, 2\] are all at \[5.0, 1.0\]"):
        Scenario(landmarks=[[5, 1], [7, 2], [5, 1]], waypoints=[[20, 0]])
    scen = Scenario(landmarks=[[0.3, 0.0], [7, 2]], waypoints=[[20, 0]], start_pose=[0, 0, 0])
    with pytest.raises(ValueError, match="collision_radius"):
        gym.make("CarLikeSLAM-v0", scenario=scen)
    gym.make("CarLikeSLAM-v0", scenario=scen, collision_radius=0.2).reset(seed=0)


@pytest.mark.parametrize("kwargs, message", [
    (dict(clutter_rate=1e9), r"clutter_rate must be in \[0, 1000\]"),
    (dict(max_detections=10**9), r"max_detections must be an integer in \[1, 10000\]"),
    (dict(sensor_range=1e300), r"sensor_range must be in \(0, 10000\]"),
    (dict(dt=1e-12), r"dt must be in \[0.0001, 1"),
    (dict(dt="0.025"), r"dt must be a real number"),
    (dict(sensor_period=1e4), r"sensor_period must be in \(0, 60\]"),
    (dict(collision_radius=1e9), r"collision_radius must be in \[0, 100\]"),
    (dict(max_steps=10**12), r"max_steps must be an integer in \[1, 1000000000\]"),
    (dict(control_cost=1e300), r"control_cost must be in \[0, 1e\+06\]"),
    (dict(scenario_seed=-1), r"scenario_seed must be an integer in \[0, inf\]"),
    (dict(scenario="random", scenario_kwargs={"n_landmarks": 10**9}), r"n_landmarks must be"),
    (dict(vehicle=uhs_gym.VehicleParams(max_speed=50.0), ), None),
])
def test_env_settings_have_documented_ranges(kwargs, message):
    if message is None:  # a valid setting, kept for contrast
        gym.make("CarLikeSLAM-v0", **{k: v for k, v in kwargs.items() if v is not None})
        return
    with pytest.raises(ValueError, match=message):
        gym.make("CarLikeSLAM-v0", **kwargs)


def test_noise_and_vehicle_ranges():
    with pytest.raises(ValueError, match=r"sigma must be in \[0, 1000\]"):
        uhs_gym.Gaussian([1e300, 0.1])
    with pytest.raises(ValueError, match="sigma must be real numbers"):
        uhs_gym.Gaussian(["a", "b"])
    with pytest.raises(ValueError, match=r"max_speed must be in \(0, 100\]"):
        uhs_gym.VehicleParams(max_speed=1e9)


@pytest.mark.parametrize("action", [["a", "b"], [1 + 1j, 0.0], [True, False]])
def test_non_numeric_or_complex_actions_are_refused(action):
    env = gym.make("CarLikeSLAM-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be 2 real numbers"):
        env.unwrapped.step(np.array(action))


def test_reset_options_take_a_start_pose_and_refuse_other_keys():
    env = gym.make("CarLikeSLAM-v0", scenario="loop")
    _, info = env.reset(seed=0, options={"start_pose": [1.0, 2.0, 0.5]})
    np.testing.assert_allclose(info["true_pose"], [1.0, 2.0, 0.5])
    _, info = env.reset(seed=0)
    np.testing.assert_allclose(info["true_pose"], env.unwrapped.scenario.start_pose)
    for options, message in (({"foo": 1}, r"unknown keys \['foo'\]"), ("x", "must be a dict"),
                             ({"start_pose": [1e9, 0, 0]}, "outside the arena"),
                             ({"start_pose": [0, 0]}, "start_pose")):
        with pytest.raises(ValueError, match=message):
            env.reset(seed=0, options=options)


def test_coordinates_beyond_the_bound_are_refused():
    from uhs_gym.scenarios import MAX_COORDINATE

    with pytest.raises(ValueError, match="landmarks must lie within"):
        Scenario(landmarks=[[1e300, 5.0]], waypoints=[[30, 0]], start_pose=[0, 0, 0])
    with pytest.raises(ValueError, match="waypoints must lie within"):
        Scenario(landmarks=[[10, 5.0]], waypoints=[[2 * MAX_COORDINATE, 0]],
                 start_pose=[0, 0, 0])
    Scenario(landmarks=[[0.5 * MAX_COORDINATE, 5.0]], waypoints=[[30, 0]], start_pose=[0, 0, 0])


@pytest.mark.parametrize("mode", ["rgb_array", "human"])
def test_envs_and_wrappers_pickle_after_rendering(mode):
    import copy
    import pickle

    from filters import SLAMBelief

    for env in (gym.make("CarLikeSLAM-v0", scenario="loop", render_mode=mode),
                SLAMBelief(gym.make("CarLikeSLAM-v0", scenario="loop", render_mode=mode),
                           "ekf")):
        env.reset(seed=0)
        env.step(np.array([0.5, 0.0], np.float32))
        frame = env.render()
        back = pickle.loads(pickle.dumps(env))
        twin = copy.deepcopy(env)
        if mode == "rgb_array":  # the surfaces are rebuilt: the same picture
            np.testing.assert_array_equal(back.render(), frame)
            np.testing.assert_array_equal(twin.render(), frame)
        env.close()
