"""``make_slam_env``: env + filter + belief wrapper in one call.

``uhs_gym`` never imports ``filters`` at module load (DESIGN §1); this helper imports it
when called.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

FILTER_NAMES = ("ekf", "ukf", "fastslam1", "fastslam2", "hybrid", "uhs")


def _filter_classes() -> dict[str, type]:
    import filters

    classes = {"ekf": filters.EKFSLAM, "ukf": filters.UKFSLAM}
    for name, cls_name in (("fastslam1", "FastSLAM1"), ("fastslam2", "FastSLAM2"),
                           ("hybrid", "HybridSLAM"), ("uhs", "UnscentedHybridSLAM"),
                           ):
        if hasattr(filters, cls_name):
            classes[name] = getattr(filters, cls_name)
    try:  # the smoother needs the optional gtsam package
        from filters.smoothing import ISAM2SLAM

        classes["isam2"] = ISAM2SLAM
    except ImportError:
        pass
    return classes


def matched_noise_covs(env) -> tuple[np.ndarray, np.ndarray]:
    """The filter noise covariances that match the env's world noise (its nominal
    Gaussian part), floored so that a noise-free world still gives a proper filter:
    ``(0.01 m/s, 0.1 deg)`` on odometry and ``(0.01 m, 0.1 deg)`` on the laser."""
    base = env.unwrapped
    q = base.motion_noise.nominal_cov.copy()
    r = base.sensor_noise.nominal_cov.copy()
    q_floor = np.array([0.01**2, math.radians(0.1) ** 2])
    r_floor = np.array([0.01**2, math.radians(0.1) ** 2])
    q[np.diag_indices(2)] = np.maximum(np.diag(q), q_floor)
    r[np.diag_indices(2)] = np.maximum(np.diag(r), r_floor)
    return q, r


def make_filter(name: str, env, **options: Any):
    """Build filter ``name`` for ``env``: the env's vehicle, matched noise covariances
    (:func:`matched_noise_covs`, overridable by ``motion_noise_cov``/``sensor_noise_cov``)
    and the laser's range for association candidates."""
    classes = _filter_classes()
    if name not in classes:
        raise ValueError(f"filter must be one of {sorted(classes)}, got {name!r}")
    q, r = matched_noise_covs(env)
    options.setdefault("motion_noise_cov", q)
    options.setdefault("sensor_noise_cov", r)
    options.setdefault("vehicle", env.unwrapped.vehicle)
    cls = classes[name]
    if name != "isam2":
        options.setdefault("max_range", env.unwrapped.sensor.max_range)
    if name.startswith("fastslam") or name in ("hybrid", "uhs"):
        options.setdefault("fov_deg", env.unwrapped.sensor.fov_deg)
    if options.get("association", "known") == "known" and not env.unwrapped.expose_ids:
        raise ValueError("association='known' needs expose_ids=True; pass association='nn' "
                         "or 'jcbb' (or 'ml' for particle filters)")
    return cls(**options)


def make_slam_env(scenario: Any = "loop", filter: str = "ukf", *, k_nearest: int = 8,
                  flatten: bool = False, expose=None, filter_options: dict | None = None,
                  n_particles: int | None = None, submap: dict | None = None,
                  info_joint_cov: bool = True, **env_kwargs: Any):
    """``CarLikeSLAM-v0`` wrapped in :class:`filters.SLAMBelief` running ``filter``.

    Args:
        scenario: preset name or :class:`~uhs_gym.Scenario`.
        filter: ``"ekf"``, ``"ukf"``, ``"fastslam1"``, ``"fastslam2"``, ``"hybrid"``,
            ``"uhs"``.
        n_particles: particle count of a particle or hybrid filter.
        submap: the hybrid filters' schedule, e.g. ``{"submap_steps": 80}``.
        info_joint_cov: keep the joint covariance in ``info["belief"]``.
        k_nearest, flatten, expose: passed to :class:`filters.SLAMBelief`.
        filter_options: the filter's own options (``association``, ``sigma_points``, ...).
        **env_kwargs: ``gym.make`` keyword arguments of the env.

    Example:
        >>> from uhs_gym import make_slam_env
        >>> env = make_slam_env("loop", filter="ekf")
        >>> obs, info = env.reset(seed=0)
        >>> info["belief"].pose_mean.shape
        (3,)
    """
    import gymnasium as gym

    from filters.wrappers import SLAMBelief

    env = gym.make("CarLikeSLAM-v0", scenario=scenario, **env_kwargs)
    options = dict(filter_options or {})
    if n_particles is not None:
        if filter in ("ekf", "ukf"):
            raise ValueError(f"n_particles applies to particle filters, not filter={filter!r}")
        options["n_particles"] = n_particles
    if submap is not None:
        if filter not in ("hybrid", "uhs"):
            raise ValueError(f"submap applies to the hybrid filters, not filter={filter!r}")
        unknown = set(submap) - {"submap_steps", "submap_distance", "min_ess", "max_spread"}
        if unknown:
            raise ValueError(f"submap keys must be among submap_steps, submap_distance, "
                             f"min_ess, max_spread; got {sorted(unknown)}")
        options.update(submap)
    filt = make_filter(filter, env, **options)
    return SLAMBelief(env, filt, k_nearest=k_nearest, expose=expose, flatten=flatten,
                      info_joint_cov=info_joint_cov)
