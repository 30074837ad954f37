"""One run of an experiment: :class:`RunSpec` and :func:`execute`, the code that turns a
spec into its table row and traces.

This module and the simulation and filter code it calls are what a result depends on:
their source is hashed into the results store's key
(:func:`~uhs_lab.experiments.store.code_version`). Scheduling, storage and backends live
in :mod:`~uhs_lab.experiments.sweep` and :mod:`~uhs_lab.experiments.store`. A run that
raises is a result too: ``status="error"`` with the error and a short traceback.
"""

from __future__ import annotations

import functools
import hashlib
import json
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import filters
from uhs_gym import datasets
from uhs_gym.models.noise import Gaussian, Mixture, StudentT
from uhs_lab.episode import run_episode
from uhs_lab.slam_env import make_slam_env

TRACE_KEYS = ("time", "position_error", "orientation_error", "nees", "nis", "nis_dof",
              "pose_std", "pose_cov", "true_pose", "est_pose", "n_landmarks", "ess",
              "step_seconds", "dead_reckoning_error")


@dataclass(frozen=True)
class RunSpec:
    """One episode: where, with which filter and options, and which seed."""

    experiment: str
    label: str
    scenario: str
    filter: str
    seed: int
    scenario_kwargs: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    filter_options: dict = field(default_factory=dict)
    n_particles: int | None = None
    max_steps: int | None = None
    params: dict = field(default_factory=dict)  # the swept parameters, for the table

    def identity(self) -> dict[str, Any]:
        """The columns that say which run a table row is."""
        return {"key": self.key(), "experiment": self.experiment, "label": self.label,
                "scenario": self.scenario, "filter": self.filter, "seed": self.seed,
                "n_particles": self.n_particles, **self.params}

    def key(self) -> str:
        text = json.dumps(asdict(self), sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


def _noise(spec: dict | None):
    """Noise models from JSON-able specs: {"kind": "gaussian"|"mixture"|"student_t", ...}."""
    if spec is None:
        return None
    kind = spec.get("kind", "gaussian")
    args = {k: v for k, v in spec.items() if k != "kind"}
    cls = {"gaussian": Gaussian, "mixture": Mixture, "student_t": StudentT}.get(kind)
    if cls is None:
        raise ValueError(f"noise kind must be gaussian, mixture or student_t, got {kind!r}")
    return cls(**args)


Result = tuple[dict[str, Any], dict[str, np.ndarray]]


def execute(spec: RunSpec, data_dir: str | Path | None = None,
            checkpoint: str | Path | None = None) -> Result:
    """Run ``spec``: ``(table row, per-step trace arrays)``. Exceptions become a row with
    ``status="error"`` (and no traces). ``data_dir``: where recorded datasets are (see
    :func:`uhs_gym.datasets.data_root`); ``checkpoint``: the file a simulated run saves
    its state to every :data:`CHECKPOINT_EVERY` seconds and resumes from
    (:func:`run_episode`: a killed run goes on there, with the same result). Neither is
    part of the result; ``run_seconds`` counts every part of a resumed run."""
    row = spec.identity()
    t0 = time.perf_counter()
    arrays: dict[str, np.ndarray] = {}
    try:
        if spec.scenario.startswith("dataset:"):
            arrays = _run_dataset(spec, row, data_dir)
        else:
            arrays = _run_simulated(spec, row, checkpoint)
        row["status"] = "ok"
    except Exception as exc:  # a failed run is a result too
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=5)
        arrays = {}
    row["run_seconds"] = time.perf_counter() - t0 + row.get("resumed_seconds", 0.0)
    return row, arrays


def _run_simulated(spec: RunSpec, row: dict[str, Any],
                   checkpoint: str | Path | None = None) -> dict[str, np.ndarray]:
    env_kwargs = dict(spec.env_kwargs)
    for name in ("motion_noise", "sensor_noise"):
        if name in env_kwargs:
            env_kwargs[name] = _noise(env_kwargs[name])
    # the options stay plain data (covariances as nested lists): they are the
    # env spec's record of the filter
    env = make_slam_env(spec.scenario, filter=spec.filter, n_particles=spec.n_particles,
                        scenario_seed=spec.seed if spec.params.get("field_per_seed") else 0,
                        scenario_kwargs=spec.scenario_kwargs,
                        filter_options=dict(spec.filter_options), info_joint_cov=False,
                        **env_kwargs)
    try:
        rec = run_episode(env, seed=spec.seed, max_steps=spec.max_steps,
                          checkpoint=checkpoint, checkpoint_every=CHECKPOINT_EVERY)
    finally:
        env.close()
    row.update({k: v for k, v in rec.summary.items()
                if isinstance(v, (int, float, str, bool)) or v is None})
    return rec.arrays(TRACE_KEYS)


#: seconds of wall time between a simulated run's checkpoints (with ``checkpoint``)
CHECKPOINT_EVERY = 600.0

DATASET_LOADERS = {"acfr_car_park": "load_acfr_car_park", "victoria_park": "load_victoria_park"}


@functools.lru_cache(maxsize=4)
def _odometry_calibration(name: str, root: str):
    """:func:`uhs_gym.calibration.calibrate_odometry` of a dataset (once per process:
    deterministic, about 10 s)."""
    from uhs_gym.calibration import calibrate_odometry

    return calibrate_odometry(getattr(datasets, DATASET_LOADERS[name])(root))


def _run_dataset(spec: RunSpec, row: dict[str, Any],
                 data_dir: str | Path | None) -> dict[str, np.ndarray]:
    """Replay a recorded dataset through a filter (``scenario="dataset:NAME"``); traces:
    ``time``, ``position_error``, ``est_xy``, ``ref_xy``, dead reckoning's ``dr_xy`` at the
    reference times, the final ``map_xy``."""
    name = spec.scenario.split(":", 1)[1]
    if name not in DATASET_LOADERS:
        raise ValueError(f"dataset must be one of {sorted(DATASET_LOADERS)}, got {name!r}")
    root = datasets.data_root(name, data_dir)
    run = getattr(datasets, DATASET_LOADERS[name])(root)
    options = dict(spec.filter_options)
    odometry = spec.params.get("odometry", "raw")
    if odometry == "calibrated":  # one shared calibration: every filter gets the same
        cal = _odometry_calibration(name, str(root))
        run = cal.apply(run)
        options["motion_noise_cov"] = cal.motion_noise_cov
        row.update(odo_speed_scale=cal.speed_scale, odo_steer_scale=cal.steer_scale,
                   odo_steer_offset=cal.steer_offset, odo_sigma_v=cal.sigma_v,
                   odo_sigma_steer=cal.sigma_steer)
    elif odometry != "raw":
        raise ValueError(f"params['odometry'] must be 'raw' or 'calibrated', got {odometry!r}")
    if spec.n_particles is not None:
        options["n_particles"] = spec.n_particles
    filt = filters.make(spec.filter, vehicle=run.vehicle, **options)
    ranges = {k: spec.params[k] for k in ("max_range", "min_range") if k in spec.params}
    # ``duration``: seconds of data from the run's start (None: all of it)
    duration = spec.params.get("duration")
    t_end = None if duration is None else (
        run.extras.get("start_time", float(run.odometry[0, 0])) + float(duration))
    t0 = time.perf_counter()
    res = datasets.replay(run, filt, association=spec.params.get("association", "known"),
                          t_end=t_end, seed=spec.seed, **ranges)
    wall = time.perf_counter() - t0
    dr = datasets.replay(run, None, t_end=t_end)
    steps = max(filt.counters["predicts"], 1)
    row.update(position_rmse=res.position_rmse, dead_reckoning_rmse=dr.position_rmse,
               map_rmse=res.landmark_rmse, mapped=res.landmarks_mapped,
               mean_nis_per_dof=res.nis_per_dof, wall_seconds=wall,
               ms_per_step=1e3 * wall / steps, steps=steps,
               final_position_error=float(np.hypot(*(res.est_xy[-1] - res.ref_xy[-1])))
               if len(res.est_xy) else float("nan"))
    row.update(_trajectory_errors(res, run))
    return {"time": res.times, "position_error": np.hypot(*(res.est_xy - res.ref_xy).T),
            "est_xy": res.est_xy, "ref_xy": res.ref_xy, "dr_xy": dr.est_xy,
            "map_xy": filt.belief(joint=False).landmark_means}


def _trajectory_errors(res, run) -> dict[str, float]:
    """evo's APE (no alignment: the replay starts at the reference's start pose; and
    Umeyama-aligned) and RPE over 10 m, when evo is installed (extra ``.[eval]``)."""
    try:
        from uhs_lab.trajectory import evaluate_replay

        plain = evaluate_replay(res, run, align="none")
        aligned = evaluate_replay(res, run, align="umeyama")
    except ImportError:
        return {}
    return {"ape_rmse": plain["ape_rmse"], "ape_rmse_aligned": aligned["ape_rmse"],
            "rpe_trans_rmse": plain["rpe_trans_rmse"], "rpe_rot_rmse": plain["rpe_rot_rmse"]}
