"""Run (scenario x filter x parameters x seeds) through ``run_episode``, in parallel,
cached and resumable.

Each run is a :class:`RunSpec`; its cache key is a hash of its JSON. A finished run
leaves ``OUT/runs/KEY.json`` (summary row) and ``KEY.npz`` (per-step traces); a second
call finds them and performs no episode. A run that raises is recorded with its error
(``status="error"``), never dropped. Results are one tidy table of every run cached in
``OUT``, ``OUT/results.csv`` (and ``results.parquet`` when pyarrow is installed).
"""

from __future__ import annotations

import csv
import hashlib
import json
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

import filters
from uhs_gym import datasets
from uhs_gym.models.noise import Gaussian, Mixture, StudentT
from uhs_lab.episode import run_episode
from uhs_lab.slam_env import make_slam_env

TRACE_KEYS = ("time", "position_error", "orientation_error", "nees", "nis", "nis_dof",
              "pose_std", "pose_cov", "true_pose", "est_pose", "n_landmarks", "ess",
              "step_seconds")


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


def run_one(spec: RunSpec, out: str | Path | None = None) -> dict[str, Any]:
    """Run one spec (or read it from the cache in ``out``); returns its table row."""
    row: dict[str, Any] = {"key": spec.key(), "experiment": spec.experiment,
                           "label": spec.label, "scenario": spec.scenario,
                           "filter": spec.filter, "seed": spec.seed,
                           "n_particles": spec.n_particles, **spec.params}
    cache = Path(out) / "runs" / f"{spec.key()}.json" if out is not None else None
    if cache is not None and cache.exists():
        return json.loads(cache.read_text())
    t0 = time.perf_counter()
    if spec.scenario.startswith("dataset:"):
        return _finish(row, _run_dataset(spec, row, cache), cache, t0)
    try:
        env_kwargs = dict(spec.env_kwargs)
        for name in ("motion_noise", "sensor_noise"):
            if name in env_kwargs:
                env_kwargs[name] = _noise(env_kwargs[name])
        # the options stay plain data (covariances as nested lists): they are the
        # env spec's record of the filter
        env = make_slam_env(spec.scenario, filter=spec.filter, n_particles=spec.n_particles,
                            scenario_seed=spec.seed if spec.params.get("field_per_seed")
                            else 0, scenario_kwargs=spec.scenario_kwargs,
                            filter_options=dict(spec.filter_options), info_joint_cov=False,
                            **env_kwargs)
        rec = run_episode(env, seed=spec.seed, max_steps=spec.max_steps)
        row.update({k: v for k, v in rec.summary.items()
                    if isinstance(v, (int, float, str, bool)) or v is None})
        row["status"] = "ok"
        if cache is not None:
            np.savez_compressed(cache.with_suffix(".npz"), **rec.arrays(TRACE_KEYS))
    except Exception as exc:  # a failed run is a result too
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=5)
    return _finish(row, row, cache, t0)


def _finish(row, result, cache, t0):
    row = dict(result)
    row["run_seconds"] = time.perf_counter() - t0
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps(row, default=float))
    return row


DATASET_LOADERS = {"acfr_car_park": "load_acfr_car_park", "victoria_park": "load_victoria_park"}


def _run_dataset(spec: RunSpec, row: dict[str, Any], cache: Path | None) -> dict[str, Any]:
    """Replay a recorded dataset through a filter (``scenario="dataset:NAME"``); the trace
    (``time``, ``position_error``, ``est_xy``, ``ref_xy``, dead reckoning's ``dr_xy`` at the
    reference times, the final ``map_xy``) goes to ``KEY.npz`` next to the cache."""
    row = dict(row)
    try:
        name = spec.scenario.split(":", 1)[1]
        if name not in DATASET_LOADERS:
            raise ValueError(f"dataset must be one of {sorted(DATASET_LOADERS)}, got {name!r}")
        data_dir = Path(spec.params.get("data_dir", "../shared/data")) / name
        run = getattr(datasets, DATASET_LOADERS[name])(data_dir)
        options = dict(spec.filter_options)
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
                              t_end=t_end, **ranges)
        wall = time.perf_counter() - t0
        dr = datasets.replay(run, None, t_end=t_end)
        steps = max(filt.counters["predicts"], 1)
        row.update(position_rmse=res.position_rmse, dead_reckoning_rmse=dr.position_rmse,
                   map_rmse=res.landmark_rmse, mapped=res.landmarks_mapped,
                   mean_nis_per_dof=res.nis_per_dof, wall_seconds=wall,
                   ms_per_step=1e3 * wall / steps, steps=steps,
                   final_position_error=float(np.hypot(*(res.est_xy[-1] - res.ref_xy[-1])))
                   if len(res.est_xy) else float("nan"),
                   status="ok")
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(cache.with_suffix(".npz"), time=res.times,
                                position_error=np.hypot(*(res.est_xy - res.ref_xy).T),
                                est_xy=res.est_xy, ref_xy=res.ref_xy, dr_xy=dr.est_xy,
                                map_xy=filt.belief(joint=False).landmark_means)
    except Exception as exc:
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=5)
    return row


def _run_star(args):
    return run_one(*args)


def run_specs(specs: list[RunSpec], out: str | Path, jobs: int = 1,
              progress: bool = True) -> list[dict[str, Any]]:
    """Run every spec (cached ones are read back), serially or in ``jobs`` processes;
    writes the tidy table and returns its rows in spec order."""
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    todo = [(s, out) for s in specs]
    rows: list[dict[str, Any]]
    if jobs <= 1:
        rows = [run_one(s, o) for s, o in tqdm(todo, disable=not progress, unit="run")]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            rows = list(tqdm(pool.map(_run_star, todo), total=len(todo), disable=not progress,
                             unit="run"))
    # the table covers every run cached in ``out`` (all experiments run there so far)
    order = {r["key"]: i for i, r in enumerate(rows)}
    cached = [json.loads(f.read_text()) for f in sorted((out / "runs").glob("*.json"))]
    cached.sort(key=lambda r: (r["key"] not in order, order.get(r["key"], 0),
                               r.get("experiment", ""), r.get("label", ""), r.get("seed", 0)))
    write_table(cached, out)
    return rows


def write_table(rows: list[dict[str, Any]], out: Path) -> Path:
    """``results.csv`` (all columns that any row has), plus Parquet with pyarrow."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols and k != "traceback":
                cols.append(k)
    path = out / "results.csv"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return path
    pq.write_table(pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows]),
                   out / "results.parquet")
    return path


def read_table(out: str | Path) -> list[dict[str, Any]]:
    """Rows of ``results.csv`` with numbers parsed."""
    rows = []
    with open(Path(out) / "results.csv") as fh:
        for r in csv.DictReader(fh):
            parsed = {}
            for k, v in r.items():
                try:
                    parsed[k] = float(v) if v not in ("", "None") else None
                except ValueError:
                    parsed[k] = v
            rows.append(parsed)
    return rows
