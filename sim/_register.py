"""Register sonarsift's Gymnasium environments (run when ``sim`` is imported).

One registration per scene, as Gymnasium-Robotics does per maze; both ids build
:class:`sim.OfficeNavEnv`, so every keyword argument of it can be passed to
``gymnasium.make``. ``truncated`` comes from the ``TimeLimit`` wrapper that
``max_episode_steps`` adds.
"""

from __future__ import annotations

import gymnasium as gym

from .env import OfficeNavEnv
from .policy import PotentialFieldPolicy

__all__ = ["ENV_IDS", "MAX_EPISODE_STEPS", "OfficeNavEnv", "PotentialFieldPolicy", "register_envs"]

#: Steps before the TimeLimit truncates an episode (50 s at the default 0.1 s step:
#: about three crossings of the 10 m x 8 m office at the robot's top speed).
MAX_EPISODE_STEPS = 500

#: Registered ids and the scene each one builds.
ENV_IDS = {
    "sonarsift/OfficeNav-v0": "office",
    "sonarsift/RandomOfficeNav-v0": "random",
}


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS` (idempotent: ids already known are left alone)."""
    for env_id, scene in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="sim.env:OfficeNavEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"scene": scene},
        )


register_envs()
