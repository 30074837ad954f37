"""Controllers and policies that drive ``CarLikeSLAM-v0``.

All of them follow Stable-Baselines3's ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)`` so one evaluation loop runs them and trained
models alike.
"""

from agents.waypoint import WaypointController

__all__ = ["WaypointController"]
