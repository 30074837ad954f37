"""UKF-SLAM in O(M^2) per step (DESIGN §10, thesis §3.3.3, §4.5, Appendix D).

Sigma points are never drawn over the whole state. Prediction propagates them over
``(x_v, w_u)`` only; update over ``(x_v, observed landmarks)`` only; a new landmark over
``(x_v, z)``. The rest of the map follows through the cross-covariances by statistical
linear regression: with ``F = P_v'v P_vv^-1`` the map cross block becomes ``F P_vm``,
and an update's full-state cross-covariance is ``P_xz = P_xs P_ss^-1 P_sz``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from filters.gaussian import GaussianSLAM, block_diag_repeat, unique_slots
from filters.sigma_points import SigmaRule, make_rule
from uhs_gym.models.sensor import inverse_observe, observe
from uhs_gym.models.vehicle import motion


def regress(p_xs: np.ndarray, p_ss: np.ndarray, p_sy: np.ndarray) -> np.ndarray:
    """``P_xs P_ss^-1 P_sy`` — the cross-covariance of ``x`` with ``y`` implied by linear
    regression on ``s``. Pseudo-inverse when ``P_ss`` is singular (e.g. a zero pose
    covariance at the start), which is exact because ``P_sy`` lies in its range."""
    try:
        return p_xs @ cho_solve(cho_factor(p_ss, lower=True, check_finite=False), p_sy,
                                check_finite=False)
    except np.linalg.LinAlgError:
        return p_xs @ (np.linalg.pinv(p_ss, rcond=1e-12, hermitian=True) @ p_sy)


class UKFSLAM(GaussianSLAM):
    """Unscented Kalman filter SLAM with O(M^2) cost per step.

    Options: ``sigma_points="merwe"`` (scaled, with ``alpha``, ``beta``, ``kappa``) or
    ``"cdkf"`` (central difference / Stirling, ``h = sqrt(3)``); ``sigma_options`` is
    passed to the rule. Association options as :class:`~filters.gaussian.GaussianSLAM`
    (association gating uses the linearised innovation covariance).

    Example:
        >>> import numpy as np
        >>> from filters import UKFSLAM
        >>> f = UKFSLAM(sigma_points="cdkf")
        >>> f.reset(np.zeros(3))
        >>> f.update(np.array([[10.0, 0.3]]), ids=[0])
        >>> f.belief().landmark_means.shape
        (1, 2)
    """

    def __init__(self, vehicle=None, motion_noise_cov=None, sensor_noise_cov=None, *,
                 sigma_points: str = "merwe", sigma_options: dict | None = None,
                 **options) -> None:
        super().__init__(vehicle, motion_noise_cov, sensor_noise_cov, **options)
        # the smallest transform: prediction over (pose, control noise), 5 dimensions
        self.rule: SigmaRule = make_rule(sigma_points, sigma_options, min_dim=5)
        self.sigma_points = sigma_points

    def _predict(self, u: np.ndarray, dt: float) -> None:
        n = self.n
        P = self._P
        xv = self._x[:3].copy()
        pvv = P[:3, :3].copy()
        mean = np.concatenate([xv, np.zeros(2)])
        cov = np.zeros((5, 5))
        cov[:3, :3] = pvv
        cov[3:, 3:] = self.motion_noise_cov
        veh = self.vehicle

        def f(pts):
            return motion(pts[:, :3], u + pts[:, 3:], dt, veh)

        xv_new, pvv_new, p_av = self.rule.transform(mean, cov, f, in_angles=(2,),
                                                    out_angles=(2,))
        if n > 3:
            # F = P_v'v P_vv^-1, so P_v'm = F P_vm = (P_vv^-1 P_vv')^T P_vm
            pvm = regress(p_av[:3].T, pvv, P[:3, 3:n])
            P[:3, 3:n] = pvm
            P[3:n, :3] = pvm.T
        P[:3, :3] = pvv_new
        self._x[:3] = xv_new

    def _correct(self, z: np.ndarray, slots: np.ndarray) -> None:
        uniq, inv = unique_slots(slots)
        cols = self._cols(uniq)
        P = self.P
        p_ss = P[np.ix_(cols, cols)]
        s_mean = self.x[cols]
        k = len(z)
        lm_cols = 3 + 2 * inv[:, None] + np.arange(2)  # (k, 2) columns of s per observation

        def h(pts):
            return observe(pts[:, None, :3], pts[:, lm_cols]).reshape(len(pts), 2 * k)

        zhat, p_zz, p_sz = self.rule.transform(s_mean, p_ss, h, in_angles=(2,),
                                               out_angles=tuple(range(1, 2 * k, 2)))
        s = p_zz + block_diag_repeat(self.sensor_noise_cov, k)
        p_xz = regress(P[:, cols], p_ss, p_sz)
        nu = (z.ravel() - zhat).reshape(k, 2)
        nu[:, 1] = (nu[:, 1] + np.pi) % (2 * np.pi) - np.pi
        self._apply_gain(nu.ravel(), s, p_xz)

    def _initialise(self, z: np.ndarray, ids: np.ndarray) -> None:
        """New landmarks in one batched step: each by its own unscented transform of
        ``h^-1`` over ``(x_v, z_i)`` — 11 sigma points shared by all, whatever their
        number — and the cross terms (with the map and between new landmarks, which are
        correlated only through the pose) by statistical linear regression on ``x_v``."""
        k = len(z)
        P = self.P
        pvv = P[:3, :3]
        cov = np.zeros((5, 5))
        cov[:3, :3] = pvv
        cov[3:, 3:] = self.sensor_noise_cov
        pts, a = self.rule.points(np.concatenate([self.x[:3], np.zeros(2)]), cov)
        zs = pts[:, None, 3:] + z[None]  # (11, k, 2): the points of each (x_v, z_i)
        y = inverse_observe(pts[:, None, :3], zs)
        means, p_ll, p_xl = self.rule.batch_moments(pts, a, y)
        p_vl = np.swapaxes(p_xl[:, :3, :], 0, 1).reshape(3, 2 * k)  # P_v,l (3, 2k)
        p_cross = regress(P[:, :3], pvv, p_vl).T  # (2k, n)
        p_new = regress(p_vl.T, pvv, p_vl)        # between new landmarks, through x_v
        idx = np.arange(k)
        blocks = p_new.reshape(k, 2, k, 2)
        blocks[idx, :, idx, :] = p_ll             # each landmark's own transform
        self._append(means, blocks.reshape(2 * k, 2 * k), p_cross, ids)
