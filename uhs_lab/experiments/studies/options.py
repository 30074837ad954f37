"""What the studies share: the thesis' noise, the filter sets, the option sets named by
what they do, and the helpers that turn configurations into specs."""

from __future__ import annotations

import math
from importlib import resources
from typing import Any

import filters
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.spec import NoiseSpec, RunSpec

#: §5.1.1's "mixture of exponential and Gaussian" noise, as the project reads it (one-sided):
#: on the motion (v_e [m/s], steering [rad]) and on the laser (range [m], bearing [rad])
MIXTURE = NoiseSpec("mixture", (0.3, math.radians(3.0)), weight=0.3,
                    exp_scale=(0.9, math.radians(9.0)))
MIXTURE_R = NoiseSpec("mixture", (0.1, math.radians(1.0)), weight=0.3,
                      exp_scale=(0.3, math.radians(3.0)))

#: every filter of the thesis' comparison (FastSLAM 1.0 is the thesis' FastSLAM)
ALL_FILTERS = ("ekf", "ukf", "fastslam1", "fastslam2", "hybrid", "uhs")
PARTICLE_FILTERS = ("fastslam1", "fastslam2", "hybrid", "uhs")
#: filters whose run is a function of the data alone: one run on a recorded dataset
DETERMINISTIC = ("ekf", "ukf", "isam2")

#: seeds of a configuration whose run costs under a CPU-minute (the verdict rule's)
CHEAP_SEEDS = 30
#: ACFR's particle-filter runs cost seconds (under a CPU-minute): the rule's seeds
ACFR_SEEDS = CHEAP_SEEDS

# The thesis' EKF/UKF-SLAM have no track management, and the committed report was made
# without it; on the ACFR car park its defaults (tuned on simulated clutter, detection
# probability 1) delete beacons that occlusion hides: EKF/JCBB 0.72 -> 0.95 m, 11 of 15
# beacons mapped. With unknown association the Gaussian filters run as the classic ones.
NO_TRACK_MANAGEMENT = {"track_management": False}

#: the association each filter runs where ids are unknown, in simulation
SIM_ASSOCIATION = {"ekf": "nn", "fastslam1": "ml", "fastslam2": "ml", "hybrid": "nn",
                   "uhs": "nn"}
#: ... and on recorded data (JCBB for the Gaussian filters)
REAL_ASSOCIATION = {"ekf": "jcbb", "ukf": "jcbb", "fastslam1": "ml", "fastslam2": "ml",
                    "hybrid": "nn", "uhs": "nn"}

GATE_99 = 9.21  # chi-square 2 dof, 99 %: the default 4.0 (86 %) rejects real trees
# Both cars carry a front laser (bearings within +-90 deg). The particle filters' negative
# evidence needs it: with the default 360 deg every landmark behind the car counts as
# missed and FastSLAM's existence management deletes the Victoria Park map (10 trees
# left, 138 m RMSE; with 180 deg: 2.8 m over the first 300 s).
LASER_FOV = 180.0

#: Real data: no landmark deletion by the particle filters either. Their existence
#: model's miss decrement (0.6 per scan, ``logodds_miss``) is that of a detector that sees
#: a landmark in its footprint with probability 1 - e^-0.6 = 0.45; measured on the data
#: (landmarks of EKF-SLAM's map in the 180° footprint within 30 m, detected within 1 m),
#: the detectors see one with probability 0.17 (ACFR beacons; none beyond 16 m) and 0.21
#: (Victoria Park trees; 0.37 at 5 m, 0.15 at 29 m), so real landmarks lose log-odds on
#: average and are deleted. The Gaussian filters run without their track management for
#: the same reason (:data:`NO_TRACK_MANAGEMENT`): every filter keeps every landmark.
NO_EXISTENCE = {"fastslam1": {"existence": False}, "fastslam2": {"existence": False},
                "hybrid": {"local_options": {"existence": False}},
                "uhs": {"local_options": {"existence": False}}}

#: Real data, unknown association: FastSLAM starts a new landmark where the Gaussian
#: filters do — no mapped landmark within NIS ``GATE_NEW`` (their ``gate_new`` and the
#: hybrids' fusion's) — instead of Montemerlo's likelihood rule (new when every
#: candidate's likelihood is below that of NIS 9.21 under 2R), which starts one far
#: sooner. The hybrids already decide their global map's new landmarks at the fusion's
#: ``GATE_NEW``; their local filters' rule shapes a 2-s submap only and is unchanged. A
#: correction added after seeing results (named in the notes); the value is the Gaussian
#: filters', not chosen on an RMSE.
GATE_NEW = 25.0
FASTSLAM_GAUSSIAN_NEW_LANDMARK = {"new_landmark": "gate", "new_landmark_nis": GATE_NEW}
#: Real data, unknown association: the hybrids' fusion pairs below the 99 % gate of the
#: Gaussian filters' JCBB individual test, not the global filter's default 4.0 (86 %)
HYBRID_FUSION_GATE_99 = {"global_options": {"gate_accept": GATE_99}}


def notes(name: str) -> str:
    """The markdown notes of study ``name`` (``notes/NAME.md`` beside this module)."""
    return resources.files(__package__).joinpath("notes", f"{name}.md").read_text("utf-8")


Entry = tuple[Config, dict[str, Any]]


def specs_of(name: str, runs: int, entries: list[Entry]) -> list[RunSpec]:
    """One spec per entry and seed ``0 .. runs-1``; an entry is a configuration (its
    label and filter) and the other :class:`RunSpec` fields of its runs."""
    return [RunSpec(experiment=name, label=config.label, filter=config.filter, seed=seed, **kw)
            for config, kw in entries for seed in range(runs)]


def with_smoother(entries: list[Entry], config: Config, **kw: Any) -> list[Entry]:
    """Append the iSAM2 smoother ``config`` (known association) as the accuracy yardstick
    of a group of configurations, when gtsam is installed; ``kw`` as an entry's."""
    if config.filter != "isam2":
        raise ValueError(f"the smoother's configuration runs isam2, got {config.filter!r}")
    if "isam2" in filters.available():
        entries.append((config, kw))
    return entries


def cheap_seeds(runs: int, scale: str) -> int:
    """Seeds of a configuration whose run costs under a CPU-minute: at least
    :data:`CHEAP_SEEDS` at full size, ``runs`` in a smoke test."""
    return runs if scale == "small" else max(runs, CHEAP_SEEDS)


def steps(scale: str, full: int | None, small: int) -> int | None:
    """An episode's length: ``full`` at full size (``None``: the scenario's), at most 200
    steps in a smoke test."""
    return min(small, 200) if scale == "small" else full


def particles(scale: str, n: int) -> int:
    """A particle count: ``n`` at full size, ``n / 20`` (at least 10) in a smoke test."""
    return max(10, n // 20) if scale == "small" else n
