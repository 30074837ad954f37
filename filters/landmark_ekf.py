"""Closed-form EKF algebra of a 2-D landmark observed in range and bearing.

The particle filters run one small EKF per particle and landmark (thesis Appendix B):
innovation ``nu = z - h(x, m)``, its covariance ``S = H_m Sigma H_m^T + R`` (plus
``H_x P_v H_x^T`` for FastSLAM 2.0's proposal), the log-likelihood ``log N(nu; 0, S)``
and the landmark posterior ``mu + K nu``, ``Sigma - K S K^T`` with
``K = Sigma H_m^T S^-1``. Written out over the components of the 2x2 matrices, so a
batch of any leading shape (particles, observations x particles, particles x landmarks)
costs a few dozen element-wise array operations instead of batched matrix products,
which numpy runs slowly on 2x2 blocks. The formulas are those of
:func:`uhs_gym.models.sensor.observe_with_jacobians` (tested against it and against
finite differences in ``tests/filters/test_landmark_ekf.py``).
"""

from __future__ import annotations

import math

import numpy as np

from uhs_gym.geometry import wrap_angle

LOG_2PI = math.log(2.0 * math.pi)


class RangeBearingEKF:
    """One EKF step for landmarks ``N(mu, sig)`` seen from ``poses`` as ``z``.

    Args (broadcast together over leading dimensions ``...``):
        poses: ``(..., 3)`` [m, m, rad].
        mu: landmark means ``(..., 2)`` [m].
        sig: landmark covariances ``(..., 2, 2)`` [m^2].
        z: observations ``(..., 2)`` (range [m], bearing [rad]).
        sensor_cov: ``R (2, 2)``.
        pose_cov: optional pose covariances ``P_v (..., 3, 3)``, added to ``S`` as
            ``H_x P_v H_x^T`` (FastSLAM 2.0's proposal density).
    """

    def __init__(self, poses: np.ndarray, mu: np.ndarray, sig: np.ndarray, z: np.ndarray,
                 sensor_cov: np.ndarray, pose_cov: np.ndarray | None = None) -> None:
        dx = mu[..., 0] - poses[..., 0]
        dy = mu[..., 1] - poses[..., 1]
        q = dx * dx + dy * dy
        r = np.sqrt(q)
        self.nu0 = z[..., 0] - r
        self.nu1 = wrap_angle(z[..., 1] - np.arctan2(dy, dx) + poses[..., 2])
        # H_m = [[h00, h01], [h10, h11]]; H_x = [-H_m | (0, -1)^T]
        self.h00, self.h01 = dx / r, dy / r
        self.h10, self.h11 = -dy / q, dx / q
        a, b, c = sig[..., 0, 0], sig[..., 0, 1], sig[..., 1, 1]
        # P = Sigma H_m^T
        self.p00 = a * self.h00 + b * self.h01
        self.p01 = a * self.h10 + b * self.h11
        self.p10 = b * self.h00 + c * self.h01
        self.p11 = b * self.h10 + c * self.h11
        self.s00 = self.h00 * self.p00 + self.h01 * self.p10 + sensor_cov[0, 0]
        self.s01 = self.h00 * self.p01 + self.h01 * self.p11 + sensor_cov[0, 1]
        self.s11 = self.h10 * self.p01 + self.h11 * self.p11 + sensor_cov[1, 1]
        self.pose_cov = pose_cov
        if pose_cov is not None:
            # T = P_v H_x^T, columns t0, t1 (..., 3); S += H_x T
            pc0, pc1, pc2 = pose_cov[..., :, 0], pose_cov[..., :, 1], pose_cov[..., :, 2]
            self.t0 = -(pc0 * self.h00[..., None] + pc1 * self.h01[..., None])
            self.t1 = -(pc0 * self.h10[..., None] + pc1 * self.h11[..., None] + pc2)
            self.s00 = self.s00 - (self.h00 * self.t0[..., 0] + self.h01 * self.t0[..., 1])
            self.s01 = self.s01 - (self.h00 * self.t1[..., 0] + self.h01 * self.t1[..., 1])
            self.s11 = self.s11 - (self.h10 * self.t1[..., 0] + self.h11 * self.t1[..., 1]
                                   + self.t1[..., 2])
        self.det = self.s00 * self.s11 - self.s01 * self.s01
        self._mu, self._sig = mu, sig

    @property
    def nu(self) -> np.ndarray:
        """Innovations ``(..., 2)``, the bearing wrapped."""
        return np.stack([self.nu0, self.nu1], axis=-1)

    def s(self) -> np.ndarray:
        """Innovation covariances ``S (..., 2, 2)``."""
        out = np.empty(self.s00.shape + (2, 2))
        out[..., 0, 0] = self.s00
        out[..., 0, 1] = out[..., 1, 0] = self.s01
        out[..., 1, 1] = self.s11
        return out

    def hx(self) -> np.ndarray:
        """Jacobians ``H_x (..., 2, 3)`` of the observation w.r.t. the pose."""
        out = np.zeros(np.shape(self.h00) + (2, 3))
        out[..., 0, 0], out[..., 0, 1] = -self.h00, -self.h01
        out[..., 1, 0], out[..., 1, 1] = -self.h10, -self.h11
        out[..., 1, 2] = -1.0
        return out

    def mahalanobis2(self) -> np.ndarray:
        """``nu^T S^-1 nu`` ``(...)``."""
        n0, n1 = self.nu0, self.nu1
        return (self.s11 * n0 * n0 - 2.0 * self.s01 * n0 * n1 + self.s00 * n1 * n1) / self.det

    def loglik(self) -> np.ndarray:
        """``log N(nu; 0, S)`` ``(...)``."""
        return -0.5 * (self.mahalanobis2() + np.log(self.det)) - LOG_2PI

    def posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """Updated landmark means ``(..., 2)`` and covariances ``(..., 2, 2)``
        (``Sigma - K P^T`` with ``P = Sigma H_m^T``: symmetric by construction). Only
        meaningful without ``pose_cov``."""
        i00, i01, i11 = self.s11 / self.det, -self.s01 / self.det, self.s00 / self.det
        k00 = self.p00 * i00 + self.p01 * i01
        k01 = self.p00 * i01 + self.p01 * i11
        k10 = self.p10 * i00 + self.p11 * i01
        k11 = self.p10 * i01 + self.p11 * i11
        mu = np.empty(np.shape(k00) + (2,))
        mu[..., 0] = self._mu[..., 0] + k00 * self.nu0 + k01 * self.nu1
        mu[..., 1] = self._mu[..., 1] + k10 * self.nu0 + k11 * self.nu1
        sig = np.empty(np.shape(k00) + (2, 2))
        sig[..., 0, 0] = self._sig[..., 0, 0] - (k00 * self.p00 + k01 * self.p01)
        sig[..., 0, 1] = sig[..., 1, 0] = self._sig[..., 0, 1] - (k00 * self.p10
                                                                  + k01 * self.p11)
        sig[..., 1, 1] = self._sig[..., 1, 1] - (k10 * self.p10 + k11 * self.p11)
        return mu, sig

    def condition_pose(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pose Gaussian ``N(poses, pose_cov)`` conditioned on ``z`` (Kalman form,
        no ``P_v^-1``, so a singular ``P_v`` is fine): ``x + G nu`` (heading wrapped) and
        ``P_v - G T^T`` with ``T = P_v H_x^T``, ``G = T S^-1`` — FastSLAM 2.0's proposal.
        Needs ``pose_cov``."""
        if self.pose_cov is None:
            raise ValueError("condition_pose needs the pose_cov given to RangeBearingEKF")
        i00 = (self.s11 / self.det)[..., None]
        i01 = (-self.s01 / self.det)[..., None]
        i11 = (self.s00 / self.det)[..., None]
        g0 = self.t0 * i00 + self.t1 * i01  # (..., 3): the gain's columns
        g1 = self.t0 * i01 + self.t1 * i11
        x = poses + g0 * self.nu0[..., None] + g1 * self.nu1[..., None]
        x[..., 2] = wrap_angle(x[..., 2])
        p = self.pose_cov - (g0[..., :, None] * self.t0[..., None, :]
                             + g1[..., :, None] * self.t1[..., None, :])
        return x, 0.5 * (p + np.swapaxes(p, -1, -2))
