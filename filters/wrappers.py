"""``SLAMBelief``: run a SLAM filter on the raw observation and expose its belief."""

from __future__ import annotations

import math
import weakref

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from filters.base import Belief, SLAMFilter
from filters.registry import available, make
from uhs_gym.models.vehicle import motion
from uhs_gym.rendering import RenderLayer
from uhs_gym.validation import check_int, check_positive

BELIEF_KEYS = ("pose_mean", "pose_cov", "landmarks", "landmark_covs", "landmark_mask",
               "n_landmarks", "particle_spread", "ess", "has_particles")
_TRIU3 = np.triu_indices(3)


class SLAMBelief(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Replace ``CarLikeSLAM-v0``'s raw observation by a SLAM filter's belief.

    Every step the wrapper feeds the filter the measured odometry (``predict``) and, on
    scan steps, the valid detections (``update``, with the true ids when the filter
    uses known association and the env exposes them). At reset the filter starts at the
    env's start pose with zero covariance (the map frame is the start pose) and a seed
    derived from the reset seed, so the filter's own randomness never touches the env's
    — attaching a filter does not change the true trajectory.

    Observation (``Dict`` of 1-D float32 arrays, or one flat ``Box`` with
    ``flatten=True``; values saturate at the space bounds):

    - ``pose_mean`` (3,): ``(x, y, phi)`` estimate [m, m, rad].
    - ``pose_cov`` (6,): upper triangle of the pose covariance (row-major).
    - ``landmarks`` (2k,): the ``k_nearest`` mapped landmarks nearest the estimated
      pose, in the robot frame (x forward, y left) [m], nearest first.
    - ``landmark_covs`` (3k,): their covariances in the robot frame ``(xx, xy, yy)``.
    - ``landmark_mask`` (k,): 1 for filled slots.
    - ``n_landmarks`` (1,): number of mapped landmarks.
    - ``particle_spread`` (3,): weighted std of particle poses; ``ess`` (1,):
      effective sample size / N; ``has_particles`` (1,): 1 for particle filters (zeros
      and 0 for Gaussian filters).

    ``expose`` selects a subset of these keys. The full :class:`~filters.Belief` is in
    ``info["belief"]``; on a step where a hybrid filter fused a submap, ``info["fusion"]``
    holds the event (index, time, fused, rejected, new, loop_closures);
    ``info["dead_reckoning_pose"]`` is the measured odometry integrated from the start
    pose alone (no scans), the baseline every filter should beat. The estimated
    path, landmark ellipses, particles and fusion points are drawn through the env's
    render layers.

    Args:
        env: a ``CarLikeSLAM-v0`` env (possibly wrapped).
        filter: a filter name (:func:`filters.available`), built by
            :func:`filters.make` for ``env`` with ``filter_options``; or a
            :class:`~filters.SLAMFilter` instance. Only a name is recorded as plain data
            in the env's spec, so ``env.spec.make()`` builds a fresh filter; an instance
            is recorded as the object itself, and a copy made from the spec would share
            it.
        filter_options: options of the named filter (``association``, ``n_particles``,
            ...); with an instance, leave it ``None``.
        k_nearest: landmark slots in the observation.
        expose: keys to include (default all of ``BELIEF_KEYS``).
        flatten: return one flat ``Box`` instead of a ``Dict``.
        cov_bound: bound of covariance entries in the space [m^2, rad^2].
        info_joint_cov: keep the full joint covariance in ``info["belief"]``; ``False``
            drops it (``joint_cov=None``), which keeps the per-step info small for
            subprocess vector envs that pickle it every step.
        decision_period: control steps per ``step`` call (highway-env's
            ``simulation_frequency / policy_frequency``): the action is held, the filter
            predicts every control step and updates on every scan, the env's rewards are
            summed, and the belief is encoded once. ``info["held_steps"]`` says how many
            control steps the decision took; :attr:`decision_associations` holds the
            landmark ids associated during it. ``env.unwrapped.steps_per_scan`` gives one
            decision per laser scan.

    Example:
        >>> import gymnasium as gym, uhs_gym
        >>> from filters import SLAMBelief
        >>> env = SLAMBelief(gym.make("CarLikeSLAM-v0", scenario="loop"), "ekf",
        ...                  filter_options={"association": "known"})
        >>> obs, info = env.reset(seed=0)
        >>> obs["pose_mean"].shape, info["belief"].n_landmarks
        ((3,), 0)
        >>> env.spec.additional_wrappers[-1].kwargs["filter"]
        'ekf'
        >>> copy = env.spec.make()  # a fresh env with a fresh filter
        >>> type(copy.filter).__name__, copy.filter is env.filter
        ('EKFSLAM', False)
    """

    def __init__(self, env: gym.Env, filter: str | SLAMFilter = "ekf",
                 filter_options: dict | None = None, k_nearest: int = 8,
                 expose: tuple[str, ...] | None = None, flatten: bool = False,
                 cov_bound: float = 1e4, info_joint_cov: bool = True,
                 decision_period: int = 1) -> None:
        # a copy: the spec must not follow later changes of the caller's dict
        recorded = dict(filter_options) if isinstance(filter_options, dict) else filter_options
        gym.utils.RecordConstructorArgs.__init__(self, filter=filter,
                                                 filter_options=recorded,
                                                 k_nearest=k_nearest, expose=expose,
                                                 flatten=flatten, cov_bound=cov_bound,
                                                 info_joint_cov=info_joint_cov,
                                                 decision_period=decision_period)
        gym.ObservationWrapper.__init__(self, env)
        inner = _slam_wrapper_or_none(env)
        if inner is not None:
            raise ValueError(f"env is already wrapped in a SLAMBelief (running "
                             f"{type(inner.filter).__name__}): wrap the raw env, one filter "
                             "per env")
        if isinstance(filter, str):
            if filter_options is not None and not isinstance(filter_options, dict):
                raise ValueError(f"filter_options must be a dict or None, got {filter_options!r}")
            filter = make(filter, env, **(filter_options or {}))
        elif not isinstance(filter, SLAMFilter):
            raise ValueError(f"filter must be a filter name ({available()}) or a "
                             f"filters.SLAMFilter, got {filter!r}")
        elif filter_options is not None:
            raise ValueError("filter_options applies to a filter given by name; got a "
                             f"{type(filter).__name__} instance and {filter_options!r}")
        check_int("k_nearest", k_nearest, minimum=1, maximum=1000)
        self.decision_period = check_int("decision_period", decision_period, minimum=1,
                                         maximum=10_000)
        expose = BELIEF_KEYS if expose is None else tuple(expose)
        unknown = [k for k in expose if k not in BELIEF_KEYS]
        if unknown or not expose:
            raise ValueError(f"expose must be a non-empty subset of {list(BELIEF_KEYS)}, "
                             f"got {expose!r}")
        check_positive("cov_bound", cov_bound, maximum=1e12)
        base = env.unwrapped
        for attr in ("dt", "arena", "true_pose", "set_render_layer"):
            if not hasattr(base, attr):
                raise ValueError(f"env must be a CarLikeSLAM-v0 environment (missing {attr!r})")
        _claim(filter, self)
        self.filter = filter
        self.info_joint_cov = bool(info_joint_cov)
        self.k = int(k_nearest)
        self.expose = expose
        self.flatten = bool(flatten)
        raw = env.observation_space
        self._use_ids = filter.association == "known"
        if self._use_ids and "ids" not in raw.spaces:
            raise ValueError("the filter uses association='known' but the env hides ids "
                             "(expose_ids=False); use an unknown-association filter")
        xmin, xmax, ymin, ymax = base.arena
        span = max(xmax - xmin, ymax - ymin)
        lo = np.array([xmin - span, ymin - span, -np.pi], np.float32)
        hi = np.array([xmax + span, ymax + span, np.pi], np.float32)
        self._pose_lo, self._pose_hi = lo, hi
        self._rel_bound = np.float32(3 * span)
        self._cov_bound = np.float32(cov_bound)
        k, cb = self.k, self._cov_bound
        f32 = np.float32
        all_spaces = {
            "pose_mean": spaces.Box(lo, hi, (3,), f32),
            "pose_cov": spaces.Box(-cb, cb, (6,), f32),
            "landmarks": spaces.Box(-self._rel_bound, self._rel_bound, (2 * k,), f32),
            "landmark_covs": spaces.Box(-cb, cb, (3 * k,), f32),
            "landmark_mask": spaces.Box(0.0, 1.0, (k,), f32),
            "n_landmarks": spaces.Box(0.0, 1e6, (1,), f32),
            "particle_spread": spaces.Box(0.0, float(self._rel_bound), (3,), f32),
            "ess": spaces.Box(0.0, 1.0, (1,), f32),
            "has_particles": spaces.Box(0.0, 1.0, (1,), f32),
        }
        self._dict_space = spaces.Dict({key: all_spaces[key] for key in expose})
        self.observation_space = (spaces.flatten_space(self._dict_space) if self.flatten
                                  else self._dict_space)
        self._seed_rng = np.random.default_rng()
        self._path: list[np.ndarray] = []
        self._dead_reckoning = np.zeros(3)
        self._fusion_index = 0
        self._belief: Belief | None = None

    # ------------------------------------------------------------------ Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        _claim(self.filter, self)  # an unpickled copy claims its own filter
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            # a seed for the filter derived from (not equal to) the env's
            self._seed_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EED]))
        filter_seed = int(self._seed_rng.integers(2**31 - 1))
        self.filter.reset(info["true_pose"], seed=filter_seed)
        # the odometry alone from the same start (the report's dead-reckoning curves)
        self._dead_reckoning = np.asarray(info["true_pose"], dtype=np.float64).copy()
        self._path = []
        self._fusion_index = 0
        self._feed(obs)
        self.decision_associations = np.empty(0, dtype=np.int64)
        return self._finish(obs, info)

    def step(self, action):
        """One decision: ``action`` held for ``decision_period`` control steps (fewer if
        the episode ends), the filter fed at every one, the rewards summed and the
        belief encoded once. ``info`` is the last control step's, with ``held_steps``."""
        total, assoc, held = 0.0, [], 0
        terminated = truncated = False
        while held < self.decision_period and not (terminated or truncated):
            obs, reward, terminated, truncated, info = self.env.step(action)
            held += 1
            if self._feed(obs):
                assoc.append(self.filter.last_association)
            total += float(reward)
        self.decision_associations = (np.concatenate(assoc) if assoc
                                      else np.empty(0, dtype=np.int64))
        out, info = self._finish(obs, info)
        info["held_steps"] = held
        return out, total, terminated, truncated, info

    def observation(self, observation):
        """Gymnasium's hook: the belief observation of the current filter state."""
        return self._encode(self.filter.belief())

    # ------------------------------------------------------------------ internals

    def _feed(self, obs) -> bool:
        """Predict with the step's odometry and update on a scan; whether it updated."""
        odo = obs["odometry"]
        if self._path:  # reset's observation carries no motion
            base = self.env.unwrapped
            u = odo.astype(np.float64)
            self.filter.predict(u, base.dt)
            self._dead_reckoning = motion(self._dead_reckoning, u, base.dt, base.vehicle)
        if obs["scan"][0] > 0:
            m = obs["mask"] > 0
            z = np.stack([obs["ranges"][m], obs["bearings"][m]], axis=1).astype(np.float64)
            ids = obs["ids"][m].astype(np.int64) if self._use_ids else None
            self.filter.update(z, ids)
            return True
        return False

    def _finish(self, obs, info):
        belief = self.filter.belief(joint=self.info_joint_cov)
        self._belief = belief
        self._path.append(belief.pose_mean[:2].copy())
        info = dict(info)
        info["belief"] = belief
        info["dead_reckoning_pose"] = self._dead_reckoning.copy()
        fusion = getattr(self.filter, "last_fusion", None)
        if fusion is not None and fusion["index"] != self._fusion_index:
            # a hybrid filter fused a submap on this step
            self._fusion_index = fusion["index"]
            info["fusion"] = dict(fusion)
        if self.env.unwrapped.render_mode == "human":
            self._draw(belief)
        return self._encode(belief), info

    def _encode(self, b: Belief):
        k = self.k
        out: dict[str, np.ndarray] = {}
        keys = self.expose
        if "pose_mean" in keys:
            out["pose_mean"] = np.clip(b.pose_mean, self._pose_lo, self._pose_hi).astype(
                np.float32)
        if "pose_cov" in keys:
            out["pose_cov"] = np.clip(b.pose_cov[_TRIU3], -self._cov_bound,
                                      self._cov_bound).astype(np.float32)
        if {"landmarks", "landmark_covs", "landmark_mask"} & set(keys):
            rel = np.zeros((k, 2), np.float32)
            covs = np.zeros((k, 3), np.float32)
            mask = np.zeros(k, np.float32)
            m = b.landmark_means.shape[0]
            if m:
                x, y, phi = b.pose_mean
                d = b.landmark_means - (x, y)
                dist2 = np.einsum("ij,ij->i", d, d)
                take = (np.argsort(dist2)[:k] if m > k else np.argsort(dist2))
                c, s = math.cos(phi), math.sin(phi)
                rot = np.array([[c, s], [-s, c]])  # world -> robot frame
                rel_w = d[take] @ rot.T
                cv = rot @ b.landmark_covs[take] @ rot.T
                n = len(take)
                rel[:n] = np.clip(rel_w, -self._rel_bound, self._rel_bound)
                covs[:n] = np.clip(np.stack([cv[:, 0, 0], cv[:, 0, 1], cv[:, 1, 1]], 1),
                                   -self._cov_bound, self._cov_bound)
                mask[:n] = 1.0
            if "landmarks" in keys:
                out["landmarks"] = rel.ravel()
            if "landmark_covs" in keys:
                out["landmark_covs"] = covs.ravel()
            if "landmark_mask" in keys:
                out["landmark_mask"] = mask
        if "n_landmarks" in keys:
            out["n_landmarks"] = np.array([b.n_landmarks], np.float32)
        has_p = b.particle_poses is not None
        if "particle_spread" in keys:
            spread = np.zeros(3, np.float32)
            if has_p:
                spread[:] = np.clip(np.sqrt(np.maximum(np.diag(b.pose_cov), 0.0)), 0.0,
                                    self._rel_bound)
            out["particle_spread"] = spread
        if "ess" in keys:
            n_p = 0 if not has_p else len(b.particle_weights)
            out["ess"] = np.array([b.ess / n_p if has_p and n_p else 0.0], np.float32)
        if "has_particles" in keys:
            out["has_particles"] = np.array([1.0 if has_p else 0.0], np.float32)
        if self.flatten:
            return spaces.flatten(self._dict_space, out)
        return out

    def _draw(self, b: Belief) -> None:
        layer = RenderLayer(
            path=np.array(self._path) if len(self._path) > 1 else None,
            points=None if b.particle_poses is None else b.particle_poses[:, :2],
            ellipse_means=b.landmark_means, ellipse_covs=b.landmark_covs,
            pose=b.pose_mean, color=(200, 0, 160))
        self.env.unwrapped.set_render_layer("belief", layer)
        fusions = getattr(self.filter, "fusion_positions", None)
        if fusions:
            self.env.unwrapped.set_render_layer("fusions", RenderLayer(
                points=np.array(fusions), color=(255, 120, 0), point_radius=3))

    def render(self):
        """Draw the env with this filter's estimate on top."""
        if self._belief is not None:
            self._draw(self._belief)
        return self.env.render()

    def save_frame(self, path: str) -> None:
        """Write the current frame, estimate included, to ``path`` as PNG."""
        if self._belief is not None:
            self._draw(self._belief)
        self.env.unwrapped.save_frame(path)

    @property
    def belief(self) -> Belief | None:
        """The belief after the last reset/step."""
        return self._belief


#: which wrapper runs each filter instance (weak on both sides: neither is kept alive)
_OWNERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _claim(filt: SLAMFilter, wrapper: SLAMBelief) -> None:
    """Make ``wrapper`` the one that runs ``filt``: a filter instance stepped by two
    wrappers would take both envs' resets and odometry and track neither."""
    ref = _OWNERS.get(filt)
    owner = ref() if ref is not None else None
    if owner is not None and owner is not wrapper:
        raise ValueError(f"this {type(filt).__name__} instance already runs in another "
                         "SLAMBelief wrapper; give each wrapper its own filter (a name, or "
                         "a new instance)")
    _OWNERS[filt] = weakref.ref(wrapper)


def _slam_wrapper_or_none(env: gym.Env) -> SLAMBelief | None:
    e = env
    while e is not None:
        if isinstance(e, SLAMBelief):
            return e
        e = getattr(e, "env", None)
    return None


def find_slam_wrapper(env: gym.Env) -> SLAMBelief:
    """The :class:`SLAMBelief` in ``env``'s wrapper chain (Gymnasium 1.x wrappers do not
    forward attributes)."""
    found = _slam_wrapper_or_none(env)
    if found is None:
        raise ValueError(f"no SLAMBelief wrapper in {env}")
    return found
