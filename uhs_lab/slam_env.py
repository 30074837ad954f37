"""``make_slam_env``: env + filter + belief wrapper in one call."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

import uhs_gym  # noqa: F401  (registers CarLikeSLAM-v0)
from filters import SLAMBelief, merge_options

SUBMAP_KEYS = ("submap_steps", "submap_distance", "min_ess", "max_spread")


def make_slam_env(scenario: Any = "loop", filter: str = "ukf", *, k_nearest: int = 8,
                  flatten: bool = False, expose=None, filter_options: dict | None = None,
                  n_particles: int | None = None, submap: dict | None = None,
                  info_joint_cov: bool = True, matched: str = "nominal",
                  **env_kwargs: Any) -> SLAMBelief:
    """``CarLikeSLAM-v0`` wrapped in :class:`filters.SLAMBelief` running ``filter``.

    The filter is built by :func:`filters.make` for the env: its vehicle, noise
    covariances matched to the world's and the laser's footprint, each overridable in
    ``filter_options``.

    Args:
        scenario: preset name or :class:`~uhs_gym.Scenario`.
        filter: a name of :func:`filters.available` (``"ekf"``, ``"ukf"``,
            ``"fastslam1"``, ``"fastslam2"``, ``"hybrid"``, ``"uhs"``, ``"isam2"``).
        n_particles: particle count of a particle or hybrid filter.
        submap: the hybrid filters' schedule, e.g. ``{"submap_steps": 80}``.
        info_joint_cov: keep the joint covariance in ``info["belief"]``.
        matched: ``"nominal"`` (the filter is told the covariance of the world noise's
            Gaussian part) or ``"true"`` (the world's noise models: true moments for the
            Gaussian filters, true densities for the particle filters); see
            :func:`filters.make`.
        k_nearest, flatten, expose: passed to :class:`filters.SLAMBelief`.
        filter_options: the filter's own options (``association``, ``sigma_points``, ...).
        **env_kwargs: ``gym.make`` keyword arguments of the env.

    Example:
        >>> from uhs_lab import make_slam_env
        >>> env = make_slam_env("loop", filter="ekf")
        >>> obs, info = env.reset(seed=0)
        >>> info["belief"].pose_mean.shape
        (3,)
    """
    options = merge_options(filter_options, n_particles=n_particles,
                            matched=None if matched == "nominal" else matched)
    if submap is not None:
        if filter not in ("hybrid", "uhs"):
            raise ValueError(f"submap applies to the hybrid filters, not filter={filter!r}")
        unknown = set(submap) - set(SUBMAP_KEYS)
        if unknown:
            raise ValueError(f"submap keys must be among {', '.join(SUBMAP_KEYS)}; "
                             f"got {sorted(unknown)}")
        options.update(submap)
    env = gym.make("CarLikeSLAM-v0", scenario=scenario, **env_kwargs)
    return SLAMBelief(env, filter, filter_options=options, k_nearest=k_nearest, expose=expose,
                      flatten=flatten, info_joint_cov=info_joint_cov)
