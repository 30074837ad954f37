"""uhs-gym: landmark SLAM and active SLAM for a car-like robot, as a Gymnasium environment.

Importing the package registers ``CarLikeSLAM-v0``::

    import gymnasium as gym
    import uhs_gym

    env = gym.make("CarLikeSLAM-v0", scenario="loop")
"""

from gymnasium.envs.registration import register, registry

from uhs_gym.geometry import wrap_angle
from uhs_gym.models import Gaussian, Mixture, SensorParams, StudentT, VehicleParams
from uhs_gym.scenarios import Scenario, list_scenarios, make_scenario, register_scenario

__version__ = "0.1.0"

if "CarLikeSLAM-v0" not in registry:
    register(id="CarLikeSLAM-v0", entry_point="uhs_gym.envs.carlike_slam:CarLikeSLAMEnv",
             vector_entry_point="uhs_gym.envs.carlike_slam_vector:make_vector")

__all__ = [
    "Gaussian",
    "Mixture",
    "StudentT",
    "SensorParams",
    "VehicleParams",
    "Scenario",
    "list_scenarios",
    "make_scenario",
    "register_scenario",
    "wrap_angle",
]
