"""Controllers, policies and the active-SLAM tasks that drive ``CarLikeSLAM-v0``.

All controllers follow Stable-Baselines3's ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)`` so one episode loop runs them and trained
models alike. Importing the package registers ``CarLikeSLAM-Explore-v0`` and
``CarLikeSLAM-LoopClose-v0``::

    import gymnasium as gym
    import agents

    env = gym.make("CarLikeSLAM-Explore-v0", filter="ekf")
"""

from agents.tasks import register_tasks
from agents.waypoint import WaypointController

register_tasks()

__all__ = ["WaypointController", "register_tasks"]
