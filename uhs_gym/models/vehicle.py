"""Car-like (Ackermann) motion model with encoder-speed correction and laser offsets.

DESIGN §2 / thesis §4.1–4.4. The state is the pose of the laser centre ``(x, y, phi)``
in metres and radians; the control is what the encoder measures, ``u = (v_e, alpha)``:
rear-wheel encoder speed [m/s] and steering angle [rad].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uhs_gym.geometry import wrap_angle
from uhs_gym.validation import check_positive, check_range


@dataclass(frozen=True)
class VehicleParams:
    """Geometry and limits of the car (metres, radians, seconds).

    Attributes:
        wheelbase: ``L``, distance between the axles [m].
        laser_forward: ``a``, laser offset ahead of the rear axle [m].
        laser_lateral: ``b``, laser lateral offset [m].
        encoder_offset: ``H``, lateral offset of the encoder wheel from the axle centre [m].
        max_steer: steering limit ``|alpha| <= max_steer`` [rad] of the car (the
            simulator's true steering); the motion model itself is evaluated up to the
            wider :attr:`model_steer_limit`.
        max_steer_rate: steering-rate limit [rad/s].
        max_speed: top encoder speed [m/s]; speeds are in ``[0, max_speed]``.
        max_accel: acceleration limit used by the ``"accel"`` action mode [m/s^2].
        model: ``"carlike"`` (the model above; ``u = (v_e, alpha)``) or ``"unicycle"``
            (differential drive, ``u = (v [m/s], omega [rad/s])``: ``x' = x + v dt cos phi``,
            ``y' = y + v dt sin phi``, ``phi' = phi + omega dt``; geometry fields unused).

    The defaults are the thesis' simulated car; :meth:`acfr` is the Victoria Park car and
    :meth:`unicycle` a differential-drive robot (UTIAS MRCLAM).
    """

    wheelbase: float = 3.0
    laser_forward: float = 4.0
    laser_lateral: float = 0.4
    encoder_offset: float = 0.75
    max_steer: float = math.radians(30.0)
    max_steer_rate: float = math.radians(20.0)
    max_speed: float = 5.0
    max_accel: float = 2.0
    model: str = "carlike"

    def __post_init__(self) -> None:
        if self.model not in ("carlike", "unicycle"):
            raise ValueError(f"model must be one of ['carlike', 'unicycle'], got {self.model!r}")
        check_positive("wheelbase", self.wheelbase, maximum=100.0)
        check_range("laser_forward", self.laser_forward, -100.0, 100.0)
        check_range("laser_lateral", self.laser_lateral, -100.0, 100.0)
        check_range("encoder_offset", self.encoder_offset, -100.0, 100.0)
        check_range("max_steer", self.max_steer, 0.0, math.pi / 2, low_open=True, high_open=True)
        check_positive("max_steer_rate", self.max_steer_rate, maximum=100.0)
        check_positive("max_speed", self.max_speed, maximum=100.0)
        check_positive("max_accel", self.max_accel, maximum=100.0)
        # The encoder correction divides by 1 - tan(alpha) H / L; it must stay positive
        # over the whole steering range or the model has a pole.
        worst = math.tan(self.max_steer) * abs(self.encoder_offset) / self.wheelbase
        if worst >= 0.95:
            raise ValueError(
                f"max_steer={self.max_steer!r} with encoder_offset={self.encoder_offset!r} and "
                f"wheelbase={self.wheelbase!r} makes 1 - tan(max_steer) H / L = {1 - worst:.3f}; "
                "it must stay above 0.05"
            )
        # where the model's closed form is held (see saturate_steering): the encoder
        # correction 1 / (1 - tan(alpha) H / L) reaches 2, tan(alpha) at most 2 (63.4°),
        # never inside the wheels' own range
        ratio = self.wheelbase / (2.0 * abs(self.encoder_offset)) if self.encoder_offset \
            else math.inf
        object.__setattr__(self, "_model_steer_limit",
                           max(self.max_steer, math.atan(min(2.0, ratio))))

    @property
    def model_steer_limit(self) -> float:
        """The steering angle [rad] up to which the motion model is evaluated: where the
        encoder correction ``1 / (1 - tan(alpha) H / L)`` reaches 2 (its pole is at
        ``atan(L / |H|)``), at most ``atan(2)`` (63.4°), and never below ``max_steer``;
        63.4° for the default car, 61.8° for :meth:`acfr`."""
        return self._model_steer_limit

    @classmethod
    def unicycle(cls, **overrides) -> VehicleParams:
        """A differential-drive robot: controls are (forward speed, turn rate)."""
        return cls(model="unicycle", **overrides)

    @classmethod
    def acfr(cls, **overrides) -> VehicleParams:
        """The ACFR / Victoria Park utility car. Its recorded steering reaches 33.9°
        (Victoria Park) and 35.7° (the car park), so its limit is taken as 40°."""
        base = dict(wheelbase=2.83, laser_forward=3.78, laser_lateral=0.50, encoder_offset=0.76,
                    max_steer=math.radians(40.0))
        base.update(overrides)
        return cls(**base)


def saturate_steering(alpha, vehicle: VehicleParams):
    """``alpha`` [rad] held to ``+-vehicle.model_steer_limit``, where the model is held.

    A filter evaluates the model at a *reading* minus a noise draw (or its mean), which a
    heavy-tailed steering noise carries far past the wheels' limit: ``1 - tan(alpha) H /
    L`` (the encoder correction's divisor) reaches zero at ``atan(L / H)`` (76° for the
    default car), past which the model drives the car backwards at any speed. The hold
    is not at the wheels' ``max_steer``: when the car is at full lock, half of the noisy
    readings lie beyond it, and holding those to the limit biases the reading toward a
    wider turn (about -1.3° at full lock with a 3° noise); between the two limits the
    model is its smooth continuation.
    """
    lim = vehicle.model_steer_limit
    return np.clip(alpha, -lim, lim)


def _held(alpha: float, vehicle: VehicleParams) -> float:
    """:func:`saturate_steering` for one float (the scalar hot paths)."""
    lim = vehicle.model_steer_limit
    return min(max(alpha, -lim), lim)


def centre_speed(v_e, alpha, vehicle: VehicleParams):
    """Encoder speed -> speed of the axle centre (eq. 4.1): ``v = v_e / (1 - tan(alpha) H / L)``."""
    return v_e / (1.0 - np.tan(alpha) * (vehicle.encoder_offset / vehicle.wheelbase))


def motion(pose: np.ndarray, u: np.ndarray, dt: float, vehicle: VehicleParams) -> np.ndarray:
    """Propagate poses ``(..., 3)`` by controls ``(..., 2)`` over ``dt`` seconds (DESIGN §2).

    Broadcasts over leading dimensions: ``(N, 3)`` particle poses with one ``(2,)``
    control, or ``(N, 3)`` with ``(N, 2)`` sampled controls. A steering angle beyond
    ``+-model_steer_limit`` is held there (:func:`saturate_steering`).
    """
    pose = np.asarray(pose, dtype=float)
    u = np.asarray(u, dtype=float)
    if vehicle.model == "unicycle":
        return _unicycle(pose, u, dt)
    L, a, b = vehicle.wheelbase, vehicle.laser_forward, vehicle.laser_lateral
    phi = pose[..., 2]
    tan_a = np.tan(saturate_steering(u[..., 1], vehicle))
    v = u[..., 0] / (1.0 - tan_a * (vehicle.encoder_offset / L))
    w = v * tan_a / L
    c, s = np.cos(phi), np.sin(phi)
    out = np.empty(np.broadcast_shapes(pose.shape, u.shape[:-1] + (3,)))
    out[..., 0] = pose[..., 0] + dt * (v * c - w * (a * s + b * c))
    out[..., 1] = pose[..., 1] + dt * (v * s + w * (a * c - b * s))
    out[..., 2] = wrap_angle(phi + dt * w)
    return out


def motion_jacobians(
    pose: np.ndarray, u: np.ndarray, dt: float, vehicle: VehicleParams
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`motion`: ``F_x (..., 3, 3)`` w.r.t. the pose, ``F_u (..., 3, 2)``
    w.r.t. the control ``(v_e, alpha)`` (zero w.r.t. ``alpha`` beyond
    ``+-model_steer_limit``, where the held model does not depend on it)."""
    pose = np.asarray(pose, dtype=float)
    u = np.asarray(u, dtype=float)
    if vehicle.model == "unicycle":
        return _unicycle_jacobians(pose, u, dt)
    L, a, b = vehicle.wheelbase, vehicle.laser_forward, vehicle.laser_lateral
    h_over_l = vehicle.encoder_offset / L
    phi = pose[..., 2]
    v_e, alpha = u[..., 0], saturate_steering(u[..., 1], vehicle)
    inside = np.abs(u[..., 1]) <= vehicle.model_steer_limit  # beyond it alpha is held
    tan_a = np.tan(alpha)
    sec2 = 1.0 + tan_a * tan_a
    d = 1.0 - tan_a * h_over_l
    v = v_e / d
    w = v * tan_a / L
    c, s = np.cos(phi), np.sin(phi)
    shape = np.broadcast_shapes(pose.shape[:-1], u.shape[:-1])
    fx = np.zeros(shape + (3, 3))
    fx[..., 0, 0] = fx[..., 1, 1] = fx[..., 2, 2] = 1.0
    fx[..., 0, 2] = dt * (-v * s - w * (a * c - b * s))
    fx[..., 1, 2] = dt * (v * c - w * (a * s + b * c))
    # d v / d(v_e, alpha) and d w / d(v_e, alpha)
    dv_dve = 1.0 / d
    dv_da = np.where(inside, v_e * sec2 * h_over_l / (d * d), 0.0)
    dw_dve = tan_a / (L * d)
    dw_da = np.where(inside, v_e * sec2 / (L * d * d), 0.0)
    fu = np.zeros(shape + (3, 2))
    for j, (dv, dw) in enumerate(((dv_dve, dw_dve), (dv_da, dw_da))):
        fu[..., 0, j] = dt * (dv * c - dw * (a * s + b * c))
        fu[..., 1, j] = dt * (dv * s + dw * (a * c - b * s))
        fu[..., 2, j] = dt * dw
    return fx, fu


def motion_scalar(
    x: float, y: float, phi: float, v_e: float, alpha: float, dt: float, vehicle: VehicleParams
) -> tuple[float, float, float]:
    """:func:`motion` for one pose with plain ``math`` (the simulator's hot path)."""
    if vehicle.model == "unicycle":
        return (x + dt * v_e * math.cos(phi), y + dt * v_e * math.sin(phi),
                wrap_angle(phi + dt * alpha))
    L = vehicle.wheelbase
    tan_a = math.tan(_held(alpha, vehicle))
    v = v_e / (1.0 - tan_a * vehicle.encoder_offset / L)
    w = v * tan_a / L
    c, s = math.cos(phi), math.sin(phi)
    a, b = vehicle.laser_forward, vehicle.laser_lateral
    return (
        x + dt * (v * c - w * (a * s + b * c)),
        y + dt * (v * s + w * (a * c - b * s)),
        wrap_angle(phi + dt * w),
    )


def motion_with_jacobians_scalar(
    x: float, y: float, phi: float, v_e: float, alpha: float, dt: float,
    vehicle: VehicleParams
) -> tuple[tuple[float, float, float], np.ndarray, np.ndarray]:
    """:func:`motion` and :func:`motion_jacobians` for one car-like pose with plain
    ``math`` (a filter's per-step prediction): ``((x', y', phi'), F_x (3, 3), F_u (3, 2))``."""
    if vehicle.model != "carlike":
        pose, u = np.array([x, y, phi]), np.array([v_e, alpha])
        fx, fu = motion_jacobians(pose, u, dt, vehicle)
        return tuple(motion(pose, u, dt, vehicle).tolist()), fx, fu
    L, a, b = vehicle.wheelbase, vehicle.laser_forward, vehicle.laser_lateral
    h_over_l = vehicle.encoder_offset / L
    inside = abs(alpha) <= vehicle.model_steer_limit  # beyond it alpha is held
    tan_a = math.tan(_held(alpha, vehicle))
    sec2 = 1.0 + tan_a * tan_a
    d = 1.0 - tan_a * h_over_l
    v = v_e / d
    w = v * tan_a / L
    c, s = math.cos(phi), math.sin(phi)
    ps, pc = a * s + b * c, a * c - b * s  # the laser offset rotated
    new = (x + dt * (v * c - w * ps), y + dt * (v * s + w * pc), wrap_angle(phi + dt * w))
    fx = np.array([[1.0, 0.0, dt * (-v * s - w * pc)],
                   [0.0, 1.0, dt * (v * c - w * ps)],
                   [0.0, 0.0, 1.0]])
    dv = (1.0 / d, v_e * sec2 * h_over_l / (d * d) if inside else 0.0)
    dw = (tan_a / (L * d), v_e * sec2 / (L * d * d) if inside else 0.0)
    fu = np.array([[dt * (dv[j] * c - dw[j] * ps) for j in (0, 1)],
                   [dt * (dv[j] * s + dw[j] * pc) for j in (0, 1)],
                   [dt * dw[0], dt * dw[1]]])
    return new, fx, fu


def _unicycle(pose: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    phi = pose[..., 2]
    out = np.empty(np.broadcast_shapes(pose.shape, u.shape[:-1] + (3,)))
    out[..., 0] = pose[..., 0] + dt * u[..., 0] * np.cos(phi)
    out[..., 1] = pose[..., 1] + dt * u[..., 0] * np.sin(phi)
    out[..., 2] = wrap_angle(phi + dt * u[..., 1])
    return out


def _unicycle_jacobians(pose: np.ndarray, u: np.ndarray, dt: float):
    phi = pose[..., 2]
    c, s = np.cos(phi), np.sin(phi)
    shape = np.broadcast_shapes(pose.shape[:-1], u.shape[:-1])
    fx = np.zeros(shape + (3, 3))
    fx[..., 0, 0] = fx[..., 1, 1] = fx[..., 2, 2] = 1.0
    fx[..., 0, 2] = -dt * u[..., 0] * s
    fx[..., 1, 2] = dt * u[..., 0] * c
    fu = np.zeros(shape + (3, 2))
    fu[..., 0, 0] = dt * c
    fu[..., 1, 0] = dt * s
    fu[..., 2, 1] = dt
    return fx, fu
