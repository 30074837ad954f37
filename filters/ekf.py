"""EKF-SLAM with the car-like model (thesis Appendix A, §4.4): O(M) predict, O(M^2) update."""

from __future__ import annotations

import numpy as np

from filters.gaussian import GaussianSLAM, block_diag_repeat, unique_slots
from uhs_gym.geometry import wrap_angle
from uhs_gym.models.sensor import (
    inverse_observe,
    inverse_observe_jacobians,
    observe_with_jacobians,
)
from uhs_gym.models.vehicle import motion_with_jacobians_scalar


def _stack_h(hv: np.ndarray, hm: np.ndarray, inv: np.ndarray, n_unique: int) -> np.ndarray:
    """Observation matrix ``(2k, 3 + 2u)`` over (pose, the u observed landmarks)."""
    k = hv.shape[0]
    h = np.zeros((2 * k, 3 + 2 * n_unique))
    rows = np.arange(k)
    h3 = h.reshape(k, 2, 3 + 2 * n_unique)
    h3[:, :, :3] = hv
    for c in range(2):
        h3[rows, :, 3 + 2 * inv + c] = hm[:, :, c]
    return h


class EKFSLAM(GaussianSLAM):
    """Extended Kalman filter SLAM.

    Prediction touches only the pose block and the pose–map cross block (O(M)); a scan's
    associated observations are fused in one batch update whose covariance step is the
    O(M^2) ``P -= W W^T`` (see :meth:`GaussianSLAM._apply_gain`); new landmarks come from
    ``h^-1`` with its Jacobians. Options as :class:`~filters.gaussian.GaussianSLAM`.

    Example:
        >>> import numpy as np
        >>> from filters import EKFSLAM
        >>> f = EKFSLAM()
        >>> f.reset(np.zeros(3))
        >>> f.predict([2.0, 0.1], 0.025)
        >>> f.update(np.array([[10.0, 0.3]]), ids=[7])
        >>> f.belief().landmark_ids.tolist()
        [7]
    """

    def _predict(self, u: np.ndarray, dt: float) -> None:
        n = self.n
        x = self._x
        new, fx, fu = motion_with_jacobians_scalar(x[0], x[1], x[2], u[0], u[1], dt,
                                                   self.vehicle)
        P = self._P
        pvv = fx @ P[:3, :3] @ fx.T + fu @ self.motion_noise_cov @ fu.T
        if n > 3:
            pvm = fx @ P[:3, 3:n]
            P[:3, 3:n] = pvm
            P[3:n, :3] = pvm.T
        P[:3, :3] = 0.5 * (pvv + pvv.T)
        x[0], x[1], x[2] = new

    def _correct(self, z: np.ndarray, slots: np.ndarray) -> None:
        uniq, inv = unique_slots(slots)
        cols = self._cols(uniq)
        x = self.x
        lm = x[3:].reshape(-1, 2)[slots]
        zhat, hv, hm = observe_with_jacobians(x[:3], lm)
        h = _stack_h(hv, hm, inv, uniq.size)
        p_xs = self.P[:, cols]
        p_xz = p_xs @ h.T
        s = h @ p_xz[cols] + block_diag_repeat(self.sensor_noise_cov, len(z))
        nu = z - zhat
        nu[:, 1] = wrap_angle(nu[:, 1])
        self._apply_gain(nu.ravel(), s, p_xz)

    def _initialise(self, z: np.ndarray, ids: np.ndarray) -> None:
        xv = self.x[:3]
        means = inverse_observe(xv, z)
        gx, gz = inverse_observe_jacobians(xv, z)
        g = gx.reshape(-1, 3)
        P = self.P
        p_cross = g @ P[:3, :]
        p_new = p_cross[:, :3] @ g.T
        for i in range(len(z)):
            b = slice(2 * i, 2 * i + 2)
            p_new[b, b] += gz[i] @ self.sensor_noise_cov @ gz[i].T
        self._append(means, p_new, p_cross, ids)
