"""``CarLikeSLAMVectorEnv``: ``CarLikeSLAM-v0`` natively batched (``vector_entry_point``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from uhs_gym.envs.batched_worlds import EVENTS, BatchedWorlds
from uhs_gym.envs.carlike_slam import NO_DETECTION, CarLikeSLAMEnv

OBS_KEYS = ("odometry", "scan", "ranges", "bearings", "mask", "ids")
#: per-step info keys (those of ``CarLikeSLAM-v0`` but ``true_landmarks``)
INFO_KEYS = ("true_pose", "scan", "n_detected", "detected_ids", "new_landmarks", "n_seen",
             "time", "event")
_EVENT_NAMES = np.array(EVENTS, dtype=object)


def seeds_for(seed: int | list | None, num_envs: int) -> list[int | None]:
    """Per-env reset seeds as Gymnasium's vector envs derive them: ``seed + i`` from an
    int, a list of ``num_envs`` seeds as given, ``None`` for all from ``None``."""
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(num_envs)]
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"seed must be an int, None or a list of {num_envs} seeds, got "
                         f"{len(seeds)} seeds")
    return seeds


def check_autoreset_mode(value: AutoresetMode | str) -> AutoresetMode:
    """``value`` as an ``AutoresetMode`` (its enum or its value, e.g. ``"SameStep"``)."""
    try:
        return AutoresetMode(value)
    except ValueError:
        raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, "
                         f"got {value!r}") from None


def reset_mask(options: dict | None, num_envs: int) -> tuple[np.ndarray, dict | None]:
    """The envs a vector ``reset(options=...)`` resets — ``options["reset_mask"]``
    ``(num_envs,)``, all by default — and the options left for each env's own reset."""
    opts = dict(options or {})
    mask = opts.pop("reset_mask", None)
    mask = np.ones(num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if mask.shape != (num_envs,):
        raise ValueError(f"options['reset_mask'] must have shape ({num_envs},), "
                         f"got {mask.shape}")
    return mask, opts or None


class CarLikeSLAMVectorEnv(VectorEnv):
    """``num_envs`` ``CarLikeSLAM-v0`` worlds stepped in one numpy call each step
    (:class:`~uhs_gym.envs.batched_worlds.BatchedWorlds`), the vector env
    ``gym.make_vec("CarLikeSLAM-v0", num_envs=B)`` builds by default.

    For the same seeds and actions it gives the observations, rewards, terminations and
    infos of ``gym.make_vec(..., vectorization_mode="sync")`` (to round-off), at a
    fraction of the cost. Differences from the single env: rendering is off
    (``render_mode`` must be ``None``); ``info`` holds :data:`INFO_KEYS` (each with its
    ``_key`` mask) but not ``true_landmarks``, which would copy every field every step —
    read :meth:`true_landmarks` instead; ``reset(options=...)`` takes a ``start_pose``
    for all envs, or ``reset_mask`` (with ``autoreset_mode=DISABLED``).

    Args:
        num_envs: B.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (Gymnasium's default),
            ``SAME_STEP`` (the finished episode's last observation and info in
            ``info["final_obs"]`` / ``info["final_info"]``, as SB3 expects) or
            ``DISABLED``; a string of one of these works too.
        **env_kwargs: ``CarLikeSLAM-v0``'s arguments (checked as it checks them).

    Example:
        >>> import gymnasium as gym, numpy as np, uhs_gym
        >>> envs = gym.make_vec("CarLikeSLAM-v0", num_envs=4, scenario="loop")
        >>> type(envs.unwrapped).__name__
        'CarLikeSLAMVectorEnv'
        >>> obs, info = envs.reset(seed=0)
        >>> obs["ranges"].shape[0], info["true_pose"].shape
        (4, (4, 3))
        >>> obs, reward, terminated, truncated, info = envs.step(np.zeros((4, 2)))
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, autoreset_mode: AutoresetMode | str =
                 AutoresetMode.NEXT_STEP, max_episode_steps: int | None = None,
                 **env_kwargs: Any) -> None:
        mode = check_autoreset_mode(autoreset_mode)
        if max_episode_steps is not None:  # gym.make_vec passes the spec's limit
            env_kwargs.setdefault("max_steps", max_episode_steps)
        self.worlds = BatchedWorlds(num_envs, **env_kwargs)
        self.num_envs = self.worlds.num_envs
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.single_observation_space = self.worlds.observation_space
        self.single_action_space = self.worlds.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._keys = [k for k in OBS_KEYS if k in self.single_observation_space.spaces]
        self._pending = np.zeros(self.num_envs, dtype=bool)  # NEXT_STEP: reset these next

    # ------------------------------------------------------------------ helpers

    @property
    def single_env(self) -> CarLikeSLAMEnv:
        """World 0's ``CarLikeSLAMEnv`` (configuration: ``dt``, ``arena``, ``sensor``...)."""
        return self.worlds.template

    def true_landmarks(self, index: int) -> np.ndarray:
        """True landmarks ``(L, 2)`` of env ``index`` (ground truth, read-only)."""
        return self.worlds.world_landmarks(index)

    def _reset_into(self, i: int, obs: dict, seed=None, options=None) -> None:
        single, _ = self.worlds.reset(i, seed=seed, options=options)
        for k in self._keys:
            obs[k][i] = single[k]

    def _infos(self, step: dict | None, rows: np.ndarray) -> dict[str, Any]:
        """The vector info of the current state; ``rows`` (B,) marks envs whose values
        come from ``step`` (the others were just reset)."""
        w = self.worlds
        b = self.num_envs
        k = w.max_detections
        if step is None:
            scan = np.zeros(b, dtype=bool)
            n_det = np.zeros(b, dtype=np.int64)
            det = np.full((b, k), NO_DETECTION, dtype=np.int64)
            new = np.zeros(b, dtype=np.int64)
            event = np.full(b, None, dtype=object)
        else:
            scan = (step["scan"][:, 0] > 0) & rows
            n_det = np.where(rows, step["n_detected"], 0)
            det = np.where(rows[:, None], step["detected_ids"], NO_DETECTION)
            new = np.where(rows, step["new"], 0)
            event = _EVENT_NAMES[np.where(rows, step["event"], 0)]
        info = {"true_pose": w.pose.copy(), "scan": scan, "n_detected": n_det,
                "detected_ids": det, "new_landmarks": new, "n_seen": w.n_seen.copy(),
                "time": w.time().astype(float), "event": event}
        for key in INFO_KEYS:
            info["_" + key] = np.ones(b, dtype=bool)
        return info

    def _empty_obs(self) -> dict[str, np.ndarray]:
        return {k: np.zeros(self.observation_space[k].shape, np.float32) for k in self._keys}

    # ------------------------------------------------------------------ VectorEnv API

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every env (or, with ``options={"reset_mask": mask}``, those in ``mask``;
        other ``options`` go to each env's reset, e.g. ``start_pose``). Seeds as
        :func:`seeds_for` derives them."""
        seeds = seeds_for(seed, self.num_envs)
        mask, opts = reset_mask(options, self.num_envs)
        obs = self._empty_obs() if not hasattr(self, "_obs") else self._obs
        for i in np.flatnonzero(mask).tolist():
            self._reset_into(i, obs, seeds[i], opts)
        self._pending[mask] = False
        self._obs = obs
        return {k: v.copy() for k, v in obs.items()}, self._infos(None, np.zeros(
            self.num_envs, dtype=bool))

    def step(self, actions):
        w = self.worlds
        actions = w.check_actions(actions)
        stepping = ~self._pending & ~w.ended
        if self.autoreset_mode == AutoresetMode.DISABLED and not stepping.all():
            raise RuntimeError("envs "
                               f"{np.flatnonzero(~stepping).tolist()} have finished; reset "
                               "them (options={'reset_mask': mask}) before stepping")
        resetting = self._pending.copy()
        res = w.step(actions, stepping)
        obs = {k: res[k] for k in self._keys}
        for i in np.flatnonzero(resetting).tolist():
            self._reset_into(i, obs)
        reward = np.where(stepping, res["reward"], 0.0)
        terminated, truncated = res["terminated"], res["truncated"]
        done = terminated | truncated
        infos = self._infos(res, stepping)
        if self.autoreset_mode != AutoresetMode.SAME_STEP:
            # NEXT_STEP: reset these at the next step; DISABLED: refuse them until reset
            self._pending = done.copy()
        elif self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            final_info: dict[str, Any] = {}
            for i in np.flatnonzero(done).tolist():
                final_obs[i] = {k: obs[k][i].copy() for k in self._keys}
            for key in INFO_KEYS:
                final_info[key] = infos[key].copy()
                final_info["_" + key] = done.copy()
            for i in np.flatnonzero(done).tolist():
                self._reset_into(i, obs)
            infos = self._infos(res, stepping & ~done)
            infos.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info,
                         _final_info=done.copy())
        self._obs = obs
        return ({k: v.copy() for k, v in obs.items()}, reward, terminated, truncated, infos)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.worlds.envs:
            env.close()


def make_vector(num_envs: int = 1, **kwargs: Any) -> CarLikeSLAMVectorEnv:
    """``CarLikeSLAM-v0``'s ``vector_entry_point``."""
    return CarLikeSLAMVectorEnv(num_envs, **kwargs)
