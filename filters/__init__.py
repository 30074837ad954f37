"""SLAM filters behind one interface (DESIGN §7), the registry and the belief wrapper.

    >>> import filters
    >>> "uhs" in filters.available()
    True
"""

from filters.base import Belief, SLAMFilter
from filters.ekf import EKFSLAM
from filters.fastslam import FastSLAM1, FastSLAM2
from filters.hybrid import HybridSLAM, UnscentedHybridSLAM
from filters.registry import (
    available,
    make,
    matched_noise_covs,
    matched_noise_models,
    merge_options,
    register,
)
from filters.ukf import UKFSLAM
from filters.wrappers import SLAMBelief, find_slam_wrapper

__all__ = ["Belief", "SLAMFilter", "EKFSLAM", "UKFSLAM", "FastSLAM1", "FastSLAM2", "HybridSLAM",
           "UnscentedHybridSLAM", "SLAMBelief", "find_slam_wrapper", "available", "make",
           "matched_noise_covs", "matched_noise_models", "merge_options", "register"]
