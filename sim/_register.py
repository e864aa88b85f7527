"""Register the Gymnasium ids when ``sonarsift.sim`` is imported (idempotent)."""

from __future__ import annotations

from .._gymnasium import ENV_IDS, MIN_EPISODE_STEPS, ROUTE_TIME_FACTOR, register_envs
from .env import OfficeNavEnv
from .policy import PotentialFieldPolicy

__all__ = [
           "ENV_IDS",
           "MIN_EPISODE_STEPS",
           "ROUTE_TIME_FACTOR",
           "OfficeNavEnv",
           "PotentialFieldPolicy",
           "register_envs",
]

register_envs()
