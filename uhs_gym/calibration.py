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



# ---------------------------------------------------------------------- odometry model


@dataclass(frozen=True)
class OdometryCalibration:
    """Result of :func:`calibrate_odometry`: the odometry correction ``v_e <-
    speed_scale v_e``, ``steer <- steer_scale steer + steer_offset`` [rad] and the white
    noise ``sigma_v`` [m/s], ``sigma_steer`` [rad] left after it; per window length [s]
    the number of windows and their mean NEES under the calibrated model and under the
    raw odometry with ``q_prior`` (expected: 3)."""

    speed_scale: float
    steer_scale: float
    steer_offset: float
    sigma_v: float
    sigma_steer: float
    windows: tuple[float, ...]
    n_windows: tuple[int, ...]
    mean_nees: tuple[float, ...]
    mean_nees_prior: tuple[float, ...]

    @property
    def motion_noise_cov(self) -> list[list[float]]:
        """``Q`` as a plain nested list (for filter options)."""
        return [[self.sigma_v**2, 0.0], [0.0, self.sigma_steer**2]]

    def correct(self, odometry: np.ndarray) -> np.ndarray:
        """``(T, 3)`` ``time, v_e, steer`` rows with the correction applied (a copy)."""
        out = np.array(odometry, dtype=float)
        out[:, 1] *= self.speed_scale
        out[:, 2] = out[:, 2] * self.steer_scale + self.steer_offset
        return out

    def apply(self, run: RecordedRun) -> RecordedRun:
        """``run`` with corrected odometry (everything else shared)."""
        from dataclasses import replace

        return replace(run, odometry=self.correct(run.odometry))


def _window_starts(odo: np.ndarray, steps: int, min_speed: float, t0: float) -> np.ndarray:
    start = int(np.searchsorted(odo[:, 0], t0))
    ks = np.arange(start, len(odo) - steps, max(steps // 2, 1))
    csum = np.concatenate([[0.0], np.cumsum(odo[:, 1])])
    mean_speed = (csum[ks + steps] - csum[ks]) / steps
    return ks[mean_speed >= min_speed]


def _dead_reckon(odo: np.ndarray, ks: np.ndarray, steps: int, theta: np.ndarray, veh):
    """Dead reckoning of every window at once from the identity: end poses ``(W, 3)`` and
    the covariance bases of ``sigma_v^2`` and ``sigma_steer^2`` ``(W, 3, 3)`` each."""
    kv, ks_, bs = theta
    pose = np.zeros((len(ks), 3))
    pv = np.zeros((len(ks), 3, 3))
    pa = np.zeros((len(ks), 3, 3))
    for j in range(steps):  # over the window's steps; the windows are the batch
        rows = ks + j
        u = np.column_stack([odo[rows, 1] * kv, odo[rows, 2] * ks_ + bs])
        dt = (odo[rows + 1, 0] - odo[rows, 0])[:, None]
        fx, fu = motion_jacobians(pose, u, 1.0, veh)
        # motion_jacobians is linear in dt away from the identity block
        fx = np.eye(3) + (fx - np.eye(3)) * dt[:, :, None]
        fu = fu * dt[:, :, None]
        pv = fx @ pv @ np.swapaxes(fx, 1, 2) + fu[:, :, :1] * fu[:, None, :, 0]
        pa = fx @ pa @ np.swapaxes(fx, 1, 2) + fu[:, :, 1:] * fu[:, None, :, 1]
        pose = motion(pose, u, dt[:, 0], veh)
    return pose, pv, pa


def calibrate_odometry(run: RecordedRun, windows: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0),
                       *, min_speed: float = 0.5,
                       reference_sigma: tuple[float, float] = (0.02, math.radians(0.5)),
                       q_prior: np.ndarray | None = None) -> OdometryCalibration:
    """Maximum likelihood of the odometry model against the reference: a speed scale, a
    steering scale and offset (the deterministic part of the odometry error: wheel
    radius, steering linkage) and the white noise ``(sigma_v, sigma_steer)`` left after
    them, on dead-reckoning windows of every length in ``windows`` [s] pooled
    (half-overlapping, mean speed >= ``min_speed`` m/s), as :func:`calibrate_motion_noise`
    scores one window length. The noise is profiled out for each correction (Nelder-Mead
    on both levels). Uses the reference only, never a filter's estimate."""
    gt = run.extras.get("gt_pose")
    if gt is None:
        raise ValueError(f"calibrate_odometry needs reference headings "
                         f"(run.extras['gt_pose']); {run.name} has positions only")
    windows = tuple(float(w) for w in windows)
    if not windows or not all(math.isfinite(w) and w > 0 for w in windows):
        raise ValueError(f"windows must be seconds > 0, got {windows!r}")
    odo, veh = run.odometry, run.vehicle
    dt_med = float(np.median(np.diff(odo[:, 0])))
    t0 = run.extras.get("start_time", float(odo[0, 0]))
    groups = []
    for window in windows:
        steps = max(int(round(window / dt_med)), 2)
        ks = _window_starts(odo, steps, min_speed, t0)
        if len(ks) < 3:
            raise ValueError(f"only {len(ks)} windows of {window} s with mean speed >= "
                             f"{min_speed} m/s: too few to calibrate")
        a = _reference_pose(gt, odo[ks, 0])
        b = _reference_pose(gt, odo[ks + steps, 0])
        groups.append((ks, steps, compose_pose(inverse_pose(a), b)))
    floor = 2.0 * np.diag([reference_sigma[0]**2] * 2 + [reference_sigma[1]**2])

    def errors(theta):
        out = []
        for ks, steps, rel in groups:
            pose, pv, pa = _dead_reckon(odo, ks, steps, theta, veh)
            e = np.column_stack([pose[:, :2] - rel[:, :2], wrap_angle(pose[:, 2] - rel[:, 2])])
            out.append((e, pv, pa))
        return out

    def nees(parts, qv, qa):
        return [np.einsum("ni,nij,nj->n", e, np.linalg.inv(qv * pv + qa * pa + floor), e)
                for e, pv, pa in parts]

    def nll_q(log_q, parts):
        qv, qa = np.exp(log_q)
        total = 0.0
        for (_e, pv, pa), n in zip(parts, nees(parts, qv, qa), strict=True):
            total += float(np.sum(np.linalg.slogdet(qv * pv + qa * pa + floor)[1] + n))
        return 0.5 * total

    prior = np.diag([0.3**2, math.radians(2.0)**2]) if q_prior is None else np.asarray(q_prior)
    best_q = {"x": np.log(np.diag(prior))}

    def profile(theta):
        parts = errors(theta)
        res = minimize(nll_q, best_q["x"], args=(parts,), method="Nelder-Mead",
                       options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 1000})
        best_q["x"] = res.x  # warm start the next profile
        return res.fun

    res = minimize(profile, np.array([1.0, 1.0, 0.0]), method="Nelder-Mead",
                   options={"xatol": 1e-5, "fatol": 1e-4, "maxiter": 600,
                            "initial_simplex": np.array([[1.0, 1.0, 0.0], [1.02, 1.0, 0.0],
                                                         [1.0, 1.02, 0.0],
                                                         [1.0, 1.0, 0.005]])})
    theta = res.x
    parts = errors(theta)
    qres = minimize(nll_q, best_q["x"], args=(parts,), method="Nelder-Mead",
                    options={"xatol": 1e-5, "fatol": 1e-7, "maxiter": 2000})
    qv, qa = np.exp(qres.x)
    raw = nees(errors(np.array([1.0, 1.0, 0.0])), prior[0, 0], prior[1, 1])
    return OdometryCalibration(
        speed_scale=float(theta[0]), steer_scale=float(theta[1]), steer_offset=float(theta[2]),
        sigma_v=float(math.sqrt(qv)), sigma_steer=float(math.sqrt(qa)), windows=windows,
        n_windows=tuple(len(g[0]) for g in groups),
        mean_nees=tuple(float(np.mean(n)) for n in nees(parts, qv, qa)),
        mean_nees_prior=tuple(float(np.mean(n)) for n in raw))
