"""Active SLAM: task envs, rewards, baselines, SB3 training and evaluation."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uhs_gym  # noqa: F401
from agents import WaypointController
from agents.baselines import (
    FrontierExplorer,
    GreedyInfoExplorer,
    RandomPolicy,
    SpinPolicy,
    lawnmower_controller,
    lawnmower_route,
)
from agents.rewards import ActiveSLAMReward, CoverageReward
from uhs_lab.evaluate import evaluate, run_policy

TASKS = ["CarLikeSLAM-Explore-v0", "CarLikeSLAM-LoopClose-v0", "CarLikeSLAM-ActiveSLAM-v0"]
FILTERS = [("ekf", {}), ("ukf", {}), ("fastslam1", {"n_particles": 10}),
           ("fastslam2", {"n_particles": 10}), ("hybrid", {"n_particles": 10}),
           ("uhs", {"n_particles": 10})]


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("filter_name, kw", FILTERS, ids=[f for f, _ in FILTERS])
def test_task_envs_pass_the_checkers(task, filter_name, kw):
    env = gym.make(task, filter=filter_name, max_steps=60, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped.*")
        check_env(env, skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker",
                              reason="stable-baselines3 is not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(gym.make(task, filter=filter_name, max_steps=60, **kw), warn=True)


def test_subproc_vec_env_with_two_workers():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    from agents.train import make_vec

    venv = make_vec("CarLikeSLAM-Explore-v0", "ekf", 2, seed=0, env_kwargs={"max_steps": 50})
    obs = venv.reset()
    for _ in range(60):  # across an episode end
        obs, rewards, dones, infos = venv.step(np.zeros((2, 2), np.float32))
    assert obs["pose_mean"].shape == (2, 3) and rewards.shape == (2,)
    venv.close()


def _drive(env, policy, seed, steps):
    obs, info = env.reset(seed=seed)
    rows = []
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(policy.predict(obs)[0])
        rows.append((r, info))
        if term or trunc:
            break
    return rows


def test_information_term_telescopes_and_pays_for_reobservation():
    env = gym.make("CarLikeSLAM-Explore-v0", max_steps=400)
    wrapper = env.env  # ActiveSLAMReward
    obs, info = env.reset(seed=3)
    phi0 = wrapper.potential(info["belief"])
    total_info, reobserved_gains = 0.0, []
    for _ in range(400):
        before = info["belief"].n_landmarks
        obs, r, term, trunc, info = env.step(np.array([-0.6, 0.0], np.float32))
        t = info["reward_terms"]
        total_info += t["info"]
        assert r == pytest.approx(sum(t.values()))
        if wrapper.slam.filter.counters["updates"] and info["belief"].n_landmarks == before \
                and t["discovery"] == 0 and info["n_detected"]:
            reobserved_gains.append(t["info"])
        if term or trunc:
            break
    # telescoping: the sum is start minus end potential (no farming possible)
    assert total_info == pytest.approx(phi0 - wrapper.potential(info["belief"]), abs=1e-6)
    # re-observing mapped landmarks (no new ones) reduces uncertainty: positive gain
    assert len(reobserved_gains) > 10 and np.median(reobserved_gains) > 0


def test_discovery_counts_each_landmark_once():
    env = gym.make("CarLikeSLAM-Explore-v0", max_steps=600)
    rows = _drive(env, SpinPolicy(), seed=1, steps=600)
    discovered = sum(info["reward_terms"]["discovery"] for _, info in rows)
    ids = set()
    for _, info in rows:
        ids |= set(info["belief"].landmark_ids.tolist())
    assert discovered == len(ids)


def test_spinning_in_place_earns_less_than_the_waypoint_controller():
    returns = {"spin": [], "waypoint": []}
    for seed in range(3):
        for name in returns:
            env = gym.make("CarLikeSLAM-Explore-v0", max_steps=1600)
            pol = SpinPolicy() if name == "spin" else WaypointController.from_env(
                env, pose="belief")
            returns[name].append(sum(r for r, _ in _drive(env, pol, seed, 1600)))
    assert np.mean(returns["spin"]) < np.mean(returns["waypoint"])


def test_greedy_information_explorer_maps_more_than_random():
    env = gym.make("CarLikeSLAM-Explore-v0")
    greedy = [run_policy(GreedyInfoExplorer(env), env, 200 + s)["mapped"] for s in range(4)]
    rand = [run_policy(RandomPolicy(env.action_space, s), env, 200 + s)["mapped"]
            for s in range(4)]
    assert np.mean(greedy) > np.mean(rand) + 5


def test_frontier_and_lawnmower_baselines_drive_and_map():
    env = gym.make("CarLikeSLAM-Explore-v0", max_steps=300)
    for policy in (FrontierExplorer(env), lawnmower_controller(env)):
        res = evaluate(policy, env, episodes=2)
        # 300 control steps at one decision per scan (8 steps)
        assert res["episodes"] == 2 and res["steps"][0] == math.ceil(300 / 8)
        # 300 steps at cruise speed is ~17 m, with ~20 landmarks in the 20 m laser range; a
        # policy that stood still, or a belief that mapped nothing, would fail
        assert res["path_length"][0] > 10.0, type(policy).__name__
        assert res["mapped"][0] >= 10, type(policy).__name__
    route = lawnmower_route((-50, 50, -50, 50), 20.0, 10.0)
    assert route.shape[1] == 2 and np.all(np.abs(route) <= 40)
    with pytest.raises(ValueError, match="spacing"):
        lawnmower_route((-50, 50, -50, 50), 0.0, 10.0)


def test_loop_close_bonus_at_episode_end():
    env = gym.make("CarLikeSLAM-LoopClose-v0", max_steps=100)
    rows = _drive(env, SpinPolicy(), seed=0, steps=100)
    terms = [info["reward_terms"] for _, info in rows]
    assert all(t["return"] == 0 for t in terms[:-1]) and terms[-1]["return"] < 0


def test_reward_wrapper_validation_and_coverage_reward():
    from uhs_lab import make_slam_env

    with pytest.raises(ValueError, match="w_info"):
        ActiveSLAMReward(make_slam_env("random", filter="ekf"), w_info=-1.0)
    with pytest.raises(ValueError, match="SLAMBelief"):
        ActiveSLAMReward(gym.make("CarLikeSLAM-v0"))
    env = CoverageReward(gym.make("CarLikeSLAM-v0", scenario="clusters"))
    env.reset(seed=0)
    total, info = 0.0, {}
    for _ in range(300):
        *_, info = env.step(np.array([-0.2, 0.0], np.float32))
        total += info["reward_terms"]["discovery"]
    # one point per true landmark detected for the first time, none twice
    assert total == info["n_seen"] and total >= 1


@pytest.mark.integration
def test_short_ppo_run_beats_random():
    """15k decisions of PPO (~25 s): a broken pipeline (no learning, a wrong reward or
    observation) does not clear 1.3x random and +8 over it."""
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    from agents.train import load_model, train

    # one decision per scan (the tasks' default): 300 decisions per episode
    kw = dict(n_landmarks=80, max_steps=2400, sensor_range=8.0)
    import tempfile

    with tempfile.TemporaryDirectory() as out:
        train("ppo", "CarLikeSLAM-Explore-v0", 15_000, "ekf", 1, 0, out, kw,
              eval_freq=10**9, algo_kwargs=dict(n_steps=600, batch_size=200,
                                                learning_rate=1e-3, n_epochs=5))
        env = gym.make("CarLikeSLAM-Explore-v0", **kw)
        model = load_model(f"{out}/model.zip", env)
    ppo = evaluate(model, env, episodes=10, seed=500)["return"][0]
    rnd = evaluate(RandomPolicy(env.action_space, 0), env, episodes=10, seed=500)["return"][0]
    assert ppo > 1.3 * rnd and ppo > rnd + 8
