"""Register sonarsift's Gymnasium ids without importing the simulator.

One registration per scene, as Gymnasium-Robotics does per maze; both ids build
:class:`sonarsift.sim.OfficeNavEnv` (named by string, so nothing heavy is
imported until an env is made), and every keyword argument of it can be passed
to ``gymnasium.make``. ``truncated`` comes from the ``TimeLimit`` wrapper that
``max_episode_steps`` adds. ``make_vec`` goes through the vector entry point,
which starts asynchronous workers the way that is safe after rendering.
"""

from __future__ import annotations

__all__ = ["ENV_IDS", "MAX_EPISODE_STEPS", "register_envs"]

#: Steps before the TimeLimit truncates an episode (50 s at the default 0.1 s step:
#: about three crossings of the 10 m x 8 m office at the robot's top speed).
MAX_EPISODE_STEPS = 500

#: Registered ids and the scene each one builds.
ENV_IDS = {
    "sonarsift/OfficeNav-v0": "office",
    "sonarsift/RandomOfficeNav-v0": "random",
    "sonarsift/CorridorNav-v0": "corridor",
    "sonarsift/ClutterNav-v0": "clutter",
    "sonarsift/MazeNav-v0": "maze",
    "sonarsift/RoomsNav-v0": "rooms",
}


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS` (idempotent: ids already known are left alone)."""
    import gymnasium as gym

    for env_id, scene in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="sonarsift.sim.env:OfficeNavEnv",
            vector_entry_point="sonarsift.sim.vector:make_vector_env",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"scene": scene},
        )
