"""``SLAMBeliefVectorEnv``: B ``CarLikeSLAM-v0`` worlds and their EKF-SLAM beliefs, batched."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from filters.base import Belief
from filters.batched_ekf import BatchedEKFSLAM
from filters.ekf import EKFSLAM
from filters.wrappers import SLAMBelief
from uhs_gym.envs.batched_worlds import EVENTS, BatchedWorlds
from uhs_gym.envs.carlike_slam import CarLikeSLAMEnv
from uhs_gym.envs.carlike_slam_vector import check_autoreset_mode, reset_mask, seeds_for
from uhs_gym.models.vehicle import motion
from uhs_gym.validation import check_int

_TRIU3 = np.triu_indices(3)
_EVENT_NAMES = np.array(EVENTS, dtype=object)


class VectorReward(Protocol):
    """A batched reward over :class:`SLAMBeliefVectorEnv` (e.g.
    ``agents.vector_tasks.ActiveSLAMVectorReward``): ``reset(env, rows)`` when the envs
    at ``rows`` start an episode, and ``__call__(env, decision)`` after every decision,
    returning the reward ``(B,)`` and its terms (name -> ``(B,)``)."""

    def reset(self, env: SLAMBeliefVectorEnv, rows: np.ndarray) -> None: ...

    def __call__(self, env: SLAMBeliefVectorEnv, decision: dict[str, Any]
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]: ...


class SLAMBeliefVectorEnv(VectorEnv):
    """``num_envs`` envs of ``SLAMBelief(CarLikeSLAM-v0, "ekf")`` in one process: the worlds
    step in one numpy call (:class:`~uhs_gym.envs.batched_worlds.BatchedWorlds`) and the
    EKFs in stacked arrays (:class:`~filters.batched_ekf.BatchedEKFSLAM`).

    For the same seeds and actions, env ``i`` gives what :class:`~filters.SLAMBelief`
    over ``CarLikeSLAM-v0`` reset with seed ``seed + i`` gives: the same observations,
    rewards, terminations and beliefs (to round-off). Only EKF-SLAM with known
    association is batched; other filters run through ``gym.make_vec(...,
    vectorization_mode="sync")`` or SB3's vector envs.

    One step is one decision of ``decision_period`` control steps (fewer where an
    episode ends); autoreset happens between decisions, as Gymnasium's vector envs do it
    with the single ``SLAMBelief`` env.

    ``info`` (arrays over the batch, each with its ``_key`` mask): the last control
    step's ``true_pose``, ``scan``, ``n_detected``, ``new_landmarks``, ``n_seen``,
    ``time`` and ``event``; ``held_steps``; ``dead_reckoning_pose``; ``belief`` — a dict
    of ``pose_mean (B, 3)``, ``pose_cov (B, 3, 3)`` and ``n_landmarks (B,)``
    (:meth:`belief` builds env ``i``'s full :class:`~filters.Belief`); with a reward,
    ``reward_terms`` (term -> ``(B,)``). With ``SAME_STEP`` autoreset a finished
    episode's last observation, info and :class:`~filters.Belief` are in ``final_obs``,
    ``final_info`` and ``final_belief``.

    Args:
        num_envs: B.
        filter: ``"ekf"`` (the one filter batched).
        filter_options: options of :func:`filters.make` (association must stay
            ``"known"``).
        k_nearest, expose, flatten, cov_bound: as :class:`~filters.SLAMBelief`.
        decision_period: control steps per decision (default: one per laser scan).
        reward: a :class:`VectorReward` (default: the env's own reward, summed over the
            decision).
        autoreset_mode: ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
        **env_kwargs: ``CarLikeSLAM-v0``'s arguments.

    Example:
        >>> import numpy as np
        >>> from filters.vector_belief import SLAMBeliefVectorEnv
        >>> envs = SLAMBeliefVectorEnv(4, scenario="random", randomize_field=True)
        >>> obs, info = envs.reset(seed=0)
        >>> obs["pose_mean"].shape
        (4, 3)
        >>> obs, reward, terminated, truncated, info = envs.step(np.zeros((4, 2)))
        >>> info["held_steps"].tolist()
        [8, 8, 8, 8]
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, filter: str = "ekf",
                 filter_options: dict | None = None, k_nearest: int = 8,
                 expose: tuple[str, ...] | None = None, flatten: bool = False,
                 cov_bound: float = 1e4, decision_period: int | None = None,
                 reward: VectorReward | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **env_kwargs: Any) -> None:
        if filter != "ekf":
            raise ValueError(f"filter must be 'ekf' for the batched belief env (the one "
                             f"filter batched), got {filter!r}; run other filters with "
                             "vectorization_mode='sync' or SB3's vector envs")
        mode = check_autoreset_mode(autoreset_mode)
        self.worlds = BatchedWorlds(num_envs, **env_kwargs)
        self.num_envs = b = self.worlds.num_envs
        template = self.worlds.template
        # a throwaway single env: its SLAMBelief gives the spaces (and checks arguments)
        single = SLAMBelief(CarLikeSLAMEnv(**env_kwargs), "ekf", filter_options=filter_options,
                            k_nearest=k_nearest, expose=expose, cov_bound=cov_bound,
                            info_joint_cov=False)
        like = single.filter
        if not isinstance(like, EKFSLAM):  # pragma: no cover - "ekf" always is
            raise ValueError(f"expected an EKFSLAM, got {type(like).__name__}")
        # capacity: the field's landmark count bounds the true ids
        self.filter = BatchedEKFSLAM(b, template.n_landmarks, like)
        self.decision_period = check_int(
            "decision_period", template.steps_per_scan if decision_period is None
            else decision_period, minimum=1, maximum=10_000)
        self.k = int(k_nearest)
        self.expose = single.expose
        self.flatten = bool(flatten)
        self._dict_space = single.observation_space
        self.single_observation_space = (spaces.flatten_space(self._dict_space)
                                         if self.flatten else self._dict_space)
        self.single_action_space = template.action_space
        self.observation_space = batch_space(self.single_observation_space, b)
        self.action_space = batch_space(self.single_action_space, b)
        # the space's bounds, as SLAMBelief sets them
        xmin, xmax, ymin, ymax = template.arena
        span = max(xmax - xmin, ymax - ymin)
        self._pose_lo = np.array([xmin - span, ymin - span, -np.pi], np.float32)
        self._pose_hi = np.array([xmax + span, ymax + span, np.pi], np.float32)
        self._rel_bound = float(np.float32(3 * span))
        self._cov_bound = float(np.float32(cov_bound))
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.reward = reward
        self.dead_reckoning = np.zeros((b, 3))
        self._pending = np.zeros(b, dtype=bool)
        self.start_pose = np.zeros((b, 3))

    # ------------------------------------------------------------------ belief

    @property
    def dt(self) -> float:
        return self.worlds.dt

    @property
    def single_env(self) -> CarLikeSLAMEnv:
        """World 0's ``CarLikeSLAMEnv`` (configuration)."""
        return self.worlds.template

    def belief(self, index: int) -> Belief:
        """Env ``index``'s :class:`~filters.Belief` (no joint covariance)."""
        f = self.filter
        m = int(f.n_landmarks[index])
        means, covs, ids = f.landmarks()
        return Belief(pose_mean=f.x[index, :3].copy(), pose_cov=f.P[index, :3, :3].copy(),
                      landmark_ids=ids[index, :m].copy(), landmark_means=means[index, :m].copy(),
                      landmark_covs=covs[index, :m].copy(), joint_cov=None,
                      counters={"updates": int(f.updates[index])})

    def _encode(self) -> dict[str, np.ndarray] | np.ndarray:
        """The belief observation of every env (``SLAMBelief._encode``, batched)."""
        f, k, keys = self.filter, self.k, self.expose
        b = self.num_envs
        out: dict[str, np.ndarray] = {}
        pose = f.x[:, :3]
        cb = self._cov_bound
        if "pose_mean" in keys:
            out["pose_mean"] = np.clip(pose, self._pose_lo, self._pose_hi).astype(np.float32)
        if "pose_cov" in keys:
            out["pose_cov"] = np.clip(f.P[:, _TRIU3[0], _TRIU3[1]], -cb, cb).astype(np.float32)
        if {"landmarks", "landmark_covs", "landmark_mask"} & set(keys):
            means, covs, _ = f.landmarks()
            c = means.shape[1]
            have = np.arange(c) < f.n_landmarks[:, None]
            d = means - pose[:, None, :2]
            dist2 = np.where(have, np.einsum("bij,bij->bi", d, d), np.inf)
            kk = min(k, c)
            take = np.argsort(dist2, axis=1)[:, :kk]
            filled = np.take_along_axis(have, take, axis=1)
            cph, sph = np.cos(pose[:, 2]), np.sin(pose[:, 2])
            rot = np.stack([np.stack([cph, sph], -1), np.stack([-sph, cph], -1)], 1)
            rel_w = np.take_along_axis(d, take[:, :, None], axis=1) @ np.swapaxes(rot, 1, 2)
            cv = rot[:, None] @ np.take_along_axis(covs, take[:, :, None, None], axis=1) \
                @ np.swapaxes(rot, 1, 2)[:, None]
            rel = np.zeros((b, k, 2), np.float32)
            cov3 = np.zeros((b, k, 3), np.float32)
            mask = np.zeros((b, k), np.float32)
            rb = self._rel_bound
            rel[:, :kk] = np.where(filled[:, :, None], np.clip(rel_w, -rb, rb), 0.0)
            cov3[:, :kk] = np.where(filled[:, :, None], np.clip(
                np.stack([cv[..., 0, 0], cv[..., 0, 1], cv[..., 1, 1]], -1), -cb, cb), 0.0)
            mask[:, :kk] = filled
            if "landmarks" in keys:
                out["landmarks"] = rel.reshape(b, 2 * k)
            if "landmark_covs" in keys:
                out["landmark_covs"] = cov3.reshape(b, 3 * k)
            if "landmark_mask" in keys:
                out["landmark_mask"] = mask
        if "n_landmarks" in keys:
            out["n_landmarks"] = f.n_landmarks.astype(np.float32)[:, None]
        if "particle_spread" in keys:
            out["particle_spread"] = np.zeros((b, 3), np.float32)
        if "ess" in keys:
            out["ess"] = np.zeros((b, 1), np.float32)
        if "has_particles" in keys:
            out["has_particles"] = np.zeros((b, 1), np.float32)
        if self.flatten:
            return np.concatenate([out[key].reshape(b, -1) for key in self._dict_space.spaces],
                                  axis=1)
        return out

    # ------------------------------------------------------------------ episodes

    def _start(self, rows: np.ndarray, seeds: list | None = None, options=None) -> None:
        for j, i in enumerate(rows.tolist()):
            _, info = self.worlds.reset(i, seed=None if seeds is None else seeds[j],
                                        options=options)
            self.filter.reset(i, info["true_pose"])
            self.dead_reckoning[i] = info["true_pose"]
            self.start_pose[i] = info["true_pose"]
        if self.reward is not None and rows.size:
            self.reward.reset(self, rows)

    def _info(self, last: dict[str, np.ndarray], rows: np.ndarray) -> dict[str, Any]:
        """The vector info; ``rows`` marks envs whose step values come from ``last``."""
        w, f = self.worlds, self.filter
        b = self.num_envs
        info: dict[str, Any] = {
            "true_pose": w.pose.copy(),
            "scan": last["scan"] & rows,
            "n_detected": np.where(rows, last["n_detected"], 0),
            "new_landmarks": np.where(rows, last["new"], 0),
            "n_seen": w.n_seen.copy(),
            "time": w.time().astype(float),
            "event": _EVENT_NAMES[np.where(rows, last["event"], 0)],
            "held_steps": np.where(rows, last["held"], 0),
            "dead_reckoning_pose": self.dead_reckoning.copy(),
            "belief": {"pose_mean": f.x[:, :3].copy(), "pose_cov": f.P[:, :3, :3].copy(),
                       "n_landmarks": f.n_landmarks.copy(),
                       "_pose_mean": np.ones(b, bool), "_pose_cov": np.ones(b, bool),
                       "_n_landmarks": np.ones(b, bool)},
        }
        if "terms" in last:
            info["reward_terms"] = {k: np.where(rows, v, 0.0) for k, v in last["terms"].items()}
            info["reward_terms"].update({"_" + k: np.ones(b, bool) for k in last["terms"]})
        for key in list(info):
            if not key.startswith("_"):
                info["_" + key] = np.ones(b, dtype=bool)
        return info

    @staticmethod
    def _blank(b: int) -> dict[str, np.ndarray]:
        return {"scan": np.zeros(b, bool), "n_detected": np.zeros(b, np.int64),
                "new": np.zeros(b, np.int64), "event": np.zeros(b, np.int64),
                "held": np.zeros(b, np.int64)}

    # ------------------------------------------------------------------ VectorEnv API

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every env (or those of ``options["reset_mask"]``); seeds as Gymnasium's
        vector envs derive them (``seed + i``)."""
        seeds = seeds_for(seed, self.num_envs)
        mask, opts = reset_mask(options, self.num_envs)
        rows = np.flatnonzero(mask)
        self._start(rows, [seeds[i] for i in rows.tolist()], opts)
        self._pending[mask] = False
        last = self._blank(self.num_envs)
        if self.reward is not None:
            last["terms"] = {}
        return self._encode(), self._info(last, np.zeros(self.num_envs, bool))

    def step(self, actions):
        w, f = self.worlds, self.filter
        b = self.num_envs
        actions = w.check_actions(actions)
        resetting = self._pending.copy()
        if self.autoreset_mode == AutoresetMode.DISABLED and (resetting | w.ended).any():
            raise RuntimeError("some envs have finished; reset them (options={'reset_mask': "
                               "mask}) before stepping")
        running = ~resetting
        stepped = running.copy()
        env_reward = np.zeros(b)
        terminated = np.zeros(b, bool)
        truncated = np.zeros(b, bool)
        last = self._blank(b)
        assoc: list[np.ndarray] = []
        dt, veh = w.dt, w.vehicle
        for _ in range(self.decision_period):
            if not running.any():
                break
            res = w.step(actions, running)
            u = res["odometry"].astype(np.float64)
            f.predict(u, dt, running)
            idx = np.flatnonzero(running)
            self.dead_reckoning[idx] = motion(self.dead_reckoning[idx], u[idx], dt, veh)
            scanning = running & (res["scan"][:, 0] > 0)
            if scanning.any():
                valid = (res["mask"] > 0) & scanning[:, None]
                z = np.stack([res["ranges"], res["bearings"]], axis=-1).astype(np.float64)
                ids = res["ids"].astype(np.int64) if "ids" in res else None
                if ids is None:
                    raise RuntimeError("the batched EKF needs the env's ids (expose_ids=True)")
                f.update(z, ids, valid)
                assoc.append(np.where(scanning[:, None], f.last_association, -1))
            env_reward += np.where(running, res["reward"], 0.0)
            last["held"] += running
            for key, src in (("scan", scanning), ("n_detected", res["n_detected"]),
                             ("new", res["new"]), ("event", res["event"])):
                last[key] = np.where(running, src, last[key])
            terminated |= res["terminated"]
            truncated |= res["truncated"]
            running &= ~(res["terminated"] | res["truncated"])
        decision = {"stepped": stepped, "actions": actions, "env_reward": env_reward,
                    "terminated": terminated, "truncated": truncated, "event": last["event"],
                    "held": last["held"],
                    "associations": (np.concatenate(assoc, axis=1) if assoc
                                     else np.full((b, 0), -1, np.int64))}
        if self.reward is not None:
            reward, terms = self.reward(self, decision)
            reward = np.where(stepped, reward, 0.0)
            last["terms"] = terms
        else:
            reward = env_reward
        obs = self._encode()
        if resetting.any():
            self._start(np.flatnonzero(resetting))
            obs = self._encode()
        infos = self._info(last, stepped)
        done = terminated | truncated
        if self.autoreset_mode != AutoresetMode.SAME_STEP:
            # NEXT_STEP: reset these at the next step; DISABLED: refuse them until reset
            self._pending = done.copy()
        elif self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            rows = np.flatnonzero(done)
            final_obs = np.full(b, None, dtype=object)
            for i in rows.tolist():
                final_obs[i] = ({k: v[i].copy() for k, v in obs.items()}
                                if isinstance(obs, dict) else obs[i].copy())
            final_info = infos
            for key in [k for k in final_info if k.startswith("_")]:
                final_info[key] = done.copy()
            final_belief = np.full(b, None, dtype=object)
            for i in rows.tolist():
                final_belief[i] = self.belief(i)
            self._start(rows)
            obs = self._encode()
            infos = self._info(last, stepped & ~done)
            infos.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info,
                         _final_info=done.copy(), final_belief=final_belief,
                         _final_belief=done.copy())
        return obs, reward, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.worlds.envs:
            env.close()
