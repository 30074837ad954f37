"""The motion model as a kernel: :func:`uhs_gym.models.vehicle.motion` over particles
(:func:`move`)."""

from __future__ import annotations

import math

import numpy as np

from filters.kernels._common import AVAILABLE, jit, numba
from filters.kernels._common import wrap as _wrap


def _move(poses, controls, per_particle, dt, wheelbase, laser_a, laser_b, h_over_l,
          steer_limit, unicycle, out):
    """:func:`uhs_gym.models.vehicle.motion` of ``poses (N, 3)`` by ``controls`` (one
    ``(1, 2)`` for all, or ``(N, 2)`` with ``per_particle``) into ``out``."""
    for i in numba.prange(poses.shape[0]):
        j = i if per_particle else 0
        phi = poses[i, 2]
        c, s = math.cos(phi), math.sin(phi)
        if unicycle:
            v, w, fwd, lat = controls[j, 0], controls[j, 1], 0.0, 0.0
        else:
            tan_a = math.tan(min(max(controls[j, 1], -steer_limit), steer_limit))
            v = controls[j, 0] / (1.0 - tan_a * h_over_l)
            w = v * tan_a / wheelbase
            fwd, lat = laser_a, laser_b
        out[i, 0] = poses[i, 0] + dt * (v * c - w * (fwd * s + lat * c))
        out[i, 1] = poses[i, 1] + dt * (v * s + w * (fwd * c - lat * s))
        out[i, 2] = _wrap(phi + dt * w)


if AVAILABLE:
    move_kernel = jit(_move, parallel=False)


def _vehicle_args(vehicle) -> tuple:
    return (float(vehicle.wheelbase), float(vehicle.laser_forward),
            float(vehicle.laser_lateral), float(vehicle.encoder_offset / vehicle.wheelbase),
            float(vehicle.model_steer_limit), vehicle.model == "unicycle")


def move(poses: np.ndarray, controls: np.ndarray, dt: float, vehicle) -> np.ndarray:
    """:func:`_move`: the poses after one step of ``controls`` (``(2,)`` or ``(N, 2)``)."""
    controls = np.ascontiguousarray(np.atleast_2d(controls), dtype=np.float64)
    out = np.empty_like(poses)
    move_kernel(poses, controls, controls.shape[0] > 1, float(dt), *_vehicle_args(vehicle),
                out)
    return out
