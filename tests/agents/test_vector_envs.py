"""Gymnasium's vector envs (sync and async) and SB3's on every env id, with and without a
filter: info values keep their shapes, so batching never fails."""

import gymnasium as gym
import numpy as np
import pytest

import agents  # noqa: F401  (registers the tasks)
import uhs_gym  # noqa: F401
from filters import SLAMBelief

IDS = ["CarLikeSLAM-v0", "CarLikeSLAM-Explore-v0", "CarLikeSLAM-LoopClose-v0"]


def _with_filter(env):
    return SLAMBelief(env, "ekf", info_joint_cov=False)


@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("env_id, wrappers", [
    ("CarLikeSLAM-v0", None), ("CarLikeSLAM-v0", [_with_filter]),
    ("CarLikeSLAM-Explore-v0", None), ("CarLikeSLAM-LoopClose-v0", None)])
def test_make_vec_runs_500_steps(mode, env_id, wrappers):
    kwargs = {} if env_id == "CarLikeSLAM-v0" else {"max_steps": 300}
    env = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, wrappers=wrappers,
                       **kwargs)
    env.action_space.seed(0)
    obs, info = env.reset(seed=0)
    scans = 0
    for _ in range(500):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        assert reward.shape == (2,) and info["detected_ids"].shape[0] == 2
        scans += int(np.sum(info["scan"]))
        assert env.observation_space.contains(obs)
    assert scans >= 2 * 500 // 8 - 4  # a scan every 8 steps in each env (resets aside)
    env.close()


def test_info_detected_ids_have_a_fixed_shape():
    env = gym.make("CarLikeSLAM-v0", scenario="loop", clutter_rate=2.0)
    _, info = env.reset(seed=0)
    k = env.unwrapped.max_detections
    for _ in range(80):
        *_, info = env.step(np.array([0.0, 0.1], np.float32))
        ids = info["detected_ids"]
        assert ids.shape == (k,) and np.all(ids[info["n_detected"]:] == -2)
        assert info["scan"] or info["n_detected"] == 0


def test_sb3_vec_envs_still_work():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    from agents.train import make_vec

    for n in (1, 2):
        venv = make_vec("CarLikeSLAM-Explore-v0", "ekf", n, seed=0,
                        env_kwargs={"max_steps": 100})
        venv.reset()
        for _ in range(150):
            venv.step(np.stack([venv.action_space.sample() for _ in range(n)]))
        venv.close()


# ------------------------------------------------------------------ decision rate


def test_decision_period_holds_the_action_and_equals_the_control_rate_run():
    def make(period):
        return SLAMBelief(gym.make("CarLikeSLAM-v0", scenario="loop"), "ekf",
                          decision_period=period)

    fast, slow = make(1), make(8)
    fast.reset(seed=3)
    slow.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(12):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        total = 0.0
        for _ in range(8):
            obs_f, r, *_ , info_f = fast.step(a)
            total += r
        obs_s, r_s, *_, info_s = slow.step(a)
        assert info_s["held_steps"] == 8 and r_s == pytest.approx(total)
        assert info_s["belief"] == info_f["belief"]  # the filter saw every control step
        for k in obs_s:
            np.testing.assert_array_equal(obs_s[k], obs_f[k])
    with pytest.raises(ValueError, match="decision_period"):
        make(0)


def test_task_decision_period_sums_control_cost_and_keeps_loop_closures():
    env = gym.make("CarLikeSLAM-Explore-v0", decision_period=8, max_steps=400)
    env.reset(seed=0)
    a = np.array([-0.2, 0.3], np.float32)
    *_, info = env.step(a)
    assert info["held_steps"] == 8
    assert info["reward_terms"]["control"] == pytest.approx(-0.01 * float(a @ a) * 8)
    steps = 1
    while True:
        *_, term, trunc, info = env.step(a)
        steps += 1
        if term or trunc:
            break
    assert steps <= 400 // 8 + 1 and info["time"] <= 400 * 0.025 + 1e-9


def test_pin_threads_sets_torch_and_blas_to_one():
    torch = pytest.importorskip("torch", reason="torch is not installed (the 'rl' extra)")
    from threadpoolctl import threadpool_info

    from agents.threads import pin_threads

    pin_threads(1)
    assert torch.get_num_threads() == 1
    assert all(p["num_threads"] == 1 for p in threadpool_info())
    with pytest.raises(ValueError, match="threads"):
        pin_threads(0)
