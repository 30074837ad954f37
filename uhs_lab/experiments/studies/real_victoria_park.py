"""Victoria Park, unknown association: RMSE against GPS at GPS times (dropouts and jumps
skipped) and NIS — the project's own claims on real data."""

from __future__ import annotations

import math

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.spec import Replay, RunSpec
from uhs_lab.experiments.studies.options import (
    DETERMINISTIC,
    FASTSLAM_GAUSSIAN_NEW_LANDMARK,
    GATE_99,
    HYBRID_FUSION_GATE_99,
    LASER_FOV,
    NO_EXISTENCE,
    NO_TRACK_MANAGEMENT,
    REAL_ASSOCIATION,
    cheap_seeds,
    notes,
    particles,
    specs_of,
)
from uhs_lab.experiments.verdicts import below_dead_reckoning, within_factor

NAME = "real_victoria_park"
# Victoria Park: trees, NN association. Measured over the whole run (EKF, NN gate 9.21):
# these give 3.1 m RMSE against GPS; tighter ones (R 0.1 m / 0.75 deg: 27 m, Q 0.25 m/s /
# 1.5 deg: 12 m) map trees twice and drift — tree centres move with the viewpoint.
VP_Q = [[0.5**2, 0.0], [0.0, math.radians(3.0) ** 2]]
VP_R = [[0.2**2, 0.0], [0.0, math.radians(1.5) ** 2]]
VP_MAX_RANGE = 30.0  # trees seen farther are too rarely re-seen to be re-associated

EKF_NN = Config("ekf", setting="nn")
GAUSSIAN = [(Config(f, setting=a), dict(association=a, **NO_TRACK_MANAGEMENT, **(
    {"gate_accept": GATE_99} if a == "nn" else {}))) for f in ("ekf", "ukf")
    for a in ("nn", "jcbb")]
PARTICLES = {f: Config(f, 100, setting=REAL_ASSOCIATION[f])
             for f in ("fastslam1", "fastslam2", "hybrid", "uhs")}
# UHS's FastSLAM 2.0 submaps are what fails here (FastSLAM2 alone fails too); with
# FastSLAM 1.0 submaps it matches HybridSLAM: the diagnosis, kept in the report
UHS_FASTSLAM1_LOCAL = Config("uhs", 100, setting="nn", variant="fastslam1-local")


def configs() -> list[tuple[Config, dict]]:
    """Each configuration and its filter options beyond the shared noise and range."""
    out = list(GAUSSIAN)
    out += [(c, dict(association=REAL_ASSOCIATION[f], fov_deg=LASER_FOV, **NO_EXISTENCE[f],
                     **(HYBRID_FUSION_GATE_99 if f in ("hybrid", "uhs")
                        else FASTSLAM_GAUSSIAN_NEW_LANDMARK)))
            for f, c in PARTICLES.items()]
    out.append((UHS_FASTSLAM1_LOCAL, dict(association="nn", fov_deg=LASER_FOV, local="fastslam1",
                                          **NO_EXISTENCE["uhs"], **HYBRID_FUSION_GATE_99)))
    return out


def specs(runs: int, scale: str) -> list[RunSpec]:
    common = {"motion_noise_cov": VP_Q, "sensor_noise_cov": VP_R, "max_range": VP_MAX_RANGE}
    out = []
    for config, opts in configs():
        # the rule's seeds: every particle filter's run costs under a CPU-minute here
        # (the hybrids 30-45 s, FastSLAM 40-60 s with the Gaussian filters' new-landmark
        # rule; 3-5 minutes with the likelihood rule, which mapped 1.7-1.9x the trees)
        deterministic = config.filter in DETERMINISTIC
        out += specs_of(NAME, 1 if deterministic else cheap_seeds(runs, scale), [(config, dict(
            replay=Replay("victoria_park", ids="unknown", max_range=VP_MAX_RANGE,
                          duration=60.0 if scale == "small" else None),
            filter_options={**common, **opts},
            n_particles=None if deterministic else particles(scale, 100)))])
    return out


EXPERIMENT = Experiment(
    NAME, None, "Victoria Park, unknown association, RMSE against GPS at GPS times (dropouts "
    "and jumps skipped) and NIS", specs, notes=notes(NAME), kind="real_data",
    reference_columns=("association",), claims=(
        Claim("SLAM keeps the Victoria Park track far below dead reckoning",
              lambda rows: below_dead_reckoning(rows, EKF_NN, "EKF-SLAM", 0.2)),
        Claim("HybridSLAM and UHS at most 1.1x EKF-SLAM's RMSE (#14's target)",
              lambda rows: within_factor(rows, (PARTICLES["hybrid"], PARTICLES["uhs"]),
                                         (EKF_NN,), 1.1)),
        Claim("FastSLAM 2.0 with 100 particles under 2x EKF-SLAM's RMSE (#14's target)",
              lambda rows: within_factor(rows, (PARTICLES["fastslam2"],), (EKF_NN,), 2.0))))
