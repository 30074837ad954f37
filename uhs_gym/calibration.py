"""Odometry noise calibration against a recorded run's reference (maximum likelihood).

The filters model the control noise as white: each odometry step adds an independent
draw of ``Q = diag(sigma_v^2, sigma_steer^2)`` (speed [m/s], steering [rad]). Real
odometry errors are correlated in time (a steering offset, wheel slip in a turn), so no
single ``Q`` is right at every time scale; this module finds the ``Q`` under which dead
reckoning is consistent over windows of a chosen length: for each window it dead-reckons
from the reference pose with the recorded odometry, propagates the covariance bases of
``sigma_v^2`` and ``sigma_steer^2`` (the pose covariance is linear in them), and
maximises the Gaussian likelihood of the windows' relative-pose errors against the
reference (position and heading), with the reference's own noise added. It uses the
reference only, never a filter's estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from uhs_gym.datasets import RecordedRun
from uhs_gym.geometry import compose_pose, inverse_pose, wrap_angle
from uhs_gym.models.vehicle import motion, motion_jacobians


@dataclass(frozen=True)
class MotionNoiseCalibration:
    """Result of :func:`calibrate_motion_noise`: ``sigma_v`` [m/s], ``sigma_steer``
    [rad], the windows used, and the mean NEES of the windows' errors under the
    calibrated model and under ``q_prior`` (expected: the number of compared
    dimensions)."""

    sigma_v: float
    sigma_steer: float
    window: float
    n_windows: int
    dims: int
    mean_nees: float
    mean_nees_prior: float

    @property
    def motion_noise_cov(self) -> list[list[float]]:
        """``Q`` as a plain nested list (for filter options)."""
        return [[self.sigma_v**2, 0.0], [0.0, self.sigma_steer**2]]


def _reference_pose(gt: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, gt[:, 0], gt[:, 1]), np.interp(t, gt[:, 0], gt[:, 2]),
                     wrap_angle(np.interp(t, gt[:, 0], np.unwrap(gt[:, 3])))], -1)


def calibrate_motion_noise(run: RecordedRun, window: float = 2.0, *, min_speed: float = 0.5,
                           reference_sigma: tuple[float, float] = (0.02, math.radians(0.5)),
                           q_prior: np.ndarray | None = None) -> MotionNoiseCalibration:
    """Maximum-likelihood ``(sigma_v, sigma_steer)`` of dead reckoning over ``window``
    seconds (windows overlap by half; those with mean speed below ``min_speed`` [m/s]
    are skipped: the reference heading is interpolated there). ``reference_sigma``:
    the reference's position [m] and heading [rad] noise, added for both window ends.
    Needs reference poses with headings (``run.extras["gt_pose"]``: time, x, y, heading
    rows, as the ACFR loader provides); a ``ValueError`` says so otherwise."""
    if not (math.isfinite(window) and window > 0):
        raise ValueError(f"window must be > 0 seconds, got {window!r}")
    gt = run.extras.get("gt_pose")
    if gt is None:
        raise ValueError(f"calibrate_motion_noise needs reference headings "
                         f"(run.extras['gt_pose']); {run.name} has positions only")
    odo, veh = run.odometry, run.vehicle
    dt_med = float(np.median(np.diff(odo[:, 0])))
    w = max(int(round(window / dt_med)), 2)
    t0 = run.extras.get("start_time", float(odo[0, 0]))
    start = int(np.searchsorted(odo[:, 0], t0))
    dims = 3
    errs, bases = [], []
    for k in range(start, len(odo) - w, max(w // 2, 1)):
        if np.mean(odo[k:k + w, 1]) < min_speed:
            continue
        pose = np.zeros(3)
        pv, pa = np.zeros((3, 3)), np.zeros((3, 3))
        for j in range(k, k + w):  # a few thousand 3x3 steps: not a hot path
            u, dt = odo[j, 1:3], odo[j + 1, 0] - odo[j, 0]
            fx, fu = motion_jacobians(pose, u, dt, veh)
            pv = fx @ pv @ fx.T + np.outer(fu[:, 0], fu[:, 0])
            pa = fx @ pa @ fx.T + np.outer(fu[:, 1], fu[:, 1])
            pose = motion(pose, u, dt, veh)
        a, b = _reference_pose(gt, odo[[k, k + w], 0])
        rel = compose_pose(inverse_pose(a), b)
        errs.append(np.r_[pose[:2] - rel[:2], wrap_angle(pose[2] - rel[2])])
        bases.append((pv, pa))
    if len(errs) < 3:
        raise ValueError(f"only {len(errs)} windows of {window} s with mean speed >= "
                         f"{min_speed} m/s: too few to calibrate")
    e = np.array(errs)
    pv_all = np.array([b[0] for b in bases])
    pa_all = np.array([b[1] for b in bases])
    floor = 2.0 * np.diag([reference_sigma[0]**2] * 2 + [reference_sigma[1]**2])

    def nees(qv: float, qa: float) -> np.ndarray:
        p = qv * pv_all + qa * pa_all + floor
        return np.einsum("ni,nij,nj->n", e, np.linalg.inv(p), e)

    def nll(theta: np.ndarray) -> float:
        qv, qa = np.exp(theta)
        p = qv * pv_all + qa * pa_all + floor
        return 0.5 * float(np.sum(np.linalg.slogdet(p)[1] + nees(qv, qa)))

    prior = np.diag([0.3**2, math.radians(2.0)**2]) if q_prior is None else np.asarray(q_prior)
    res = minimize(nll, np.log(np.diag(prior)), method="Nelder-Mead",
                   options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 2000})
    qv, qa = np.exp(res.x)
    return MotionNoiseCalibration(
        sigma_v=float(math.sqrt(qv)), sigma_steer=float(math.sqrt(qa)), window=float(window),
        n_windows=len(e), dims=dims, mean_nees=float(np.mean(nees(qv, qa))),
        mean_nees_prior=float(np.mean(nees(prior[0, 0], prior[1, 1]))))

