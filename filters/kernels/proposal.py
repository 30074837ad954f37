"""FastSLAM 2.0's pose proposal as kernels: its prediction (:func:`predict_proposal`),
the known-id scan's weighting and sequential conditioning (:func:`weigh_propose`), one
observation's conditioning of given rows (:func:`condition_rows`, the ML association's
step) and the draw from the proposals (:func:`draw_poses`).

The formulas are those of :meth:`filters.fastslam.FastSLAM2._predict`,
:class:`filters.landmark_ekf.RangeBearingEKF` (with ``pose_cov``: ``T = P_v H_x^T``,
``S += H_x T``, ``G = T S^-1``, ``x += G nu``, ``P_v -= G T^T``) and
:func:`filters.pose_draw.draw_poses`, term by term.
"""

from __future__ import annotations

import math

import numpy as np

from filters.kernels._common import AVAILABLE, LOG_2PI, jit, landmark_terms, numba, use_parallel
from filters.kernels._common import wrap as _wrap
from filters.pose_draw import PIVOT_TOL


def _predict(poses, pcovs, v, w, dv0, dv1, dw0, dw1, a, b, dt, q00, q01, q11, out_poses,
             out_covs):
    """Means ``motion(x_hat, u)`` and covariances ``sym(F_x P_v F_x^T + F_u Q F_u^T)``
    of ``N`` proposals for one control with speed ``v`` [m/s], turn rate ``w`` [rad/s]
    and their derivatives ``(dv0, dv1), (dw0, dw1)`` w.r.t. the control (laser offsets
    ``a``, ``b`` [m]; a unicycle is ``a = b = 0``)."""
    for i in numba.prange(poses.shape[0]):
        phi = poses[i, 2]
        c, s = math.cos(phi), math.sin(phi)
        out_poses[i, 0] = poses[i, 0] + dt * (v * c - w * (a * s + b * c))
        out_poses[i, 1] = poses[i, 1] + dt * (v * s + w * (a * c - b * s))
        out_poses[i, 2] = _wrap(phi + dt * w)
        f02 = dt * (-v * s - w * (a * c - b * s))
        f12 = dt * (v * c - w * (a * s + b * c))
        # F_u's columns (3,) for the two controls
        u00 = dt * (dv0 * c - dw0 * (a * s + b * c))
        u10 = dt * (dv0 * s + dw0 * (a * c - b * s))
        u20 = dt * dw0
        u01 = dt * (dv1 * c - dw1 * (a * s + b * c))
        u11 = dt * (dv1 * s + dw1 * (a * c - b * s))
        u21 = dt * dw1
        p = pcovs[i]
        # F_x P_v: rows 0, 1 gain f02, f12 times row 2
        m00 = p[0, 0] + f02 * p[2, 0]
        m01 = p[0, 1] + f02 * p[2, 1]
        m02 = p[0, 2] + f02 * p[2, 2]
        m10 = p[1, 0] + f12 * p[2, 0]
        m11 = p[1, 1] + f12 * p[2, 1]
        m12 = p[1, 2] + f12 * p[2, 2]
        m20, m21, m22 = p[2, 0], p[2, 1], p[2, 2]
        # (F_x P_v) F_x^T: columns 0, 1 gain f02, f12 times column 2
        n00 = m00 + m02 * f02
        n01 = m01 + m02 * f12
        n10 = m10 + m12 * f02
        n11 = m11 + m12 * f12
        n20 = m20 + m22 * f02
        n21 = m21 + m22 * f12
        n02, n12, n22 = m02, m12, m22
        # F_u Q: (3, 2)
        k00 = u00 * q00 + u01 * q01
        k01 = u00 * q01 + u01 * q11
        k10 = u10 * q00 + u11 * q01
        k11 = u10 * q01 + u11 * q11
        k20 = u20 * q00 + u21 * q01
        k21 = u20 * q01 + u21 * q11
        o = out_covs[i]
        o[0, 0] = n00 + (k00 * u00 + k01 * u01)
        o[1, 1] = n11 + (k10 * u10 + k11 * u11)
        o[2, 2] = n22 + (k20 * u20 + k21 * u21)
        o[0, 1] = o[1, 0] = 0.5 * ((n01 + (k00 * u10 + k01 * u11))
                                   + (n10 + (k10 * u00 + k11 * u01)))
        o[0, 2] = o[2, 0] = 0.5 * ((n02 + (k00 * u20 + k01 * u21))
                                   + (n20 + (k20 * u00 + k21 * u01)))
        o[1, 2] = o[2, 1] = 0.5 * ((n12 + (k10 * u20 + k11 * u21))
                                   + (n21 + (k20 * u10 + k21 * u11)))


def _condition(i, mx, my, la, lb, lc, z0, z1, poses, pcovs, r00, r01, r11):
    """Particle ``i``'s proposal ``N(poses[i], pcovs[i])`` conditioned on ``(z0, z1)`` of
    the landmark ``N((mx, my), [[la, lb], [lb, lc]])``, in place; returns the
    innovation ``(nu0, nu1)``, ``S`` ``(s00, s01, s11)`` (pose term included) and its
    determinant."""
    px, py, ph = poses[i, 0], poses[i, 1], poses[i, 2]
    nu0, nu1, h00, h01, h10, h11, _, _, _, _, s00, s01, s11 = landmark_terms(
        mx - px, my - py, z0, z1, ph, la, lb, lc, r00, r01, r11)
    p = pcovs[i]
    t00 = -(p[0, 0] * h00 + p[0, 1] * h01)
    t01 = -(p[1, 0] * h00 + p[1, 1] * h01)
    t02 = -(p[2, 0] * h00 + p[2, 1] * h01)
    t10 = -(p[0, 0] * h10 + p[0, 1] * h11 + p[0, 2])
    t11 = -(p[1, 0] * h10 + p[1, 1] * h11 + p[1, 2])
    t12 = -(p[2, 0] * h10 + p[2, 1] * h11 + p[2, 2])
    s00 = s00 - (h00 * t00 + h01 * t01)
    s01 = s01 - (h00 * t10 + h01 * t11)
    s11 = s11 - (h10 * t10 + h11 * t11 + t12)
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    g00 = t00 * i00 + t10 * i01
    g01 = t01 * i00 + t11 * i01
    g02 = t02 * i00 + t12 * i01
    g10 = t00 * i01 + t10 * i11
    g11 = t01 * i01 + t11 * i11
    g12 = t02 * i01 + t12 * i11
    poses[i, 0] = px + g00 * nu0 + g10 * nu1
    poses[i, 1] = py + g01 * nu0 + g11 * nu1
    poses[i, 2] = _wrap(ph + g02 * nu0 + g12 * nu1)
    # P_v - G T^T, then its symmetric part
    q00 = p[0, 0] - (g00 * t00 + g10 * t10)
    q01 = p[0, 1] - (g00 * t01 + g10 * t11)
    q02 = p[0, 2] - (g00 * t02 + g10 * t12)
    q10 = p[1, 0] - (g01 * t00 + g11 * t10)
    q11 = p[1, 1] - (g01 * t01 + g11 * t11)
    q12 = p[1, 2] - (g01 * t02 + g11 * t12)
    q20 = p[2, 0] - (g02 * t00 + g12 * t10)
    q21 = p[2, 1] - (g02 * t01 + g12 * t11)
    q22 = p[2, 2] - (g02 * t02 + g12 * t12)
    p[0, 0], p[1, 1], p[2, 2] = 0.5 * (q00 + q00), 0.5 * (q11 + q11), 0.5 * (q22 + q22)
    p[0, 1] = p[1, 0] = 0.5 * (q01 + q10)
    p[0, 2] = p[2, 0] = 0.5 * (q02 + q20)
    p[1, 2] = p[2, 1] = 0.5 * (q12 + q21)
    return nu0, nu1, s00, s01, s11, det


def _weigh_propose(z, slots, is_new, means, covs, poses, pcovs, r00, r01, r11, log_p0,
                   add, innov):
    """FastSLAM 2.0's known-id scan (store slot-major): per particle, observation
    ``z[k]`` of slot ``slots[k]`` adds ``log N(nu; 0, S)`` to ``add[i]`` (``S`` with the
    proposal's pose term; ``log_p0`` where ``is_new[k, i]``), writes ``(nu_0, nu_1,
    S_00, S_01, S_11)`` to ``innov[:, k, i]`` and conditions the proposal the next
    observation sees."""
    kk = slots.shape[0]
    for i in numba.prange(poses.shape[0]):
        total = 0.0
        for k in range(kk):
            if is_new[k, i]:
                total += log_p0
                continue
            s = slots[k]
            nu0, nu1, s00, s01, s11, det = _condition(
                i, means[s, i, 0], means[s, i, 1], covs[s, i, 0, 0], covs[s, i, 0, 1],
                covs[s, i, 1, 1], z[k, 0], z[k, 1], poses, pcovs, r00, r01, r11)
            m2 = (s11 * nu0 * nu0 - 2.0 * s01 * nu0 * nu1 + s00 * nu1 * nu1) / det
            total += -0.5 * (m2 + math.log(det)) - LOG_2PI
            innov[0, k, i], innov[1, k, i] = nu0, nu1
            innov[2, k, i], innov[3, k, i], innov[4, k, i] = s00, s01, s11
        add[i] = total


def _condition_rows(z0, z1, rows, slots, means, covs, poses, pcovs, r00, r01, r11):
    """The proposals of particles ``rows`` conditioned on ``(z0, z1)`` of their slot
    ``slots[row]`` (store block particle-major: ``means (N, C, 2)``)."""
    for j in numba.prange(rows.shape[0]):
        i = rows[j]
        s = slots[i]
        _condition(i, means[i, s, 0], means[i, s, 1], covs[i, s, 0, 0], covs[i, s, 0, 1],
                   covs[i, s, 1, 1], z0, z1, poses, pcovs, r00, r01, r11)


def _root(d, diag):
    return math.sqrt(d) if d > PIVOT_TOL * diag and d > 0.0 else 0.0


def _draw(poses, pcovs, eps):
    """:func:`filters.pose_draw.draw_poses` in place; the covariances become zero."""
    for i in numba.prange(poses.shape[0]):
        p = pcovs[i]
        l00 = _root(p[0, 0], p[0, 0])
        l10 = p[1, 0] / l00 if l00 > 0.0 else 0.0
        l20 = p[2, 0] / l00 if l00 > 0.0 else 0.0
        l11 = _root(p[1, 1] - l10 * l10, p[1, 1])
        l21 = (p[2, 1] - l20 * l10) / l11 if l11 > 0.0 else 0.0
        l22 = _root(p[2, 2] - l20 * l20 - l21 * l21, p[2, 2])
        e0, e1, e2 = eps[i, 0], eps[i, 1], eps[i, 2]
        poses[i, 0] = poses[i, 0] + l00 * e0
        poses[i, 1] = poses[i, 1] + (l10 * e0 + l11 * e1)
        poses[i, 2] = _wrap(poses[i, 2] + (l20 * e0 + l21 * e1 + l22 * e2))
        for r in range(3):
            for c in range(3):
                p[r, c] = 0.0


if AVAILABLE:
    _root = numba.njit(cache=True, inline="always")(_root)
    _condition = numba.njit(cache=True, inline="always")(_condition)
    predict_serial, predict_parallel = (jit(_predict, parallel=False),
                                        jit(_predict, parallel=True))
    weigh_propose_serial, weigh_propose_parallel = (jit(_weigh_propose, parallel=False),
                                                    jit(_weigh_propose, parallel=True))
    condition_rows_kernel = jit(_condition_rows, parallel=False)
    draw_serial, draw_parallel = jit(_draw, parallel=False), jit(_draw, parallel=True)


def control_rates(u: np.ndarray, vehicle) -> tuple[float, ...]:
    """For one control ``u = (v_e, alpha)``: the speed ``v`` and turn rate ``w`` of
    :func:`uhs_gym.models.vehicle.motion`, their derivatives w.r.t. ``(v_e, alpha)``
    (those of :func:`~uhs_gym.models.vehicle.motion_jacobians`) and the laser offsets:
    ``(v, w, dv_dve, dv_da, dw_dve, dw_da, a, b)``."""
    v_e, alpha = float(u[0]), float(u[1])
    if vehicle.model == "unicycle":
        return v_e, alpha, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0
    big_l, h_over_l = vehicle.wheelbase, vehicle.encoder_offset / vehicle.wheelbase
    inside = abs(alpha) <= vehicle.model_steer_limit
    tan_a = math.tan(min(max(alpha, -vehicle.model_steer_limit), vehicle.model_steer_limit))
    sec2 = 1.0 + tan_a * tan_a
    d = 1.0 - tan_a * h_over_l
    v = v_e / d
    return (v, v * tan_a / big_l, 1.0 / d, v_e * sec2 * h_over_l / (d * d) if inside else 0.0,
            tan_a / (big_l * d), v_e * sec2 / (big_l * d * d) if inside else 0.0,
            float(vehicle.laser_forward), float(vehicle.laser_lateral))


def predict_proposal(poses: np.ndarray, pose_covs: np.ndarray, u: np.ndarray, dt: float,
                     vehicle, motion_cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_predict`: the proposals' means ``(N, 3)`` and covariances ``(N, 3, 3)``
    after one step of the control ``u (2,)`` with noise covariance ``motion_cov``."""
    out_p, out_c = np.empty_like(poses), np.empty_like(pose_covs)
    fn = predict_parallel if use_parallel(poses.shape[0]) else predict_serial
    fn(poses, pose_covs, *control_rates(u, vehicle), float(dt), float(motion_cov[0, 0]),
       float(motion_cov[0, 1]), float(motion_cov[1, 1]), out_p, out_c)
    return out_p, out_c


def weigh_propose(z, slots, is_new, data, poses, pose_covs, sensor_cov, log_p0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_weigh_propose` on a slot-major store's block ``data``, the proposals
    ``poses``, ``pose_covs`` conditioned in place: ``(add (N,), innov (5, K, N))``
    (``innov`` undefined where ``is_new``)."""
    n = poses.shape[0]
    add, innov = np.empty(n), np.empty((5, len(slots), n))
    fn = weigh_propose_parallel if use_parallel(n) else weigh_propose_serial
    fn(np.ascontiguousarray(z, dtype=np.float64), np.ascontiguousarray(slots, dtype=np.int64),
       np.ascontiguousarray(is_new), data.means, data.covs, poses, pose_covs,
       float(sensor_cov[0, 0]), float(sensor_cov[0, 1]), float(sensor_cov[1, 1]),
       float(log_p0), add, innov)
    return add, innov


def condition_rows(zi, rows, slots, means, covs, poses, pose_covs, sensor_cov) -> None:
    """:func:`_condition_rows`: the proposals of ``rows`` conditioned in place."""
    condition_rows_kernel(float(zi[0]), float(zi[1]), np.ascontiguousarray(rows, np.int64),
                          np.ascontiguousarray(slots, np.int64), means, covs, poses,
                          pose_covs, float(sensor_cov[0, 0]), float(sensor_cov[0, 1]),
                          float(sensor_cov[1, 1]))


def draw_poses(poses: np.ndarray, pose_covs: np.ndarray, eps: np.ndarray) -> None:
    """:func:`_draw`: ``poses`` become draws of ``N(poses, pose_covs)`` from ``eps``
    (in place), ``pose_covs`` zero."""
    fn = draw_parallel if use_parallel(poses.shape[0]) else draw_serial
    fn(poses, pose_covs, np.ascontiguousarray(eps, dtype=np.float64))
