"""Trajectory evaluation with evo (absolute and relative pose error) and TUM export.

The SLAM community's yardsticks, computed by `evo <https://github.com/MichaelGrupp/evo>`_
(extra ``.[eval]``): APE — the position error of each estimated pose against the
reference pose at the same time — and RPE — the error of the relative motion over a
fixed driven distance, which does not accumulate drift from the start. Alignments:

* ``"none"`` — the estimate and the reference share their origin (a known start pose:
  the simulator, a dataset whose start pose is taken from the reference);
* ``"umeyama"`` — the rigid transform that best fits the estimate onto the reference
  (Umeyama, no scale), as for a GPS reference in another frame; computed in 3-D by evo
  on ``z = 0`` trajectories and projected back onto the plane, like
  ``evo_ape --align --project_to_plane xy``.

Export for evo's command line: :func:`export_episode` and :func:`export_replay` write
``est.tum`` and ``ref.tum`` (:mod:`uhs_gym.tum`), then e.g.
``evo_ape tum ref.tum est.tum -va --plot``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from uhs_gym.datasets import RecordedRun, ReplayResult
from uhs_gym.tum import write_tum
from uhs_lab.episode import EpisodeRecord

ALIGNMENTS = ("none", "umeyama")


def _evo():
    try:
        from evo.core import metrics, sync, trajectory
        from evo.core.units import Unit
    except ImportError:
        raise ImportError("trajectory evaluation needs evo: pip install -c constraints.txt "
                          '-e ".[eval]"') from None
    return metrics, sync, trajectory, Unit


def to_evo(times, poses):
    """An evo ``PoseTrajectory3D`` of planar ``poses (T, 3)`` or positions ``(T, 2)``
    (identity rotation) at ``times (T,)`` [s]."""
    _, _, trajectory, _ = _evo()
    t = np.asarray(times, dtype=float)
    p = np.asarray(poses, dtype=float)
    phi = p[:, 2] if p.shape[1] == 3 else np.zeros(len(p))
    xyz = np.column_stack([p[:, 0], p[:, 1], np.zeros(len(p))])
    quat = np.column_stack([np.cos(phi / 2.0), np.zeros(len(p)), np.zeros(len(p)),
                            np.sin(phi / 2.0)])  # w x y z
    return trajectory.PoseTrajectory3D(positions_xyz=xyz, orientations_quat_wxyz=quat,
                                       timestamps=t)


def evaluate_trajectory(est_times, est_poses, ref_times, ref_poses, *, align: str = "none",
                        rpe_delta: float = 10.0, max_time_diff: float = 0.05
                        ) -> dict[str, Any]:
    """APE and RPE of an estimate against a reference, poses matched by time (nearest
    within ``max_time_diff`` [s]).

    Returns ``ape_rmse``, ``ape_mean``, ``ape_max`` [m], ``n_matched`` and, when the
    reference has headings (``(T, 3)``), ``rpe_trans_rmse`` [m] and ``rpe_rot_rmse``
    [deg] over pose pairs ``rpe_delta`` metres of driving apart (else NaN: RPE needs the
    reference's orientation).
    """
    if align not in ALIGNMENTS:
        raise ValueError(f"align must be one of {list(ALIGNMENTS)}, got {align!r}")
    if not (math.isfinite(rpe_delta) and rpe_delta > 0):
        raise ValueError(f"rpe_delta must be > 0 metres, got {rpe_delta!r}")
    for name, t, p in (("estimate", est_times, est_poses), ("reference", ref_times, ref_poses)):
        _check_track(name, t, p)
    metrics, sync, trajectory, unit = _evo()
    from evo.core.filters import FilterException
    from evo.core.sync import SyncException

    ref = to_evo(ref_times, ref_poses)
    est = to_evo(est_times, est_poses)
    try:
        ref, est = sync.associate_trajectories(ref, est, max_diff=max_time_diff)
    except SyncException as exc:
        raise ValueError(f"the estimate and the reference share no time stamps within "
                         f"{max_time_diff} s ({exc})") from None
    if ref.num_poses < 2:
        raise ValueError(f"the estimate and the reference share {ref.num_poses} time stamp "
                         f"within {max_time_diff} s; APE needs at least 2")
    if align == "umeyama":
        est.align(ref, correct_scale=False)
        est.project(trajectory.Plane.XY)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    st = ape.get_all_statistics()
    out: dict[str, Any] = {"ape_rmse": float(st["rmse"]), "ape_mean": float(st["mean"]),
                           "ape_max": float(st["max"]), "n_matched": int(ref.num_poses),
                           "rpe_trans_rmse": math.nan, "rpe_rot_rmse": math.nan,
                           "align": align, "rpe_delta": float(rpe_delta)}
    if np.asarray(ref_poses).shape[1] == 3:
        for key, relation in (("rpe_trans_rmse", metrics.PoseRelation.translation_part),
                              ("rpe_rot_rmse", metrics.PoseRelation.rotation_angle_deg)):
            rpe = metrics.RPE(relation, delta=rpe_delta, delta_unit=unit.meters,
                              all_pairs=False)
            try:
                rpe.process_data((ref, est))
            except (metrics.MetricsException, FilterException):  # shorter than rpe_delta
                continue
            out[key] = float(rpe.get_statistic(metrics.StatisticsType.rmse))
    return out


def _check_track(name: str, times, poses) -> None:
    t = np.asarray(times, dtype=float)
    p = np.asarray(poses, dtype=float)
    if t.ndim != 1 or p.ndim != 2 or p.shape[0] != t.shape[0] or p.shape[1] not in (2, 3):
        raise ValueError(f"{name}: times must be (T,) and poses (T, 3) or (T, 2), got "
                         f"{t.shape} and {p.shape}")
    if t.size < 2:
        raise ValueError(f"{name}: needs at least 2 poses, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise ValueError(f"{name}: times and poses must be finite (no NaN or inf)")
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"{name}: times must increase strictly")


def evaluate_episode(record: EpisodeRecord, **kwargs) -> dict[str, Any]:
    """:func:`evaluate_trajectory` of an episode's estimate against its true path
    (known start: ``align="none"`` by default)."""
    s = record.steps
    return evaluate_trajectory(s["time"], s["est_pose"], s["time"], s["true_pose"], **kwargs)


def evaluate_replay(result: ReplayResult, run: RecordedRun, **kwargs) -> dict[str, Any]:
    """:func:`evaluate_trajectory` of a dataset replay against the run's reference:
    the reference poses with headings where the run has them (``extras["gt_pose"]``,
    ACFR), else the reference positions (then no RPE)."""
    est_t, est = _replay_estimate(result)
    ref_t, ref = reference_track(run)
    return evaluate_trajectory(est_t, est, ref_t, ref, **kwargs)


def reference_track(run: RecordedRun) -> tuple[np.ndarray, np.ndarray]:
    """The run's reference as ``(times, poses (T, 3))`` when it has headings, else
    ``(times, positions (T, 2))``."""
    gt = run.extras.get("gt_pose")
    if gt is not None:
        return gt[:, 0], gt[:, 1:4]
    return run.reference[:, 0], run.reference[:, 1:3]


def _replay_estimate(result: ReplayResult) -> tuple[np.ndarray, np.ndarray]:
    if result.est_track is None:
        raise ValueError("the replay result has no estimated track (made by an older "
                         "uhs_gym.datasets.replay)")
    t, poses = result.est_track[:, 0], result.est_track[:, 1:4]
    keep = np.r_[True, np.diff(t) > 0]  # one pose per time stamp
    return t[keep], poses[keep]


def export_episode(record: EpisodeRecord, folder: str | Path) -> tuple[Path, Path]:
    """``folder/est.tum`` (the filter's estimate) and ``folder/ref.tum`` (the true
    path) of an episode."""
    folder = Path(folder)
    s = record.steps
    return (write_tum(folder / "est.tum", s["time"], s["est_pose"]),
            write_tum(folder / "ref.tum", s["time"], s["true_pose"]))


def export_replay(result: ReplayResult, run: RecordedRun, folder: str | Path
                  ) -> tuple[Path, Path]:
    """``folder/est.tum`` (every estimated pose of the replay) and ``folder/ref.tum``
    (the run's reference, with headings where it has them)."""
    folder = Path(folder)
    est_t, est = _replay_estimate(result)
    ref_t, ref = reference_track(run)
    return (write_tum(folder / "est.tum", est_t, est),
            write_tum(folder / "ref.tum", ref_t, ref, comment=f"reference of {run.name}"))
