"""SLAM filters behind one interface (DESIGN §7), and the belief observation wrapper."""

from filters.base import Belief, SLAMFilter
from filters.ekf import EKFSLAM
from filters.fastslam import FastSLAM1, FastSLAM2
from filters.hybrid import HybridSLAM, UnscentedHybridSLAM
from filters.ukf import UKFSLAM
from filters.wrappers import SLAMBelief

__all__ = ["Belief", "SLAMFilter", "EKFSLAM", "UKFSLAM", "FastSLAM1", "FastSLAM2", "HybridSLAM",
           "UnscentedHybridSLAM", "SLAMBelief"]
