"""Pure, batched models shared by the simulator and every filter."""

from uhs_gym.models.noise import (
    Gaussian,
    Mixture,
    NoiseModel,
    StudentT,
    default_motion_noise,
    default_sensor_noise,
)
from uhs_gym.models.sensor import (
    SensorParams,
    inverse_observe,
    inverse_observe_jacobians,
    observe,
    observe_jacobians,
    observe_with_jacobians,
)
from uhs_gym.models.vehicle import (
    VehicleParams,
    centre_speed,
    motion,
    motion_jacobians,
    motion_scalar,
)

__all__ = [
    "Gaussian",
    "Mixture",
    "NoiseModel",
    "StudentT",
    "default_motion_noise",
    "default_sensor_noise",
    "SensorParams",
    "observe",
    "observe_jacobians",
    "observe_with_jacobians",
    "inverse_observe",
    "inverse_observe_jacobians",
    "VehicleParams",
    "centre_speed",
    "motion",
    "motion_jacobians",
    "motion_scalar",
]
