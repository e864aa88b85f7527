"""Register sonarsift's Gymnasium ids without importing the simulator.

One registration per scene, as Gymnasium-Robotics does per maze; both ids build
:class:`sonarsift.sim.OfficeNavEnv` (named by string, so nothing heavy is
imported until an env is made), and every keyword argument of it can be passed
to ``gymnasium.make``. The env truncates its own episodes (see
:data:`MIN_EPISODE_STEPS`), so the ids register no ``max_episode_steps``; one
given to ``make`` adds Gymnasium's ``TimeLimit`` on top. ``make_vec`` goes through
the vector entry point, which starts asynchronous workers the way that is safe
after rendering.
"""

from __future__ import annotations

__all__ = ["ENV_IDS", "MIN_EPISODE_STEPS", "ROUTE_TIME_FACTOR", "register_envs"]

#: Fewest steps an episode gets before it is truncated (50 s at the default 0.1 s
#: step: about three crossings of the 10 m x 8 m office at the robot's top speed).
MIN_EPISODE_STEPS = 500
#: An episode also gets this many times the time its shortest route (on the ground
#: truth, at the robot's radius) takes at top speed: the office's three crossings,
#: counted on the task's own route, so a 30 m maze route is not cut off after 37 m
#: of driving. The policy never sees the route; it only sets the clock.
ROUTE_TIME_FACTOR = 3.0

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
            kwargs={"scene": scene},
        )
