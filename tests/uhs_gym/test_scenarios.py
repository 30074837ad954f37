"""Presets have the geometry DESIGN §5 states; the waypoint controller completes each route."""

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial import cKDTree

import uhs_gym
from agents import WaypointController
from uhs_gym import Scenario, list_scenarios, make_scenario


def nn_dist(points):
    d, _ = cKDTree(points).query(points, k=2)
    return d[:, 1]


def signed_area(poly):
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def test_registry_lists_every_design_preset():
    assert set(list_scenarios()) >= {"corridor", "dense_road", "loop", "loop_size", "clusters",
                                     "domestic", "uniform", "random", "double_loop"}


def test_corridor():
    s = make_scenario("corridor")
    assert s.n_landmarks == 1800 and s.sensor.max_range == 100.0
    # two lines of landmarks 5 m apart: along-road neighbour spacing is about 5 m
    assert 3.5 < np.median(nn_dist(s.landmarks)) < 5.5
    assert s.route_length > 4000
    # the thesis' figures (5.4a, 5.5a) hold the route inside about 500 x 180 m: lanes 20 m
    # apart, so every lane's landmarks are in the laser's view of its neighbours
    lo, hi = s.landmarks.min(axis=0), s.landmarks.max(axis=0)
    assert np.all(hi - lo <= [520, 180]) and np.all(hi - lo >= [480, 160])
    route = np.vstack([s.start_pose[None, :2], s.waypoints])
    assert 4400 < np.sum(np.hypot(*np.diff(route, axis=0).T)) < 4600
    # every landmark stands half_width (6 m, jitter 0.5 m) from the road's centreline
    seg = np.hypot(*np.diff(route, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.arange(0.0, cum[-1], 0.25)
    dense = np.stack([np.interp(at, cum, route[:, 0]), np.interp(at, cum, route[:, 1])], 1)
    d, _ = cKDTree(dense).query(s.landmarks)
    assert d.min() > 4.5 and d.max() < 7.0
    # about 200 landmarks in view (100 m, 180°) on the lanes: the scan keeps the nearest 64
    from uhs_gym.envs import CarLikeSLAMEnv

    env = CarLikeSLAMEnv(scenario="corridor")
    obs, info = env.reset(seed=0)
    ctrl = WaypointController.from_env(env)
    for _ in range(1200):  # 90 m along the first lane, the lanes beside it in view
        obs, _, _, _, info = env.step(ctrl.predict(obs)[0])
    while not obs["scan"][0]:
        obs, _, _, _, info = env.step(ctrl.predict(obs)[0])
    w = env.unwrapped.world
    d = np.hypot(s.landmarks[:, 0] - w.x, s.landmarks[:, 1] - w.y)
    rel = np.arctan2(s.landmarks[:, 1] - w.y, s.landmarks[:, 0] - w.x) - w.phi
    in_view = (d <= 100.0) & (np.cos(rel) >= 0)
    kept = info["detected_ids"][info["detected_ids"] >= 0]
    assert in_view.sum() > 150 and len(kept) == 64 == env.max_detections
    assert d[kept].max() <= np.sort(d[in_view])[63] + 1e-9
    # the sine road that runs away in x stays available
    away = make_scenario("corridor", width=None)
    assert np.ptp(away.landmarks[:, 0]) > 4000 and away.n_landmarks == 1800
    with pytest.raises(ValueError, match="half_width"):
        make_scenario("corridor", lane_spacing=10.0)
    with pytest.raises(ValueError, match="width"):
        make_scenario("corridor", width=30.0)


def test_dense_road():
    s = make_scenario("dense_road")
    assert s.n_landmarks == 432 and s.sensor.max_range == 200.0
    d = nn_dist(s.landmarks)
    assert d.min() >= 0.1 - 1e-9 and np.median(d) < 0.15  # as close as 0.10 m
    # about 12 per metre of road where they stand: each clump spans ~1.1 m
    clump = s.landmarks[:12]
    assert np.ptp(clump, axis=0).max() < 1.5
    assert np.all(s.motion_noise.sigma == 0) and s.sensor_noise.sigma[0] == pytest.approx(0.1)
    rev = make_scenario("dense_road", noise="zero_sensor")
    assert np.all(rev.sensor_noise.sigma == 0) and np.all(rev.motion_noise.sigma > 0)
    both = make_scenario("dense_road", noise="default")
    assert np.all(both.sensor_noise.sigma > 0) and np.all(both.motion_noise.sigma > 0)
    assert np.array_equal(both.landmarks, s.landmarks)
    with pytest.raises(ValueError, match="noise"):
        make_scenario("dense_road", noise="loud")
    w = s.waypoints
    assert np.ptp(np.vstack([w, s.start_pose[None, :2]]), axis=0).max() <= 500


def test_loop():
    s = make_scenario("loop")
    assert s.n_landmarks == 75 and s.cruise_speed == 2.0 and s.closed
    ext = np.ptp(s.waypoints, axis=0)
    assert ext[0] == pytest.approx(80, abs=1) and ext[1] == pytest.approx(70, abs=1)
    assert signed_area(s.waypoints) > 0  # counter-clockwise


def test_loop_size_keeps_density():
    dens = []
    for side in (60.0, 100.0, 200.0):
        s = make_scenario("loop_size", side=side)
        assert np.ptp(s.waypoints, axis=0) == pytest.approx([side, side], abs=1)
        dens.append(s.n_landmarks / (4 * side))
    assert np.ptp(dens) < 0.01


def test_clusters():
    s = make_scenario("clusters")
    assert s.n_landmarks <= 30 and s.sensor.max_range == 10.0
    np.testing.assert_allclose(s.start_pose[:2], [0, 0])
    assert np.all(nn_dist(s.landmarks) < 3.0)  # every landmark has a close neighbour


def test_domestic():
    s = make_scenario("domestic")
    assert np.ptp(s.landmarks, axis=0) == pytest.approx([50, 50], abs=0.2)
    assert np.median(nn_dist(s.landmarks)) == pytest.approx(1.0, abs=0.1)
    np.testing.assert_allclose(s.start_pose[:2], [11, 29])
    assert len(s.waypoints) == 13 and s.sensor.max_range == 20.0
    assert 1.5 <= s.cruise_speed <= 2.0


def test_uniform_and_random_share_the_route():
    u, r = make_scenario("uniform"), make_scenario("random")
    assert u.n_landmarks == r.n_landmarks == 64
    assert len(np.unique(u.landmarks[:, 0])) == 8 and len(np.unique(u.landmarks[:, 1])) == 8
    assert len(np.unique(r.landmarks[:, 0])) == 64
    np.testing.assert_array_equal(u.waypoints, r.waypoints)
    assert np.all(np.abs(r.landmarks) <= 40)


def test_double_loop():
    s = make_scenario("double_loop")
    assert s.n_landmarks == 94 and s.cruise_speed == 3.5 and s.n_loops == 2
    np.testing.assert_allclose(s.start_pose[:2], [0, 0])
    assert np.ptp(s.landmarks, axis=0).max() <= 100
    assert signed_area(s.waypoints) > 0


def test_generated_from_seed():
    for name in ("loop", "random", "clusters"):
        a, b, c = (make_scenario(name, seed=k) for k in (1, 1, 2))
        np.testing.assert_array_equal(a.landmarks, b.landmarks)
        assert not np.allclose(a.landmarks, c.landmarks)


def test_user_arrays_and_validation():
    s = Scenario(landmarks=[[5, 5], [10, -3]], waypoints=[[20, 0]], start_pose=[0, 0, 0])
    env = gym.make("CarLikeSLAM-v0", scenario=s)
    obs, info = env.reset(seed=0)
    assert info["true_landmarks"].shape == (2, 2)
    with pytest.raises(ValueError, match="landmarks"):
        Scenario(landmarks=[[1, 2, 3]], waypoints=[[0, 0]])
    with pytest.raises(ValueError, match="waypoints"):
        Scenario(landmarks=[[1, 2]], waypoints=[[np.nan, 0]])
    with pytest.raises(ValueError, match="start_pose"):
        Scenario(landmarks=[[1, 2]], waypoints=[[1, 0]], start_pose=[0, 0])
    with pytest.raises(ValueError, match="cruise_speed"):
        Scenario(landmarks=[[1, 2]], waypoints=[[1, 0]], cruise_speed=-1)
    with pytest.raises(ValueError, match="outside the arena"):
        Scenario(landmarks=[[1, 2]], waypoints=[[1, 0]], start_pose=[100, 0, 0],
                 arena=(-10, 10, -10, 10))
    with pytest.raises(ValueError, match="scenario"):
        make_scenario("moon")


@pytest.mark.parametrize("name", list_scenarios())
def test_waypoint_controller_completes_route(name):
    env = gym.make("CarLikeSLAM-v0", scenario=name)
    base = env.unwrapped
    ctrl = WaypointController.from_env(env)
    obs, info = env.reset(seed=0)
    for _ in range(base.max_steps):
        obs, _, terminated, truncated, info = env.step(ctrl.predict(obs)[0])
        assert not terminated, f"{name}: {info['event']} at {info['true_pose']}"
        if ctrl.done:
            break
    assert ctrl.done, f"{name}: route not finished in {base.max_steps} steps"
    # and it ends where the route ends
    assert math.dist(info["true_pose"][:2], base.scenario.route()[-1]) < 3 * base.scenario.\
        switch_distance


def test_controller_accel_mode_and_belief_pose_source():
    env = gym.make("CarLikeSLAM-v0", scenario="clusters", action_mode="accel")
    ctrl = WaypointController.from_env(env)
    obs, _ = env.reset(seed=0)
    for _ in range(env.unwrapped.max_steps):
        obs, _, term, trunc, _ = env.step(ctrl.predict(obs)[0])
        assert not term
        if ctrl.done:
            break
    assert ctrl.done
    belief_ctrl = WaypointController.from_env(env, pose="belief")
    with pytest.raises(ValueError, match="pose_mean"):
        belief_ctrl.predict(obs)
    action, _ = belief_ctrl.predict({"pose_mean": np.array([0.0, 0.0, 0.0])})
    assert action.shape == (2,) and action.dtype == np.float32
    with pytest.raises(ValueError, match="speed"):
        WaypointController([[1, 1]], lambda o: np.zeros(3), speed=50.0)
    # SB3-style episode_start resets the route
    belief_ctrl.index = 3
    belief_ctrl.predict({"pose_mean": np.array([100.0, 0.0, 0.0])}, episode_start=np.array([True]))
    assert belief_ctrl.index == 0


def test_every_preset_is_env_constructible_with_kmax_mostly_sufficient():
    # K_max should rarely truncate a scan of the preset; the corridor's lanes put about
    # 200 landmarks in view, of which the laser reports the nearest 64 (test_corridor)
    for name in sorted(set(list_scenarios()) - {"corridor"}):
        env = uhs_gym.envs.CarLikeSLAMEnv(scenario=name)
        ctrl = WaypointController.from_env(env)
        obs, _ = env.reset(seed=0)
        full, scans = 0, 0
        for _ in range(min(env.max_steps, 4000)):
            obs, *_ = env.step(ctrl.predict(obs)[0])
            if obs["scan"][0]:
                scans += 1
                full += obs["mask"].sum() == env.max_detections
        assert full / scans < 0.5, name
