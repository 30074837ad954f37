"""Estimation metrics (DESIGN §9) and ``run_episode``.

Per step: position error [m], orientation error [rad, wrapped], pose NEES (3 dof),
NIS of the scan's innovations (2 dof per associated observation), map RMSE over mapped
landmarks and the share of landmarks inside their 2-sigma ellipse. Monte Carlo
averages are judged against two-sided 95% chi-square bands.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from uhs_gym.geometry import wrap_angle

#: squared Mahalanobis radius of the 2-sigma ellipse in 2-D (86.5 % probability)
TWO_SIGMA_2D = 4.0


def pose_error(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """``true - est`` with the heading difference wrapped, ``(..., 3)``."""
    e = np.asarray(true, float) - np.asarray(est, float)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


def position_error(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Euclidean position error [m]."""
    e = np.asarray(true, float)[..., :2] - np.asarray(est, float)[..., :2]
    return np.hypot(e[..., 0], e[..., 1])


def orientation_error(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Absolute wrapped heading error [rad]."""
    return np.abs(wrap_angle(np.asarray(true, float)[..., 2] - np.asarray(est, float)[..., 2]))


def nees(error: np.ndarray, cov: np.ndarray) -> float:
    """Normalised estimation error squared ``e^T P^-1 e``; ``inf`` when ``P`` is not
    positive definite (a singular covariance claims certainty in some direction)."""
    try:
        chol = np.linalg.cholesky(0.5 * (cov + cov.T))
    except np.linalg.LinAlgError:
        return math.inf
    v = np.linalg.solve(chol, error)
    return float(v @ v)


def pose_nees(est: np.ndarray, cov: np.ndarray, true: np.ndarray) -> float:
    """Pose NEES (3 dof)."""
    return nees(pose_error(est, true), cov)


def nis(innovation: np.ndarray, s: np.ndarray) -> float:
    """Normalised innovation squared ``nu^T S^-1 nu`` (dof = len(nu))."""
    return nees(innovation, s)


def chi2_band(dof: int, n_runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band for the *average* of ``n_runs`` chi-square(dof) statistics."""
    lo = chi2.ppf((1 - confidence) / 2, dof * n_runs) / n_runs
    hi = chi2.ppf(1 - (1 - confidence) / 2, dof * n_runs) / n_runs
    return float(lo), float(hi)


def match_landmarks(belief, true_landmarks: np.ndarray, by: str = "ids",
                    max_distance: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(est_index, true_index)`` between mapped and true landmarks.

    ``by="ids"``: the belief's ids are true ids (known association). ``by="nearest"``:
    one-to-one assignment minimising distance (Hungarian), pairs farther than
    ``max_distance`` [m] dropped — what is left unmatched is spurious.
    """
    m = belief.landmark_means.shape[0]
    if m == 0:
        return np.empty(0, int), np.empty(0, int)
    if by == "ids":
        ids = np.asarray(belief.landmark_ids)
        ok = (ids >= 0) & (ids < len(true_landmarks))
        return np.flatnonzero(ok), ids[ok]
    if by != "nearest":
        raise ValueError(f"by must be 'ids' or 'nearest', got {by!r}")
    d = np.hypot(*(belief.landmark_means[:, None, :] - true_landmarks[None, :, :]).transpose(
        2, 0, 1))
    r, c = linear_sum_assignment(d)
    keep = d[r, c] <= max_distance
    return r[keep], c[keep]


def map_metrics(belief, true_landmarks: np.ndarray, by: str = "ids",
                max_distance: float = 3.0) -> dict[str, float]:
    """``map_rmse`` [m], ``map_in_2sigma`` (share of matched landmarks whose truth lies in
    their 2-sigma ellipse), ``mapped``, ``matched`` and ``spurious`` counts."""
    est_i, true_i = match_landmarks(belief, true_landmarks, by, max_distance)
    m = belief.landmark_means.shape[0]
    out = {"mapped": float(m), "matched": float(len(est_i)), "spurious": float(m - len(est_i))}
    if len(est_i) == 0:
        out.update(map_rmse=math.nan, map_in_2sigma=math.nan)
        return out
    e = true_landmarks[true_i] - belief.landmark_means[est_i]
    covs = belief.landmark_covs[est_i]
    d2 = np.einsum("ni,ni->n", e, np.linalg.solve(covs, e[..., None])[..., 0])
    out["map_rmse"] = float(np.sqrt(np.mean(np.sum(e * e, axis=1))))
    out["map_in_2sigma"] = float(np.mean(d2 <= TWO_SIGMA_2D))
    return out


@dataclass
class EpisodeRecord:
    """A tidy record of one run: per-step arrays and a summary.

    ``steps`` maps names to arrays of length T: ``time``, ``true_pose (T, 3)``,
    ``est_pose (T, 3)``, ``pose_std (T, 3)``, ``position_error``, ``orientation_error``,
    ``pose_cov (T, 3, 3)``, ``nees``, ``nis`` and ``nis_dof`` (NaN / 0 on steps without an
    update), ``n_landmarks``, ``ess`` (NaN for Gaussian filters), ``step_seconds``.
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


def run_episode(env, filter=None, controller=None, seed: int | None = 0,
                max_steps: int | None = None, stop_when_done: bool = True,
                map_match: str | None = None, progress: bool = False) -> EpisodeRecord:
    """Drive one episode and record estimation metrics every step.

    Args:
        env: a ``CarLikeSLAM-v0`` env, or one already wrapped in ``SLAMBelief`` (then
            ``filter`` must be ``None``).
        filter: a :class:`filters.SLAMFilter` to attach (wrapped here).
        controller: anything with SB3's ``predict(obs)``; default: the waypoint
            controller on the scenario's route, from the true pose.
        seed: reset seed (environment and, derived from it, the filter).
        max_steps: stop after this many steps (default: episode end).
        stop_when_done: stop once the controller reports ``done`` (route finished).
        map_match: ``"ids"`` or ``"nearest"`` for the map metrics (default: ``"ids"``
            under known association, else ``"nearest"``).
        progress: show a tqdm progress bar.
    """
    from filters.wrappers import SLAMBelief

    if isinstance(env, SLAMBelief):
        if filter is not None:
            raise ValueError("env is already a SLAMBelief; pass filter=None")
        wrapped = env
    else:
        if filter is None:
            raise ValueError("filter must be given when env is not a SLAMBelief")
        wrapped = SLAMBelief(env, filter)
    filt = wrapped.filter
    if controller is None:
        from agents.waypoint import WaypointController

        controller = WaypointController.from_env(wrapped)
    if map_match is None:
        map_match = "ids" if filt.association == "known" else "nearest"
    obs, info = wrapped.reset(seed=seed)
    if hasattr(controller, "reset"):
        controller.reset()
    rows: dict[str, list] = {k: [] for k in (
        "time", "true_pose", "est_pose", "pose_std", "pose_cov", "position_error",
        "orientation_error", "nees", "nis", "nis_dof", "n_landmarks", "ess", "step_seconds")}
    limit = max_steps if max_steps is not None else math.inf
    steps = 0
    bar = None
    if progress:
        from tqdm import tqdm

        total = max_steps if max_steps is not None else wrapped.unwrapped.max_steps
        bar = tqdm(total=total, unit="step", mininterval=0.5,
                   desc=f"{type(filt).__name__} on {wrapped.unwrapped.scenario.name}")
    t_start = time.perf_counter()
    while steps < limit:
        action, _ = controller.predict(obs, deterministic=True)
        t0 = time.perf_counter()
        obs, _, terminated, truncated, info = wrapped.step(action)
        dt_step = time.perf_counter() - t0
        steps += 1
        b = info["belief"]
        true = info["true_pose"]
        rows["time"].append(info["time"])
        rows["true_pose"].append(true)
        rows["est_pose"].append(b.pose_mean)
        rows["pose_std"].append(np.sqrt(np.maximum(np.diag(b.pose_cov), 0.0)))
        rows["pose_cov"].append(b.pose_cov)
        rows["position_error"].append(float(position_error(b.pose_mean, true)))
        rows["orientation_error"].append(float(orientation_error(b.pose_mean, true)))
        rows["nees"].append(pose_nees(b.pose_mean, b.pose_cov, true))
        innov = getattr(filt, "last_innovation", None) if obs_scan(info) else None
        if innov is not None:
            rows["nis"].append(nis(*innov))
            rows["nis_dof"].append(len(innov[0]))
        else:
            rows["nis"].append(math.nan)
            rows["nis_dof"].append(0)
        rows["n_landmarks"].append(b.n_landmarks)
        rows["ess"].append(math.nan if b.ess is None else float(b.ess))
        rows["step_seconds"].append(dt_step)
        if bar is not None:
            bar.update(1)
        if terminated or truncated or (stop_when_done and getattr(controller, "done", False)):
            break
    wall = time.perf_counter() - t_start
    if bar is not None:
        bar.close()
    arrays = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    final = info["belief"]
    mm = map_metrics(final, info["true_landmarks"], by=map_match)
    pe, oe = arrays["position_error"], arrays["orientation_error"]
    finite_nees = arrays["nees"][np.isfinite(arrays["nees"])]
    has_nis = arrays["nis_dof"] > 0
    summary = {
        "steps": steps,
        "sim_seconds": float(arrays["time"][-1]) if steps else 0.0,
        "wall_seconds": wall,
        "ms_per_step": 1e3 * float(np.mean(arrays["step_seconds"])) if steps else math.nan,
        "position_rmse": float(np.sqrt(np.mean(pe**2))) if steps else math.nan,
        "final_position_error": float(pe[-1]) if steps else math.nan,
        "orientation_rmse": float(np.sqrt(np.mean(oe**2))) if steps else math.nan,
        "mean_nees": float(np.mean(finite_nees)) if finite_nees.size else math.nan,
        "mean_nis_per_dof": float(np.sum(arrays["nis"][has_nis]) / np.sum(
            arrays["nis_dof"][has_nis])) if has_nis.any() else math.nan,
        "landmarks_true": int(len(info["true_landmarks"])),
        "completed": bool(getattr(controller, "done", False)),
        "terminated_by": info.get("event"),
        **mm,
        **{f"counter_{k}": v for k, v in final.counters.items()
           if isinstance(v, (int, float))},
    }
    config = {"filter": type(filt).__name__, "association": filt.association, "seed": seed,
              "scenario": getattr(wrapped.unwrapped.scenario, "name", "?")}
    final_map = {"landmark_means": np.asarray(final.landmark_means, float).reshape(-1, 2),
                 "landmark_covs": np.asarray(final.landmark_covs, float).reshape(-1, 2, 2),
                 "true_landmarks": np.asarray(info["true_landmarks"], float).reshape(-1, 2)}
    return EpisodeRecord(steps=arrays, summary=summary, config=config, final_map=final_map)


def obs_scan(info: dict) -> bool:
    """Whether this step had a scan (``detected_ids`` is empty otherwise)."""
    return len(info.get("detected_ids", ())) > 0


def monte_carlo_summary(values: np.ndarray, confidence: float = 0.95) -> tuple[float, float]:
    """Mean and half-width of its ``confidence`` interval (Student t) over runs."""
    from scipy.stats import t

    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan
    if v.size == 1:
        return float(v[0]), math.nan
    half = t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size)
    return float(v.mean()), float(half)
