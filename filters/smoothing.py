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
from uhs_gym.validation import as_float_array, check_int, check_positive

#: smallest usable range [m]: the bearing of a point at the sensor is undefined
MIN_RANGE = 1e-3


class ISAM2SLAM(SLAMFilter):
    """Incremental smoothing and mapping (iSAM2) with the car-like odometry.

    Options:
        relinearize_threshold, relinearize_skip: iSAM2's relinearisation settings.
        prior_sigma: floor of the start-pose prior's standard deviations (m, m, rad),
            since a zero covariance cannot be a GTSAM noise model.
        factorization: ``"QR"`` (default) or ``"CHOLESKY"``, iSAM2's linear solver. QR
            factors the measurement Jacobian itself; Cholesky squares it, and fails as an
            indeterminate system where a car stands still for many scans (recorded data:
            the near-zero odometry covariance between the stacked pose nodes).

    Known association only (the smoother is the accuracy yardstick, not an association
    study). ``update`` is transactional: a scan GTSAM cannot take (and a detection closer
    than :data:`MIN_RANGE`, refused up front) raises a ``ValueError`` and leaves the filter
    as it was. Pickling stores the factors as plain data and rebuilds iSAM2 on load,
    linearised at the estimates it had.
    """

    supported_associations = ("known",)

    def __init__(self, vehicle=None, motion_noise_cov=None, sensor_noise_cov=None, *,
                 motion_noise=None, sensor_noise=None,
                 association: str = "known", relinearize_threshold: float = 0.01,
                 relinearize_skip: int = 1, prior_sigma=(1e-4, 1e-4, 1e-5),
                 factorization: str = "QR") -> None:
        super().__init__(vehicle, motion_noise_cov, sensor_noise_cov, association,
                         motion_noise=motion_noise, sensor_noise=sensor_noise)
        check_positive("relinearize_threshold", relinearize_threshold, maximum=1e3)
        check_int("relinearize_skip", relinearize_skip, minimum=1, maximum=10**6)
        if factorization not in ("QR", "CHOLESKY"):
            raise ValueError(f"factorization must be 'QR' or 'CHOLESKY', got {factorization!r}")
        self.factorization = factorization
        self.relinearize_threshold = float(relinearize_threshold)
        self.relinearize_skip = int(relinearize_skip)
        self.prior_sigma = as_float_array("prior_sigma", prior_sigma, (3,))
        if np.any(self.prior_sigma <= 0) or np.any(self.prior_sigma > 1e3):
            raise ValueError(f"prior_sigma must be 3 values in (0, 1000], got {prior_sigma!r}")
        self._r_noise = gtsam.noiseModel.Gaussian.Covariance(
            np.diag([self.sensor_noise_cov[1, 1], self.sensor_noise_cov[0, 0]]))

    def _reset(self, pose0: np.ndarray, cov0: np.ndarray) -> None:
        cov = cov0 + np.diag(self.prior_sigma**2)
        # every factor as plain data: what a rollback or an unpickled copy rebuilds from
        self._factors: list[tuple] = [("prior", 0, pose0.copy(), cov)]
        self._guesses: dict[tuple[str, int], np.ndarray] = {("x", 0): pose0.copy()}
        self._rebuild()
        self.k = 0
        self.node_pose = pose0.copy()
        self.node_cov = cov
        self.delta = np.zeros(3)          # odometry since the last node, in its frame
        self.delta_cov = np.zeros((3, 3))
        self._ids: list[int] = []
        self._lm_means = np.empty((0, 2))
        self._lm_covs = np.empty((0, 2, 2))

    # ------------------------------------------------------------------ the graph

    def _graph(self, factors) -> gtsam.NonlinearFactorGraph:
        graph = gtsam.NonlinearFactorGraph()
        for f in factors:
            if f[0] == "prior":
                graph.add(gtsam.PriorFactorPose2(X(f[1]), gtsam.Pose2(*f[2]),
                                                 gtsam.noiseModel.Gaussian.Covariance(f[3])))
            elif f[0] == "between":
                graph.add(gtsam.BetweenFactorPose2(X(f[1]), X(f[2]), gtsam.Pose2(*f[3]),
                                                   gtsam.noiseModel.Gaussian.Covariance(f[4])))
            else:  # ("bearing_range", pose node, landmark id, bearing, range)
                graph.add(gtsam.BearingRangeFactor2D(X(f[1]), L(f[2]), gtsam.Rot2(f[3]), f[4],
                                                     self._r_noise))
        return graph

    @staticmethod
    def _values(guesses) -> gtsam.Values:
        values = gtsam.Values()
        for (kind, i), v in guesses.items():
            if kind == "x":
                values.insert(X(i), gtsam.Pose2(*v))
            else:
                values.insert(L(i), gtsam.Point2(*v))
        return values

    def _rebuild(self) -> None:
        """A fresh iSAM2 holding every logged factor, linearised at the logged estimates."""
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.relinearize_threshold)
        params.relinearizeSkip = self.relinearize_skip
        params.setFactorization(self.factorization)
        self.isam = gtsam.ISAM2(params)
        self.isam.update(self._graph(self._factors), self._values(self._guesses))

    # ------------------------------------------------------------------ filter steps

    def _predict(self, u: np.ndarray, dt: float) -> None:
        fx, fu = motion_jacobians(self.delta, u, dt, self.vehicle)
        self.delta_cov = fx @ self.delta_cov @ fx.T + fu @ self.motion_noise_cov @ fu.T
        self.delta = motion(self.delta, u, dt, self.vehicle)

    def _update(self, z: np.ndarray, ids: np.ndarray | None) -> None:
        # a bearing at (near) zero range is undefined and makes the system singular
        degenerate = (ids >= 0) & (z[:, 0] < MIN_RANGE)
        if np.any(degenerate):
            raise ValueError(f"z ranges must be >= {MIN_RANGE} m for ISAM2SLAM (a bearing at "
                             f"zero range is undefined), got {z[degenerate, 0].tolist()}")
        k = self.k + 1
        guess = compose_pose(self.node_pose, self.delta)
        # GTSAM's between error lives in the frame of the relative pose: rotate into it
        c, s = np.cos(self.delta[2]), np.sin(self.delta[2])
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        odo_cov = rot @ self.delta_cov @ rot.T + 1e-10 * np.eye(3)
        factors: list[tuple] = [("between", k - 1, k, self.delta.copy(), odo_cov)]
        guesses = {("x", k): guess}
        ids_now = list(self._ids)
        counts = {"rejected": 0, "new_landmarks": 0, "associated": 0}
        for (rng, brg), lid in zip(z, ids.tolist(), strict=True):
            if lid < 0:
                counts["rejected"] += 1
                continue
            factors.append(("bearing_range", k, lid, float(brg), float(rng)))
            if ("l", lid) not in self._guesses and ("l", lid) not in guesses:
                guesses[("l", lid)] = inverse_observe(guess, np.array([rng, brg]))
                ids_now.append(lid)
                counts["new_landmarks"] += 1
            else:
                counts["associated"] += 1
        try:  # transactional: on any failure iSAM2 is rebuilt without this scan
            self.isam.update(self._graph(factors), self._values(guesses))
            est = self.isam.calculateEstimate()
            p = est.atPose2(X(k))
            node_cov = self.isam.marginalCovariance(X(k))
            lm_means = np.array([est.atPoint2(L(i)) for i in ids_now]).reshape(-1, 2)
            lm_covs = np.array([self.isam.marginalCovariance(L(i))
                                for i in ids_now]).reshape(-1, 2, 2)
        except RuntimeError as exc:
            self._rebuild()
            raise ValueError(f"iSAM2 could not take this scan ({exc}); the filter is "
                             "unchanged") from exc
        self._factors.extend(factors)
        self._guesses.update(guesses)
        for key, n in counts.items():
            self.counters[key] += n
        self._ids = ids_now
        self.node_pose = np.array([p.x(), p.y(), wrap_angle(p.theta())])
        self.node_cov = node_cov
        self.k = k
        self.delta = np.zeros(3)
        self.delta_cov = np.zeros((3, 3))
        self._lm_means, self._lm_covs = lm_means, lm_covs
        self.last_association = np.asarray(ids, dtype=np.int64)

    # ------------------------------------------------------------------ pickling

    def __getstate__(self) -> dict:
        """Plain data only: the factor log, the current estimates as the linearisation
        point, and the filter's own state (GTSAM objects are rebuilt on load)."""
        state = {k: v for k, v in self.__dict__.items() if k not in ("isam", "_r_noise")}
        if self._initialised:
            est = self.isam.calculateEstimate()
            state["_guesses"] = {
                (kind, i): (np.array([est.atPose2(X(i)).x(), est.atPose2(X(i)).y(),
                                      est.atPose2(X(i)).theta()]) if kind == "x"
                            else np.asarray(est.atPoint2(L(i))))
                for kind, i in self._guesses}
        return state

    def __setstate__(self, state: dict) -> None:
        state.setdefault("factorization", "CHOLESKY")  # pickled before the option existed
        self.__dict__.update(state)
        self._r_noise = gtsam.noiseModel.Gaussian.Covariance(
            np.diag([self.sensor_noise_cov[1, 1], self.sensor_noise_cov[0, 0]]))
        if self._initialised:
            self._rebuild()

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
