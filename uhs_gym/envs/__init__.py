"""Gymnasium environments."""

from uhs_gym.envs.carlike_slam import CarLikeSLAMEnv

__all__ = ["CarLikeSLAMEnv"]
