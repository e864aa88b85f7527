"""Register the Gymnasium ids when ``sonarsift.sim`` is imported (idempotent)."""

from __future__ import annotations

from .._gymnasium import ENV_IDS, MAX_EPISODE_STEPS, register_envs
from .env import OfficeNavEnv
from .policy import PotentialFieldPolicy

__all__ = ["ENV_IDS", "MAX_EPISODE_STEPS", "OfficeNavEnv", "PotentialFieldPolicy", "register_envs"]

register_envs()
