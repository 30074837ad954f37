"""One run of an experiment: :class:`RunSpec` and :func:`execute`, the code that turns a
spec into its table row and traces.

This module and the simulation and filter code it calls are what a result depends on:
their source is hashed into the results store's key
(:func:`~uhs_lab.experiments.versions.code_version`). Scheduling, storage and backends live
in :mod:`~uhs_lab.experiments.sweep` and :mod:`~uhs_lab.experiments.store`. A run that
raises is a result too: ``status="error"`` with the error and a short traceback.
"""

from __future__ import annotations

import functools
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

import filters
from filters import SLAMBelief
from uhs_gym import datasets
from uhs_lab.episode import run_episode
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.slam_env import make_slam_env

__all__ = ["CHECKPOINT_EVERY", "TRACE_KEYS", "Result", "RunSpec", "build_env", "execute"]

TRACE_KEYS = ("time", "position_error", "orientation_error", "nees", "nis", "nis_dof",
              "pose_std", "pose_cov", "true_pose", "est_pose", "n_landmarks", "ess",
              "step_seconds", "dead_reckoning_error")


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
        if spec.replay is not None:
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


def build_env(spec: RunSpec, *, filter_options: dict | None = None,
              **env_kwargs: Any) -> SLAMBelief:
    """The env and filter a simulated ``spec`` runs (:func:`execute`'s): ``filter_options``
    added to the spec's, ``env_kwargs`` (``gym.make`` arguments, noise models included)
    in place of the spec's — for diagnoses that replay a run with one thing changed."""
    if spec.replay is not None:
        raise ValueError(f"spec {spec.label!r} replays a dataset: it has no env")
    kwargs: dict[str, Any] = dict(spec.env_kwargs)
    for name in ("motion_noise", "sensor_noise"):
        if getattr(spec, name) is not None:
            kwargs[name] = getattr(spec, name).build()
    kwargs.update(env_kwargs)
    # the options stay plain data (covariances as nested lists): they are the
    # env spec's record of the filter
    return make_slam_env(spec.scenario, filter=spec.filter, n_particles=spec.n_particles,
                         scenario_kwargs=spec.scenario_kwargs, matched=spec.matched,
                         filter_options={**spec.filter_options, **(filter_options or {})},
                         info_joint_cov=False, **kwargs)


def _run_simulated(spec: RunSpec, row: dict[str, Any],
                   checkpoint: str | Path | None = None) -> dict[str, np.ndarray]:
    env = build_env(spec)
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
    """Replay a recorded dataset through a filter (``spec.replay``); traces: ``time``,
    ``position_error``, ``est_xy``, ``ref_xy``, dead reckoning's ``dr_xy`` at the
    reference times, the final ``map_xy``."""
    rp = spec.replay
    if rp.dataset not in DATASET_LOADERS:
        raise ValueError(f"dataset must be one of {sorted(DATASET_LOADERS)}, got {rp.dataset!r}")
    root = datasets.data_root(rp.dataset, data_dir)
    run = getattr(datasets, DATASET_LOADERS[rp.dataset])(root)
    options = dict(spec.filter_options)
    if rp.odometry == "calibrated":  # one shared calibration: every filter gets the same
        cal = _odometry_calibration(rp.dataset, str(root))
        run = cal.apply(run)
        options["motion_noise_cov"] = cal.motion_noise_cov
        row.update(odo_speed_scale=cal.speed_scale, odo_steer_scale=cal.steer_scale,
                   odo_steer_offset=cal.steer_offset, odo_sigma_v=cal.sigma_v,
                   odo_sigma_steer=cal.sigma_steer)
    if spec.n_particles is not None:
        options["n_particles"] = spec.n_particles
    if spec.matched != "nominal":
        options["matched"] = spec.matched
    filt = filters.make(spec.filter, vehicle=run.vehicle, **options)
    ranges = {k: getattr(rp, k) for k in ("max_range", "min_range")
              if getattr(rp, k) is not None}
    t_end = None if rp.duration is None else (
        run.extras.get("start_time", float(run.odometry[0, 0])) + float(rp.duration))
    t0 = time.perf_counter()
    res = datasets.replay(run, filt, association=rp.ids, t_end=t_end, seed=spec.seed,
                          **ranges)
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
