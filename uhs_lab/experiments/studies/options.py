"""What the studies share: the thesis' noise, the filter sets, the option sets named by
what they do, and the helpers that turn configurations into specs."""

from __future__ import annotations

import math
from dataclasses import replace
from importlib import resources
from typing import Any

import filters
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.spec import NoiseSpec, RunSpec

#: §5.1.1's "mixture of exponential and Gaussian" noise, zero-mean like every noise of the
#: thesis (§4.4.4: "white, zero-mean, and independent"): the exponential term takes a
#: random sign. On the motion (v_e [m/s], steering [rad]) and on the laser (range [m],
#: bearing [rad]); the weight and the exponential scale (3 sigma) are the project's, the
#: thesis states neither.
MIXTURE = NoiseSpec("mixture", (0.3, math.radians(3.0)), weight=0.3,
                    exp_scale=(0.9, math.radians(9.0)), symmetric=True)
MIXTURE_R = NoiseSpec("mixture", (0.1, math.radians(1.0)), weight=0.3,
                      exp_scale=(0.3, math.radians(3.0)), symmetric=True)
#: the study's first edition's mixture, one-sided: a bias (mean 0.27 m/s and 2.7 deg on the
#: motion, 0.09 m and 0.9 deg on the laser) the thesis does not state; kept as a named
#: robustness variant (``one_sided``) of §5.1.1
ONE_SIDED = NoiseSpec("mixture", MIXTURE.sigma, weight=MIXTURE.weight,
                      exp_scale=MIXTURE.exp_scale)
ONE_SIDED_R = NoiseSpec("mixture", MIXTURE_R.sigma, weight=MIXTURE_R.weight,
                        exp_scale=MIXTURE_R.exp_scale)
#: the mixture's Gaussian part alone, on the laser: §5.1.2 names the motion noise only
#: as non-Gaussian
LASER_GAUSSIAN = NoiseSpec("gaussian", MIXTURE_R.sigma)

#: the thesis' sigma-point rule for UHS and its UKF-SLAM: Stirling's interpolation (§4.5,
#: §5.3.1), the central-difference rule of :mod:`filters.sigma_points`
STIRLING = "cdkf"
#: the label variants of the thesis' filters run otherwise: the scaled Merwe rule (the
#: package's default), and UHS closing loops by the thesis' selection (§5.2, §5.3.3:
#: ``loop_closure="select"``) instead of map joining (§3.4, the package's default)
MERWE, SELECT = "merwe", "select"
#: the filters whose sigma-point rule the study sets
SIGMA_POINT_FILTERS = ("ukf", "uhs")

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


def specs_of(name: str, runs: int, entries: list[Entry], *,
             field_per_seed: bool = False) -> list[RunSpec]:
    """One spec per entry and seed ``0 .. runs-1``; an entry is a configuration (its
    label and filter) and the other :class:`RunSpec` fields of its runs. With
    ``field_per_seed`` each seed drives through its own landmark field (the env's
    ``scenario_seed`` is the run's seed), not seed 0's for every run."""
    def env(kw: dict[str, Any], seed: int) -> dict[str, Any]:
        if not field_per_seed:
            return kw
        return {**kw, "env_kwargs": {**kw.get("env_kwargs", {}), "scenario_seed": seed}}

    return [RunSpec(experiment=name, label=config.label, filter=config.filter, seed=seed,
                    **env(kw, seed)) for config, kw in entries for seed in range(runs)]


def stirling(f: str, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Filter ``f``'s ``options`` with the thesis' sigma-point rule (:data:`STIRLING`) set
    where ``f`` has one (UKF-SLAM's own, UHS's global UKF's); other filters' unchanged."""
    opts = dict(options or {})
    if f == "ukf":
        opts["sigma_points"] = STIRLING
    elif f == "uhs":
        opts["global_options"] = {**opts.get("global_options", {}), "sigma_points": STIRLING}
    return opts


def variant(config: Config, name: str) -> Config:
    """``config`` with the label variant ``name`` appended (``uhs/200`` -> ``uhs/200/merwe``)."""
    return replace(config, variant=(*config.variant, name))


def thesis_filter(config: Config, kw: dict[str, Any], *, merwe: bool = True,
                  select: bool = False) -> list[Entry]:
    """The entries of ``config`` run as the thesis writes it: UKF-SLAM and UHS with
    Stirling's sigma points (:func:`stirling`), and their named variants — ``merwe`` (the
    scaled Merwe rule) unless ``merwe=False``, and for UHS with ``select`` the thesis'
    loop-closure rule (``select``: Stirling's points, selection instead of joining).
    Another filter: ``config`` with ``kw`` alone. ``kw`` as an entry's."""
    f = config.filter
    if f not in SIGMA_POINT_FILTERS:
        return [(config, kw)]
    base = kw.get("filter_options", {})
    entries = [(config, {**kw, "filter_options": stirling(f, base)})]
    if merwe:
        entries.append((variant(config, MERWE), {**kw, "filter_options": dict(base)}))
    if select and f == "uhs":
        entries.append((variant(config, SELECT), {**kw, "filter_options": stirling(
            f, {**base, "loop_closure": "select"})}))
    return entries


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
