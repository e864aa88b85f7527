"""The Gymnasium vector entry point: ``gymnasium.make_vec(id, num_envs=N)``.

Workers start with ``forkserver`` (``spawn`` where the platform has no
forkserver), never ``fork``: a process forked after its parent opened an
OpenGL context cannot render (see :mod:`sonarsift.sim.env`), and the parent
may well have rendered before it builds the vector env.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
from typing import Any

import gymnasium as gym

__all__ = ["make_vector_env", "safe_start_method"]

#: The id whose spec every vector worker builds (both ids differ in ``scene`` only).
_BASE_ID = "sonarsift/OfficeNav-v0"


def safe_start_method() -> str:
    """``forkserver`` where the platform has it, else ``spawn``."""
    return "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"


def _make_one(kwargs: dict[str, Any]) -> gym.Env:
    # Runs in the worker: a fresh interpreter must register the ids first.
    from .._gymnasium import register_envs

    register_envs()
    return gym.make(_BASE_ID, **kwargs)


def make_vector_env(num_envs: int = 1, *, vectorization: str = "async",
                    context: str | None = None, **kwargs: Any) -> gym.vector.VectorEnv:
    """Build ``num_envs`` :class:`~sonarsift.sim.OfficeNavEnv` copies in one vector env.

    Parameters
    ----------
    num_envs : int
        Number of copies (>= 1).
    vectorization : {"async", "sync"}
        ``async``: one worker process per copy (:class:`gymnasium.vector.AsyncVectorEnv`);
        ``sync``: all in this process.
    context : str, optional
        Start method of the async workers (default :func:`safe_start_method`).
    **kwargs
        Passed to every env (``scene``, ``fusion``, ``use_sift``, ``max_episode_steps``, ...).

    Raises
    ------
    ValueError
        For a bad ``num_envs`` or ``vectorization``.
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
    fns = [functools.partial(_make_one, dict(kwargs)) for _ in range(num_envs)]
    if vectorization == "sync":
        return gym.vector.SyncVectorEnv(fns)
    if vectorization != "async":
        raise ValueError(f"vectorization must be 'async' or 'sync', got {vectorization!r}")
    return gym.vector.AsyncVectorEnv(fns, context=context or safe_start_method())
