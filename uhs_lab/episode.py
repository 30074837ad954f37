"""The one episode loop: drive a controller or policy, record estimation metrics.

:func:`run_episode` serves the demo, the experiments, the benchmarks and policy
evaluation alike (a waypoint route, a baseline explorer or a trained SB3 model).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np

from agents import WaypointController
from filters import SLAMBelief, SLAMFilter, find_slam_wrapper
from uhs_gym.metrics import map_metrics, nis, orientation_error, pose_nees, position_error

STEP_KEYS = ("time", "true_pose", "est_pose", "pose_std", "pose_cov", "position_error",
             "orientation_error", "nees", "nis", "nis_dof", "n_landmarks", "ess", "reward",
             "step_seconds", "dead_reckoning_error")


@dataclass
class EpisodeRecord:
    """A tidy record of one run: per-step arrays and a summary.

    ``steps`` maps names to arrays of length T: ``time`` [s], ``true_pose (T, 3)``,
    ``est_pose (T, 3)``, ``pose_std (T, 3)``, ``position_error`` [m],
    ``orientation_error`` [rad], ``pose_cov (T, 3, 3)``, ``nees``, ``nis`` and ``nis_dof``
    (NaN / 0 on steps without an update), ``n_landmarks``, ``ess`` (NaN for Gaussian
    filters), ``reward``, ``step_seconds``, ``dead_reckoning_error`` [m] (the odometry
    alone, integrated from the start pose).
    ``final_map``: the map at the end, ``landmark_means (M, 2)`` and ``landmark_covs
    (M, 2, 2)`` [m, m^2], and the ``true_landmarks (L, 2)``.
    """

    steps: dict[str, np.ndarray]
    summary: dict[str, Any]
    config: dict[str, Any] = field(default_factory=dict)
    final_map: dict[str, np.ndarray] = field(default_factory=dict)

    def arrays(self, keys=None) -> dict[str, np.ndarray]:
        """The ``.npz`` content: the step arrays (those in ``keys``, default all) and the
        final map under ``final_*`` names."""
        steps = {k: v for k, v in self.steps.items() if keys is None or k in keys}
        return {**steps, **{f"final_{k}": v for k, v in self.final_map.items()}}

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (``.npz`` with the arrays) and ``path`` + ``.json`` (summary)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path.with_suffix(".npz"), **self.arrays())
        with open(path.with_suffix(".json"), "w") as fh:
            json.dump({"summary": self.summary, "config": self.config}, fh, indent=2,
                      default=_json_default)
        return path.with_suffix(".npz")

    @classmethod
    def load(cls, path: str | Path) -> EpisodeRecord:
        path = Path(path)
        with np.load(path.with_suffix(".npz")) as data:
            steps = {k: data[k] for k in data.files if not k.startswith("final_")}
            final = {k[6:]: data[k] for k in data.files if k.startswith("final_")}
        with open(path.with_suffix(".json")) as fh:
            meta = json.load(fh)
        return cls(steps=steps, summary=meta["summary"], config=meta.get("config", {}),
                   final_map=final)


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def had_scan(info: dict) -> bool:
    """Whether this step's scan detected anything (an innovation to score)."""
    return info.get("n_detected", 0) > 0


def _attach(env: gym.Env, filter: SLAMFilter | None) -> tuple[gym.Env, SLAMBelief]:
    """The env to step and the SLAMBelief in it (attaching ``filter`` if given)."""
    if filter is not None:
        try:
            find_slam_wrapper(env)
        except ValueError:
            wrapped = SLAMBelief(env, filter)
            return wrapped, wrapped
        raise ValueError("env already runs a filter (SLAMBelief); pass filter=None")
    try:
        return env, find_slam_wrapper(env)
    except ValueError:
        raise ValueError("filter must be given when env has no SLAMBelief wrapper") from None


def run_episode(env: gym.Env, filter: SLAMFilter | None = None, controller=None,
                seed: int | None = 0, max_steps: int | None = None,
                stop_when_done: bool = True, map_match: str | None = None,
                progress: bool = False, checkpoint: str | Path | None = None,
                checkpoint_every: float = 600.0) -> EpisodeRecord:
    """Drive one episode and record estimation metrics every step.

    Args:
        env: a ``CarLikeSLAM-v0`` env, or one with a ``SLAMBelief`` in its wrapper chain
            (a ``make_slam_env`` env, an active-SLAM task); then ``filter`` must be
            ``None``.
        filter: a :class:`filters.SLAMFilter` to attach (wrapped here).
        controller: anything with SB3's ``predict(obs, state, episode_start,
            deterministic)`` — a baseline, a trained model; default: the waypoint
            controller on the scenario's route, from the true pose.
        seed: reset seed (environment and, derived from it, the filter).
        max_steps: stop after this many steps (default: episode end).
        stop_when_done: stop once the controller reports ``done`` (route finished).
        map_match: ``"ids"`` or ``"nearest"`` for the map metrics (default: ``"ids"``
            under known association, else ``"nearest"``).
        progress: show a tqdm progress bar.
        checkpoint: a file that the loop's whole state (env, filter, controller, the
            record so far) is saved to every ``checkpoint_every`` seconds [s] of wall
            time, and resumed from when it exists: a run killed midway and called again
            with the same arguments goes on from its last save and returns the record of
            an uninterrupted run. The file is removed when the episode ends. A resumed
            run's summary has ``resumes`` (how many) and ``resumed_seconds`` (wall time
            before the last resume; ``wall_seconds`` counts every part).

    The summary holds the estimation metrics (``position_rmse``, ``mean_nees``,
    ``map_rmse``, ...) and the policy's (``return``, ``path_length`` [m], ``final_nees``
    and ``term_NAME``: each reward term of ``info["reward_terms"]`` summed).
    """
    if not (isinstance(checkpoint_every, (int, float)) and 0 <= checkpoint_every < math.inf):
        raise ValueError(f"checkpoint_every must be a finite number of seconds >= 0, got "
                         f"{checkpoint_every!r}")
    # what a checkpoint must have been made with to be resumed by this call
    calling = {"seed": seed, "max_steps": max_steps, "stop_when_done": stop_when_done,
               "map_match": map_match}
    loop = _load_checkpoint(checkpoint, calling) if checkpoint is not None else None
    if loop is None:
        loop = _begin(env, filter, controller, seed, calling)
    # a resumed run goes on with the saved env and controller, not the caller's
    env, controller, rows, terms = loop["env"], loop["controller"], loop["rows"], loop["terms"]
    obs, info, state, start = loop["obs"], loop["info"], loop["state"], loop["start"]
    steps, path, prev_xy = loop["steps"], loop["path"], loop["prev_xy"]
    earlier, resumes = loop["elapsed"], loop["resumes"]
    slam = find_slam_wrapper(env)
    filt = slam.filter
    base = env.unwrapped
    if map_match is None:
        map_match = "ids" if filt.association == "known" else "nearest"
    limit = max_steps if max_steps is not None else math.inf
    bar = None
    if progress:
        from tqdm import tqdm

        total = max_steps if max_steps is not None else base.max_steps
        bar = tqdm(total=total, initial=steps, unit="step", mininterval=0.5,
                   desc=f"{type(filt).__name__} on {base.scenario.name}")
    t_start = last_save = time.perf_counter()
    while steps < limit:
        action, state = controller.predict(obs, state=state, episode_start=np.array([start]),
                                           deterministic=True)
        start = False
        t0 = time.perf_counter()
        obs, reward, terminated, truncated, info = env.step(action)
        dt_step = time.perf_counter() - t0
        steps += 1
        _record_step(rows, info, filt, reward, dt_step)
        for k, v in info.get("reward_terms", {}).items():
            terms[k] = terms.get(k, 0.0) + float(v)
        xy = np.asarray(info["true_pose"][:2], float)
        path += float(np.hypot(*(xy - prev_xy)))
        prev_xy = xy
        if bar is not None:
            bar.update(1)
        if terminated or truncated or (stop_when_done and getattr(controller, "done", False)):
            break
        if checkpoint is not None and time.perf_counter() - last_save >= checkpoint_every:
            _save_checkpoint(checkpoint, {
                "calling": calling, "env": env, "controller": controller, "obs": obs,
                "info": info, "state": state, "start": start, "rows": rows,
                "terms": terms, "steps": steps, "path": path, "prev_xy": prev_xy,
                "elapsed": earlier + time.perf_counter() - t_start, "resumes": resumes})
            last_save = time.perf_counter()
    wall = earlier + time.perf_counter() - t_start
    if bar is not None:
        bar.total = steps  # the route (or the episode) is done: the bar ends full
        bar.refresh()
        bar.close()
    arrays = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    final = info["belief"]
    summary = {
        **_estimation_summary(arrays, steps, wall),
        "landmarks_true": int(len(info["true_landmarks"])),
        "completed": bool(getattr(controller, "done", False)),
        "terminated_by": info.get("event"),
        "return": float(np.sum(arrays["reward"])),
        "path_length": path,
        **map_metrics(final, info["true_landmarks"], by=map_match),
        **{f"counter_{k}": v for k, v in final.counters.items()
           if isinstance(v, (int, float))},
        **{f"term_{k}": v for k, v in terms.items()},
    }
    if final.counters.get("fusion_nis_dof"):  # the hybrids' map joining (2 dof a constraint)
        summary["mean_fusion_nis_per_dof"] = float(final.counters["fusion_nis"]
                                                   / final.counters["fusion_nis_dof"])
    config = {"filter": type(filt).__name__, "association": filt.association, "seed": seed,
              "scenario": getattr(base.scenario, "name", "?")}
    final_map = {"landmark_means": np.asarray(final.landmark_means, float).reshape(-1, 2),
                 "landmark_covs": np.asarray(final.landmark_covs, float).reshape(-1, 2, 2),
                 "true_landmarks": np.asarray(info["true_landmarks"], float).reshape(-1, 2)}
    if resumes:
        summary.update(resumes=resumes, resumed_seconds=earlier)
        env.close()  # the resumed env is this call's; the caller closes its own
    if checkpoint is not None:
        Path(checkpoint).unlink(missing_ok=True)
    return EpisodeRecord(steps=arrays, summary=summary, config=config, final_map=final_map)


def _begin(env: gym.Env, filter: SLAMFilter | None, controller, seed: int | None,
           calling: dict[str, Any]) -> dict[str, Any]:
    """The loop's state at the start of an episode (the env reset)."""
    env, _ = _attach(env, filter)
    if controller is None:
        controller = WaypointController.from_env(env)
    obs, info = env.reset(seed=seed)
    if hasattr(controller, "reset"):
        controller.reset()
    return {"calling": calling, "env": env, "controller": controller, "obs": obs,
            "info": info, "state": None, "start": True,
            "rows": {k: [] for k in STEP_KEYS}, "terms": {}, "steps": 0, "path": 0.0,
            "prev_xy": np.asarray(info["true_pose"][:2], float), "elapsed": 0.0,
            "resumes": 0}


def _record_step(rows: dict[str, list], info: dict, filt: SLAMFilter, reward: float,
                 dt_step: float) -> None:
    """Append one step's metrics (see :class:`EpisodeRecord`) to ``rows``."""
    b = info["belief"]
    true = info["true_pose"]
    rows["time"].append(info["time"])
    rows["true_pose"].append(true)
    rows["est_pose"].append(b.pose_mean)
    rows["pose_std"].append(np.sqrt(np.maximum(np.diag(b.pose_cov), 0.0)))
    rows["pose_cov"].append(b.pose_cov)
    rows["position_error"].append(float(position_error(b.pose_mean, true)))
    rows["orientation_error"].append(float(orientation_error(b.pose_mean, true)))
    rows["dead_reckoning_error"].append(float(position_error(
        info["dead_reckoning_pose"], true)) if "dead_reckoning_pose" in info else math.nan)
    rows["nees"].append(pose_nees(b.pose_mean, b.pose_cov, true))
    innov = getattr(filt, "last_innovation", None) if had_scan(info) else None
    if innov is not None:
        rows["nis"].append(nis(*innov))
        rows["nis_dof"].append(len(innov[0]))
    else:
        rows["nis"].append(math.nan)
        rows["nis_dof"].append(0)
    rows["n_landmarks"].append(b.n_landmarks)
    rows["ess"].append(math.nan if b.ess is None else float(b.ess))
    rows["reward"].append(float(reward))
    rows["step_seconds"].append(dt_step)


def _save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    """Pickle an episode loop's state to ``path`` atomically (a temporary file renamed:
    a kill while writing leaves the previous checkpoint). cloudpickle, because a
    controller may hold closures (the waypoint controller's true-pose reader)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            cloudpickle.dump(state, fh, protocol=5)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _load_checkpoint(path: str | Path, calling: dict[str, Any]) -> dict[str, Any] | None:
    """The state saved at ``path`` (``None`` if there is none); ``ValueError`` if it was
    saved by a call with other arguments (``calling``). A file that cannot be read as a
    checkpoint (cut short, overwritten) is moved aside to ``*.corrupt`` with a warning
    naming it, and the run starts from the beginning (``None``)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            saved = cloudpickle.load(fh)
        if not isinstance(saved, dict) or not {"calling", "resumes"} <= set(saved):
            raise ValueError(f"holds a {type(saved).__name__}, not run_episode's state")
    except FileNotFoundError:
        return None
    except Exception as exc:  # whatever unpickling raises on foreign bytes
        bad = path.with_name(path.name + ".corrupt")
        warnings.warn(f"checkpoint {path} cannot be read ({type(exc).__name__}: {exc}); "
                      f"moved to {bad.name}, the run starts from the beginning",
                      stacklevel=3)
        os.replace(path, bad)
        return None
    if saved.get("calling") != calling:
        raise ValueError(f"checkpoint {str(path)!r} was saved by run_episode("
                         f"{saved.get('calling')}), not by this call's {calling}: remove it "
                         "or call with its arguments")
    return dict(saved, resumes=saved["resumes"] + 1)


def _estimation_summary(arrays: dict[str, np.ndarray], steps: int,
                        wall: float) -> dict[str, Any]:
    """Trajectory-level figures of the per-step arrays (NaN for an empty episode)."""
    if not steps:
        return {"steps": 0, "sim_seconds": 0.0, "wall_seconds": wall, **dict.fromkeys(
            ("ms_per_step", "position_rmse", "final_position_error", "orientation_rmse",
             "mean_nees", "final_nees", "mean_nis_per_dof", "nees_nonfinite_share",
             "dead_reckoning_rmse"), math.nan)}
    pe, oe, ne = arrays["position_error"], arrays["orientation_error"], arrays["nees"]
    finite_nees = ne[np.isfinite(ne)]
    has_nis = arrays["nis_dof"] > 0
    return {
        "steps": steps,
        "sim_seconds": float(arrays["time"][-1]),
        "wall_seconds": wall,
        "ms_per_step": 1e3 * float(np.mean(arrays["step_seconds"])),
        "position_rmse": float(np.sqrt(np.mean(pe**2))),
        "final_position_error": float(pe[-1]),
        "orientation_rmse": float(np.sqrt(np.mean(oe**2))),
        "mean_nees": float(np.mean(finite_nees)) if finite_nees.size else math.nan,
        # steps whose pose covariance is singular (or whose NEES overflowed): counted, and
        # reported beside the mean over the finite ones
        "nees_nonfinite_share": float(np.mean(~np.isfinite(ne))),
        "final_nees": float(ne[-1]),
        "dead_reckoning_rmse": float(np.sqrt(np.mean(arrays["dead_reckoning_error"] ** 2))),
        "mean_nis_per_dof": float(np.sum(arrays["nis"][has_nis]) / np.sum(
            arrays["nis_dof"][has_nis])) if has_nis.any() else math.nan,
    }
