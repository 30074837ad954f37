"""Every filter on the ACFR car park (known and unknown association), against kinematic
GPS and surveyed beacons: the project's own claims on real data."""

from __future__ import annotations

import math

import filters
from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.spec import Replay, RunSpec
from uhs_lab.experiments.studies.options import (
    DETERMINISTIC,
    FASTSLAM_GAUSSIAN_NEW_LANDMARK,
    HYBRID_FUSION_GATE_99,
    LASER_FOV,
    NO_EXISTENCE,
    NO_TRACK_MANAGEMENT,
    PARTICLE_FILTERS,
    REAL_ASSOCIATION,
    cheap_seeds,
    notes,
    particles,
    specs_of,
)
from uhs_lab.experiments.verdicts import below_dead_reckoning, within_factor

NAME = "real_acfr"
ACFR_Q = [[0.3**2, 0.0], [0.0, math.radians(2.0) ** 2]]
ACFR_R = [[0.1**2, 0.0], [0.0, math.radians(1.0) ** 2]]
FILTERS = ("ekf", "ukf", "isam2", "fastslam1", "fastslam2", "hybrid", "uhs")
#: the two odometry models, each shared by every filter, and their label variant
ODOMETRY = (("calibrated", ()), ("raw", ("raw",)))
CONFIGS = {(f, ids, odo): Config(f, setting=ids, variant=variant) for f in FILTERS
           for ids in ("known", "unknown") for odo, variant in ODOMETRY}


def options(f: str, ids: str) -> dict:
    """The options of filter ``f`` on ACFR: the shared noise, the front laser's field of
    view for the particle filters; with unknown ids their association, 30-m detections,
    no landmark deletion, the Gaussian filters' new-landmark rule (FastSLAM) and the
    99 % fusion gate (hybrids)."""
    opts = {"motion_noise_cov": ACFR_Q, "sensor_noise_cov": ACFR_R}
    if f in PARTICLE_FILTERS:
        opts["fov_deg"] = LASER_FOV
    if ids == "unknown":
        opts["association"] = REAL_ASSOCIATION[f]
        opts["max_range"] = 30.0
        opts.update(NO_TRACK_MANAGEMENT if f in ("ekf", "ukf") else NO_EXISTENCE[f])
        if f in ("fastslam1", "fastslam2"):
            opts.update(FASTSLAM_GAUSSIAN_NEW_LANDMARK)
        if f in ("hybrid", "uhs"):
            opts.update(HYBRID_FUSION_GATE_99)
    return opts


def specs(runs: int, scale: str) -> list[RunSpec]:
    """Every filter, known ids and unknown association, with the odometry model of one
    shared calibration (:func:`uhs_gym.calibration.calibrate_odometry`: correction and
    white noise by maximum likelihood against the reference, dead-reckoning windows of
    1-8 s pooled) and, as the diagnosis' baseline, with the raw odometry and the shared
    white ``ACFR_Q``. Particle filters run :func:`cheap_seeds` seeds (their runs cost
    seconds); iSAM2 (known ids) where gtsam is installed."""
    out = []
    for odometry, _ in ODOMETRY:
        for f in FILTERS:
            if f == "isam2" and "isam2" not in filters.available():
                continue
            # iSAM2 is the smoother yardstick: known ids only
            for ids in ("known",) if f == "isam2" else ("known", "unknown"):
                seeds = 1 if f in DETERMINISTIC else cheap_seeds(runs, scale)
                out += specs_of(NAME, seeds, [(CONFIGS[f, ids, odometry], dict(
                    replay=Replay("acfr_car_park", ids=ids, odometry=odometry,
                                  duration=40.0 if scale == "small" else None),
                    filter_options=options(f, ids),
                    n_particles=None if f in DETERMINISTIC else particles(scale, 100)))])
    return out


def _c(f: str, ids: str, odometry: str = "calibrated") -> Config:
    return CONFIGS[f, ids, odometry]


def _within(ids: str, odometry: str, factor: float):
    return lambda rows: within_factor(rows, (_c("hybrid", ids, odometry), _c("uhs", ids, odometry)),
                                      (_c("ekf", ids, odometry), _c("ukf", ids, odometry)), factor)


EXPERIMENT = Experiment(
    NAME, None, "every filter on the ACFR car park (known and unknown association), against "
    "kinematic GPS and surveyed beacons", specs, notes=notes(NAME), kind="real_data",
    reference_columns=("association", "odometry"), claims=(
        Claim("SLAM on real car data stays within a metre of GPS, far below dead reckoning",
              lambda rows: below_dead_reckoning(rows, _c("ukf", "known"), "UKF-SLAM", 0.5, 1.0)),
        Claim("known ids: HybridSLAM and UHS at most 1.05x the better of EKF/UKF-SLAM (#14's "
              "target)", _within("known", "calibrated", 1.05)),
        Claim("unknown association: HybridSLAM and UHS at most 1.05x the better of "
              "EKF/UKF-SLAM (#14's target)", _within("unknown", "calibrated", 1.05)),
        Claim("raw odometry and the shared white Q (the diagnosis' baseline): known ids, "
              "HybridSLAM and UHS at most 1.05x the better of EKF/UKF-SLAM",
              _within("known", "raw", 1.05))))
