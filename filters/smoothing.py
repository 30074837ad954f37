"""``ISAM2SLAM``: an incremental smoothing reference built on GTSAM (optional).

A pose graph behind the filter interface: one pose node per scan, the car-like odometry
between scans as a ``BetweenFactorPose2`` (the relative motion integrated with the
model, its covariance propagated with the model's Jacobians and expressed in the
relative pose's own frame, as GTSAM's between-error is), bearing-range factors for the
detections, and incremental iSAM2 updates. The belief is the latest pose node (with its
marginal covariance) composed with the odometry since, and every landmark with its
marginal covariance. It needs the ``gtsam`` package (extra ``gtsam``); importing this
module without it raises ``ImportError`` with the install command.
"""

from __future__ import annotations

import numpy as np

try:
    import gtsam
    from gtsam.symbol_shorthand import L, X
except ImportError as exc:  # pragma: no cover - depends on the optional package
    raise ImportError("filters.smoothing needs GTSAM: pip install -c constraints.txt "
                      "-e '.[gtsam]'") from exc

from filters.base import Belief, SLAMFilter
from uhs_gym.geometry import compose_pose, compose_pose_jacobians, wrap_angle
from uhs_gym.models.sensor import inverse_observe
from uhs_gym.models.vehicle import motion, motion_jacobians


class ISAM2SLAM(SLAMFilter):
    """Incremental smoothing and mapping (iSAM2) with the car-like odometry.

    Options:
        relinearize_threshold, relinearize_skip: iSAM2's relinearisation settings.
        prior_sigma: floor of the start-pose prior's standard deviations (m, m, rad),
            since a zero covariance cannot be a GTSAM noise model.

    Known association only (the smoother is the accuracy yardstick, not an association
    study).
    """

    supported_associations = ("known",)

    def __init__(self, vehicle=None, motion_noise_cov=None, sensor_noise_cov=None, *,
                 association: str = "known", relinearize_threshold: float = 0.01,
                 relinearize_skip: int = 1, prior_sigma=(1e-4, 1e-4, 1e-5)) -> None:
        super().__init__(vehicle, motion_noise_cov, sensor_noise_cov, association)
        if not relinearize_threshold > 0 or int(relinearize_skip) < 1:
            raise ValueError("relinearize_threshold must be > 0 and relinearize_skip >= 1, "
                             f"got {relinearize_threshold!r}, {relinearize_skip!r}")
        self.relinearize_threshold = float(relinearize_threshold)
        self.relinearize_skip = int(relinearize_skip)
        self.prior_sigma = np.asarray(prior_sigma, dtype=float)
        self._r_noise = gtsam.noiseModel.Gaussian.Covariance(
            np.diag([self.sensor_noise_cov[1, 1], self.sensor_noise_cov[0, 0]]))

    def _reset(self, pose0: np.ndarray, cov0: np.ndarray) -> None:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.relinearize_threshold)
        params.relinearizeSkip = self.relinearize_skip
        self.isam = gtsam.ISAM2(params)
        cov = cov0 + np.diag(self.prior_sigma**2)
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(*pose0),
                                         gtsam.noiseModel.Gaussian.Covariance(cov)))
        values.insert(X(0), gtsam.Pose2(*pose0))
        self.isam.update(graph, values)
        self.k = 0
        self.node_pose = pose0.copy()
        self.node_cov = cov
        self.delta = np.zeros(3)          # odometry since the last node, in its frame
        self.delta_cov = np.zeros((3, 3))
        self._ids: list[int] = []
        self._lm_means = np.empty((0, 2))
        self._lm_covs = np.empty((0, 2, 2))

    def _predict(self, u: np.ndarray, dt: float) -> None:
        fx, fu = motion_jacobians(self.delta, u, dt, self.vehicle)
        self.delta_cov = fx @ self.delta_cov @ fx.T + fu @ self.motion_noise_cov @ fu.T
        self.delta = motion(self.delta, u, dt, self.vehicle)

    def _update(self, z: np.ndarray, ids: np.ndarray | None) -> None:
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        k = self.k + 1
        guess = compose_pose(self.node_pose, self.delta)
        # GTSAM's between error lives in the frame of the relative pose: rotate into it
        c, s = np.cos(self.delta[2]), np.sin(self.delta[2])
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        odo_cov = rot @ self.delta_cov @ rot.T + 1e-10 * np.eye(3)
        graph.add(gtsam.BetweenFactorPose2(X(k - 1), X(k), gtsam.Pose2(*self.delta),
                                           gtsam.noiseModel.Gaussian.Covariance(odo_cov)))
        values.insert(X(k), gtsam.Pose2(*guess))
        known = set(self._ids)
        used = 0
        for (rng, brg), lid in zip(z, ids.tolist(), strict=True):
            if lid < 0:
                self.counters["rejected"] += 1
                continue
            graph.add(gtsam.BearingRangeFactor2D(X(k), L(lid), gtsam.Rot2(brg), rng,
                                                 self._r_noise))
            used += 1
            if lid not in known:
                values.insert(L(lid), gtsam.Point2(*inverse_observe(guess, np.array([rng, brg]))))
                known.add(lid)
                self._ids.append(lid)
                self.counters["new_landmarks"] += 1
            else:
                self.counters["associated"] += 1
        self.isam.update(graph, values)
        est = self.isam.calculateEstimate()
        p = est.atPose2(X(k))
        self.node_pose = np.array([p.x(), p.y(), wrap_angle(p.theta())])
        self.node_cov = self.isam.marginalCovariance(X(k))
        self.k = k
        self.delta = np.zeros(3)
        self.delta_cov = np.zeros((3, 3))
        # landmark estimates and marginals (refreshed on every update)
        self._lm_means = np.array([est.atPoint2(L(i)) for i in self._ids]).reshape(-1, 2)
        self._lm_covs = np.array([self.isam.marginalCovariance(L(i))
                                  for i in self._ids]).reshape(-1, 2, 2)
        self.last_association = np.asarray(ids, dtype=np.int64)

    def _belief(self) -> Belief:
        # GTSAM's Pose2 marginal is in the body frame of the node: rotate to the world
        c, s = np.cos(self.node_pose[2]), np.sin(self.node_pose[2])
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        node_cov = rot @ self.node_cov @ rot.T
        ja, jb = compose_pose_jacobians(self.node_pose, self.delta)
        cov = ja @ node_cov @ ja.T + jb @ self.delta_cov @ jb.T
        return Belief(pose_mean=compose_pose(self.node_pose, self.delta),
                      pose_cov=0.5 * (cov + cov.T),
                      landmark_ids=np.array(self._ids, dtype=np.int64),
                      landmark_means=self._lm_means.copy(), landmark_covs=self._lm_covs.copy(),
                      joint_cov=None, counters={**self.counters, "pose_nodes": self.k + 1})
