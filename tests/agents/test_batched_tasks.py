"""The tasks' ``vector_entry_point`` and the SB3 adapter against the single task envs:
the same episodes, rewards and reward terms, SB3's conventions (``terminal_observation``,
``TimeLimit.truncated``, ``episode``) and a short PPO run through ``agents.train``."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import agents  # noqa: F401  (registers the tasks)
from filters.vector_belief import SLAMBeliefVectorEnv

TASKS = ["CarLikeSLAM-Explore-v0", "CarLikeSLAM-LoopClose-v0"]


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_batched_task_equals_sync_task(task, mode):
    b, kw = 3, {"max_steps": 320, "collision_radius": 1.0}
    ref = gym.make_vec(task, num_envs=b, vectorization_mode="sync",
                       vector_kwargs={"autoreset_mode": mode}, **kw)
    bat = gym.make_vec(task, num_envs=b, autoreset_mode=mode, **kw)
    assert isinstance(bat.unwrapped, SLAMBeliefVectorEnv)
    o1, _ = ref.reset(seed=5)
    o2, _ = bat.reset(seed=5)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(100):
        a = rng.uniform(-1, 1, (b, 2)).astype(np.float32)
        a[:, 0] = 0.5 + 0.5 * np.abs(a[:, 0])
        o1, r1, te1, tr1, i1 = ref.step(a)
        o2, r2, te2, tr2, i2 = bat.step(a)
        for key in o1:
            np.testing.assert_allclose(o2[key], o1[key], atol=1e-9, rtol=0)
        np.testing.assert_allclose(r2, r1, atol=1e-9, rtol=0)
        np.testing.assert_array_equal(te2, te1)
        np.testing.assert_array_equal(tr2, tr1)
        terms1 = i1.get("reward_terms", {})
        for name in (k for k in terms1 if not k.startswith("_")):
            got = np.where(terms1["_" + name], i2["reward_terms"][name], 0.0)
            np.testing.assert_allclose(got, np.where(terms1["_" + name], terms1[name], 0.0),
                                       atol=1e-9, err_msg=name)
        ends += int(np.sum(te1 | tr1))
    assert ends >= 3


def test_an_unbatched_filter_gets_a_sync_vector_env():
    env = gym.make_vec("CarLikeSLAM-Explore-v0", num_envs=2, filter="ukf", max_steps=40)
    assert isinstance(env.unwrapped, gym.vector.SyncVectorEnv)
    env.reset(seed=0)
    env.step(np.zeros((2, 2), np.float32))


def test_sb3_adapter_equals_dummy_vec_env_of_monitored_envs():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    from agents.train import make_vec

    kw = {"max_steps": 200, "decision_period": 8, "collision_radius": 1.0}
    a = make_vec("CarLikeSLAM-Explore-v0", "ekf", 3, seed=0, env_kwargs=kw, vec_env="batched")
    b = make_vec("CarLikeSLAM-Explore-v0", "ekf", 3, seed=0, env_kwargs=kw, vec_env="dummy")
    assert a.env_is_wrapped(__import__("stable_baselines3").common.monitor.Monitor) == [True] * 3
    assert a.get_images() == [None] * 3  # the batched env does not render
    for v in (a, b):
        v.seed(7)
    oa, ob = a.reset(), b.reset()
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(110):
        act = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        oa, ra, da, ia = a.step(act)
        ob, rb, db, ib = b.step(act)
        assert a.observation_space.contains({k: v[0] for k, v in oa.items()})
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])
        np.testing.assert_allclose(ra, rb, atol=1e-5)
        np.testing.assert_array_equal(da, db)
        assert ra.dtype == np.float32 and da.dtype == bool
        for x, y in zip(ia, ib, strict=True):
            assert x["reward_terms"].keys() == y["reward_terms"].keys()
            if "terminal_observation" in y:
                episodes += 1
                for key in y["terminal_observation"]:
                    np.testing.assert_array_equal(x["terminal_observation"][key],
                                                  y["terminal_observation"][key])
                assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
                assert x["episode"]["l"] == y["episode"]["l"]
                assert abs(x["episode"]["r"] - y["episode"]["r"]) < 1e-3
                assert x["belief"].n_landmarks == y["belief"].n_landmarks
    assert episodes >= 3
    a.close()
    b.close()


def test_sb3_adapter_refuses_next_step_autoreset():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    from agents.sb3_vec import make_gymnasium_vec_env

    with pytest.raises(ValueError, match="SAME_STEP"):
        make_gymnasium_vec_env(gym.make_vec("CarLikeSLAM-Explore-v0", num_envs=2))


def test_ppo_learns_through_the_batched_env(tmp_path):
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    from agents.train import train

    model = train("ppo", "CarLikeSLAM-Explore-v0", timesteps=256, n_envs=4, out=tmp_path / "r",
                  env_kwargs={"max_steps": 160}, algo_kwargs={"n_steps": 32, "batch_size": 32,
                                                              "n_epochs": 1},
                  eval_freq=10**6, vec_env="batched")
    assert model.num_timesteps >= 256
    assert (tmp_path / "r" / "model.zip").exists()


def test_flat_observations_and_other_slot_counts_match_too():
    b, kw = 2, {"max_steps": 160, "flatten": True, "k_nearest": 4}
    ref = gym.make_vec("CarLikeSLAM-Explore-v0", num_envs=b, vectorization_mode="sync", **kw)
    bat = gym.make_vec("CarLikeSLAM-Explore-v0", num_envs=b, **kw)
    o1, _ = ref.reset(seed=1)
    o2, _ = bat.reset(seed=1)
    assert bat.single_observation_space == ref.single_observation_space
    rng = np.random.default_rng(3)
    for _ in range(40):
        a = rng.uniform(-1, 1, (b, 2)).astype(np.float32)
        o1, r1, *_ = ref.step(a)
        o2, r2, *_ = bat.step(a)
        np.testing.assert_allclose(o2, o1, atol=1e-9, rtol=0)
        np.testing.assert_allclose(r2, r1, atol=1e-9, rtol=0)
