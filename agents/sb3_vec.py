"""``GymnasiumVecEnv``: a Gymnasium vector env (``SAME_STEP`` autoreset) as an SB3 ``VecEnv``.

SB3 expects every env to reset inside the step that ends its episode, the last
observation in ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` for
truncations and (from its ``Monitor``) ``info["episode"]`` with the return, length and
time of a finished episode. This adapter gives all four from one batched Gymnasium
vector env (the tasks' ``vector_entry_point``), so SB3 trains on B envs stepped in one
process with no worker processes. Per-env ``info`` dicts carry ``true_pose``,
``reward_terms``, ``event``, ``time`` and, at the end of an episode, ``belief``
(a :class:`filters.Belief`).
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


def _row(info: dict, key: str, i: int):
    value = info.get(key)
    if value is None or not info.get("_" + key, np.ones(1, bool))[i]:
        return None
    return value[i]


class GymnasiumVecEnv(VecEnv):
    """An SB3 ``VecEnv`` over one Gymnasium vector env (``SAME_STEP`` autoreset).

    ``env_is_wrapped(Monitor)`` is true: the adapter writes the ``episode`` infos a
    ``Monitor`` would. ``get_attr`` / ``set_attr`` / ``env_method`` act on the vector
    env itself (one object for all indices).
    """

    def __init__(self, venv: gym.vector.VectorEnv) -> None:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"venv must autoreset in the same step (autoreset_mode="
                             f"SAME_STEP), as SB3 expects; got {mode!r}")
        self.venv = venv
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(venv.num_envs)
        self._lengths = np.zeros(venv.num_envs, dtype=np.int64)
        self._t0 = time.time()
        self._starts = np.full(venv.num_envs, self._t0)
        super().__init__(venv.num_envs, venv.single_observation_space,
                         venv.single_action_space)

    # -------------------------------------------------------------- stepping

    def reset(self):
        seeds = self._seeds
        seed = None if all(s is None for s in seeds) else list(seeds)
        if seed is not None and any(s is None for s in seed):
            raise ValueError(f"seeds must be all set or all None, got {seeds}")
        obs, info = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self._starts[:] = time.time()
        self.reset_infos = [self._env_info(info, i) for i in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        self._returns += reward
        self._lengths += 1
        infos = []
        final = info.get("final_info", {})
        now = time.time()
        for i in range(self.num_envs):
            if done[i]:
                d = self._env_info(final, i)
                d["terminal_observation"] = info["final_obs"][i]
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                d["episode"] = {"r": float(self._returns[i]), "l": int(self._lengths[i]),
                                "t": round(now - self._t0, 6)}
                fb = _row(info, "final_belief", i)
                if fb is not None:
                    d["belief"] = fb
                self._returns[i] = 0.0
                self._lengths[i] = 0
            else:
                d = self._env_info(info, i)
            infos.append(d)
        return obs, reward.astype(np.float32), done, infos

    @staticmethod
    def _env_info(info: dict, i: int) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key in ("true_pose", "time", "event", "held_steps", "n_seen",
                    "dead_reckoning_pose"):
            v = _row(info, key, i)
            if v is not None:
                out[key] = v
        terms = info.get("reward_terms")
        if terms:
            out["reward_terms"] = {k: float(v[i]) for k, v in terms.items()
                                   if not k.startswith("_")}
        return out

    def close(self) -> None:
        self.venv.close()

    # -------------------------------------------------------------- attributes

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        result = getattr(self.venv, method_name)(*args, **kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [wrapper_class is Monitor for _ in self._get_indices(indices)]

    def get_images(self) -> list[None]:
        """No frames: the batched env does not render (what ``DummyVecEnv`` returns for
        envs made with ``render_mode=None``); record with ``vec_env="dummy"`` envs."""
        return [None] * self.num_envs


def make_gymnasium_vec_env(venv: gym.vector.VectorEnv) -> GymnasiumVecEnv:
    """Wrap ``venv`` (a Gymnasium vector env with ``autoreset_mode=SAME_STEP``) as an SB3
    ``VecEnv``."""
    return GymnasiumVecEnv(venv)


__all__ = ["GymnasiumVecEnv", "make_gymnasium_vec_env"]
