"""The filter interface every SLAM filter implements, and the :class:`Belief` it exposes.

DESIGN §7::

    reset(pose0, cov0=None, seed=None)
    predict(u, dt)        # u = measured (v_e [m/s], alpha [rad]), dt [s]
    update(z, ids=None)   # z (K, 2) (range [m], bearing [rad]); ids (K,) or None
    belief() -> Belief

Input is validated here, once, before any state changes: a bad call raises a
``ValueError`` naming the argument and leaves the filter as it was.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, fields

import numpy as np

from filters.footprint import SensorFootprint
from uhs_gym.geometry import wrap_angle
from uhs_gym.models.noise import NoiseModel, check_noise
from uhs_gym.models.vehicle import VehicleParams
from uhs_gym.validation import as_float_array

ASSOCIATIONS = ("known", "nn", "jcbb", "ml")


@dataclass(frozen=True, eq=False)
class Belief:
    """What a filter believes, in the world frame (metres, radians).

    Attributes:
        pose_mean: ``(3,)`` robot pose estimate ``(x, y, phi)``.
        pose_cov: ``(3, 3)`` its covariance.
        landmark_ids: ``(M,)`` landmark ids — the true ids under known association, the
            filter's own labels otherwise.
        landmark_means: ``(M, 2)`` landmark position estimates.
        landmark_covs: ``(M, 2, 2)`` their marginal covariances.
        joint_cov: ``(3 + 2M, 3 + 2M)`` full covariance (Gaussian filters) or ``None``.
        particle_poses, particle_weights, ess: ``(N, 3)``, ``(N,)`` normalised weights
            and effective sample size (particle filters) or ``None``.
        counters: ``updates``, ``new_landmarks``, ``rejected`` (observations not used),
            ``associated`` and filter-specific entries.
    """

    pose_mean: np.ndarray
    pose_cov: np.ndarray
    landmark_ids: np.ndarray
    landmark_means: np.ndarray
    landmark_covs: np.ndarray
    joint_cov: np.ndarray | None = None
    particle_poses: np.ndarray | None = None
    particle_weights: np.ndarray | None = None
    ess: float | None = None
    counters: dict = field(default_factory=dict)

    @property
    def n_landmarks(self) -> int:
        return int(self.landmark_ids.shape[0])

    def __eq__(self, other: object) -> bool:
        """Field-wise equality (arrays compared exactly)."""
        if not isinstance(other, Belief):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # mutable arrays inside: not hashable


#: eigenvalue range of a noise covariance a filter accepts [m^2, rad^2, (m/s)^2]: the
#: smallest sensor variance keeps every 2x2 inverse and log-determinant finite
MIN_SENSOR_VARIANCE, MAX_VARIANCE = 1e-12, 1e6
#: longest prediction step [s]
MAX_DT = 3600.0


def _check_cov(name: str, value, dim: int, min_eig: float | None = None) -> np.ndarray:
    cov = as_float_array(name, value, (dim, dim))
    if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-12):
        raise ValueError(f"{name} must be symmetric, got {cov.tolist()}")
    eig = np.linalg.eigvalsh(cov)
    if eig[0] < -1e-12 * max(1.0, np.trace(cov)):
        raise ValueError(f"{name} must be positive semi-definite, got {cov.tolist()}")
    if eig[-1] > MAX_VARIANCE:
        raise ValueError(f"{name} eigenvalues must be <= {MAX_VARIANCE:g}, got {cov.tolist()}")
    if min_eig is not None and eig[0] < min_eig:
        raise ValueError(f"{name} must be positive definite with eigenvalues >= {min_eig:g}, "
                         f"got {cov.tolist()}")
    return cov


def _model_cov(name: str, model: NoiseModel) -> np.ndarray:
    cov = np.asarray(model.cov, dtype=float)
    if not np.all(np.isfinite(cov)):
        raise ValueError(f"{name} must have a finite covariance (a Student-t needs dof > 2), "
                         f"got {model!r}")
    return cov


class SLAMFilter(ABC):
    """Base class: validated inputs, counters and the shared constructor signature.

    Args:
        vehicle: the car model the filter assumes.
        motion_noise_cov: ``Q_u`` (2, 2) on ``(v_e [m/s], alpha [rad])`` the filter
            assumes: symmetric, eigenvalues in [0, 1e6].
        sensor_noise_cov: ``R`` (2, 2) on ``(range [m], bearing [rad])``: symmetric,
            eigenvalues in [1e-12, 1e6] (every 2x2 inverse and log-determinant finite).
        association: ``"known"`` (ids given to ``update``) or an unknown-association rule
            the filter supports.
        motion_noise, sensor_noise: the noise *models* (:mod:`uhs_gym.models.noise`:
            ``Gaussian``, ``Mixture``, ``StudentT``) instead of the covariances: the
            filter then uses their true mean and covariance (the mean corrects a biased
            noise: the control is taken as ``u - E[n_u]``, the observation as
            ``z - E[n_z]``), and particle filters sample and weight with the models
            themselves (see :class:`~filters.FastSLAM1`). Give a model or its
            covariance, not both.
    """

    #: association rules this filter implements
    supported_associations: tuple[str, ...] = ("known",)
    #: what the laser sees (filters with a footprint set their own from their
    #: ``max_range``, ``fov_deg`` and ``max_detections`` options)
    footprint: SensorFootprint = SensorFootprint()

    @property
    def max_range(self) -> float | None:
        """The footprint's range [m] (``None``: unlimited)."""
        return self.footprint.max_range

    @property
    def half_fov(self) -> float:
        """Half the footprint's field of view [rad]."""
        return self.footprint.half_fov

    @property
    def max_detections(self) -> int | None:
        """The laser's detections per scan (``None``: no limit)."""
        return self.footprint.max_detections
    #: whether :meth:`predict`/:meth:`update` remove the noise models' means (a filter
    #: that hands its inputs to parts of its own lets the parts do it)
    removes_noise_mean: bool = True

    def __init__(self, vehicle: VehicleParams | None = None, motion_noise_cov=None,
                 sensor_noise_cov=None, association: str = "known", *,
                 motion_noise: NoiseModel | None = None,
                 sensor_noise: NoiseModel | None = None) -> None:
        if vehicle is None:
            vehicle = VehicleParams()
        if not isinstance(vehicle, VehicleParams):
            raise ValueError(f"vehicle must be a VehicleParams, got {vehicle!r}")
        self.vehicle = vehicle
        self.motion_noise = None if motion_noise is None else check_noise("motion_noise",
                                                                          motion_noise)
        self.sensor_noise = None if sensor_noise is None else check_noise("sensor_noise",
                                                                          sensor_noise)
        for name, model, cov in (("motion_noise", motion_noise, motion_noise_cov),
                                 ("sensor_noise", sensor_noise, sensor_noise_cov)):
            if model is not None and cov is not None:
                raise ValueError(f"give {name} or {name}_cov, not both")
        if motion_noise is not None:
            motion_noise_cov = _model_cov("motion_noise", motion_noise)
        if sensor_noise is not None:
            sensor_noise_cov = _model_cov("sensor_noise", sensor_noise)
        self.motion_noise_mean = np.zeros(2) if motion_noise is None else \
            np.array(motion_noise.mean, dtype=float)
        self.sensor_noise_mean = np.zeros(2) if sensor_noise is None else \
            np.array(sensor_noise.mean, dtype=float)
        self._shift_u = bool(np.any(self.motion_noise_mean)) and self.removes_noise_mean
        self._shift_z = bool(np.any(self.sensor_noise_mean)) and self.removes_noise_mean
        if motion_noise_cov is None:
            motion_noise_cov = np.diag([0.3**2, math.radians(3.0) ** 2])
        if sensor_noise_cov is None:
            sensor_noise_cov = np.diag([0.1**2, math.radians(1.0) ** 2])
        self.motion_noise_cov = _check_cov("motion_noise_cov", motion_noise_cov, 2)
        self.sensor_noise_cov = _check_cov("sensor_noise_cov", sensor_noise_cov, 2,
                                           min_eig=MIN_SENSOR_VARIANCE)
        if association not in self.supported_associations:
            raise ValueError(f"association must be one of {list(self.supported_associations)} "
                             f"for {type(self).__name__}, got {association!r}")
        self.association = association
        self._initialised = False

    # ------------------------------------------------------------------ public API

    def reset(self, pose0, cov0=None, seed: int | None = None) -> None:
        """Start from pose ``pose0`` (3,) with covariance ``cov0`` (3, 3) (default zero:
        the map frame is the start pose); ``seed`` seeds the filter's own generator."""
        pose0 = as_float_array("pose0", pose0, (3,))
        cov0 = np.zeros((3, 3)) if cov0 is None else _check_cov("cov0", cov0, 3)
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or seed < 0):
            raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
        self.rng = np.random.default_rng(seed)
        self.counters = {"updates": 0, "new_landmarks": 0, "rejected": 0, "associated": 0,
                         "predicts": 0}
        self.last_association = np.empty(0, dtype=np.int64)
        self.last_innovation: tuple[np.ndarray, np.ndarray] | None = None
        self._reset(pose0, cov0)
        self._initialised = True

    def predict(self, u, dt: float) -> None:
        """Propagate with the measured control ``u = (v_e, alpha)`` over ``dt`` seconds."""
        self._require_reset()
        # the per-step hot path: a float64 (2,) array is checked, not converted
        if not (type(u) is np.ndarray and u.dtype == np.float64 and u.shape == (2,)
                and math.isfinite(u[0]) and math.isfinite(u[1])):
            u = as_float_array("u", u, (2,))
        if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, (int, float, np.integer,
                                                                    np.floating)):
            raise ValueError(f"dt must be a real number of seconds, got {dt!r}")
        dt = float(dt)
        if not (math.isfinite(dt) and 0 <= dt <= MAX_DT):
            raise ValueError(f"dt must be in [0, {MAX_DT:g}] s, got {dt!r}")
        if self._shift_u:  # the measured control is u_true + n_u: remove E[n_u]
            u = u - self.motion_noise_mean
        self._predict(u, dt)
        self.counters["predicts"] += 1

    def update(self, z, ids=None) -> None:
        """Incorporate one scan: ``z`` (K, 2) ``(range, bearing)``; ``ids`` (K,) true
        landmark ids for known association (negative ids — clutter — are ignored)."""
        self._require_reset()
        z = as_float_array("z", np.reshape(z, (-1, 2)) if np.size(z) == 0 else z, (None, 2))
        if np.any(z[:, 0] < 0):
            raise ValueError(f"z ranges must be >= 0, got {z[:, 0].tolist()}")
        if ids is not None:
            ids_arr = np.asarray(ids)
            if ids_arr.size and ids_arr.dtype.kind not in "iuf":
                raise ValueError(f"ids must be integers, got {ids_arr.tolist()!r}")
            if ids_arr.shape != (z.shape[0],):
                raise ValueError(f"ids must have shape ({z.shape[0]},) to match z, "
                                 f"got {ids_arr.shape}")
            if ids_arr.size and not np.all(np.isfinite(ids_arr.astype(float))):
                raise ValueError(f"ids must be finite integers, got {ids_arr.tolist()}")
            if ids_arr.size and not np.all(np.mod(ids_arr.astype(float), 1) == 0):
                raise ValueError(f"ids must be integers, got {ids_arr.tolist()}")
            ids_arr = ids_arr.astype(np.int64)
        else:
            ids_arr = None
        if self.association == "known" and ids_arr is None and z.shape[0]:
            raise ValueError("ids must be given to update() when association='known'")
        z = z - self.sensor_noise_mean if self._shift_z else z.copy()
        z[:, 1] = wrap_angle(z[:, 1])
        self._update(z, ids_arr)
        self.counters["updates"] += 1

    def belief(self, joint: bool = True) -> Belief:
        """The current :class:`Belief`; ``joint=False`` skips copying the joint
        covariance (``joint_cov=None``), an O(M^2) copy a per-step consumer may not need."""
        self._require_reset()
        b = self._belief()
        if not joint and b.joint_cov is not None:
            b = dataclasses.replace(b, joint_cov=None)
        return b

    # ------------------------------------------------------------------ for subclasses

    def _require_reset(self) -> None:
        if not self._initialised:
            raise RuntimeError(f"call {type(self).__name__}.reset(pose0) before using it")

    @abstractmethod
    def _reset(self, pose0: np.ndarray, cov0: np.ndarray) -> None:
        """Initialise the state (inputs already validated)."""

    @abstractmethod
    def _predict(self, u: np.ndarray, dt: float) -> None:
        """Prediction step (inputs already validated)."""

    @abstractmethod
    def _update(self, z: np.ndarray, ids: np.ndarray | None) -> None:
        """Update step (inputs validated; bearings wrapped)."""

    @abstractmethod
    def _belief(self) -> Belief:
        """Build the belief."""
