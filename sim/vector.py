"""The Gymnasium vector entry point: ``gymnasium.make_vec(id, num_envs=N)``.

Workers start with ``forkserver`` (``spawn`` where the platform has no
forkserver), never ``fork``: a process forked after its parent opened an
OpenGL context cannot render (see :mod:`sonarsift.sim.env`), and the parent
may well have rendered before it builds the vector env.

Gymnasium calls the entry point with ``num_envs`` and keyword arguments only:
the registered ones (``scene``), the ``max_episode_steps`` of the id's spec
and whatever was passed to ``make_vec`` (``render_mode``, ``fusion``, ...),
never the id itself. The scene tells the ids apart, so each worker is built
from the id registered for its scene and its ``spec`` names that id.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
from typing import Any

import gymnasium as gym
import numpy as np

from .._gymnasium import ENV_IDS
from ._gl import safe_start_method

__all__ = ["make_vector_env", "safe_start_method"]

#: The id a scene that no id is registered for (an MJCF path) is built from.
_BASE_ID = "sonarsift/OfficeNav-v0"
_ID_OF_SCENE = {scene: env_id for env_id, scene in ENV_IDS.items()}




def _make_one(env_id: str, kwargs: dict[str, Any]) -> gym.Env:
    # Runs in the worker: a fresh interpreter must register the ids first.
    from .._gymnasium import register_envs

    register_envs()
    return gym.make(env_id, **kwargs)


def make_vector_env(num_envs: int = 1, *, vectorization: str = "async",
                    context: str | None = None, autoreset_mode: Any = None,
                    **kwargs: Any) -> gym.vector.VectorEnv:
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
        ``"fork"`` is allowed, but its workers cannot render once this process has.
    autoreset_mode : str or gymnasium.vector.AutoresetMode, optional
        Passed to the vector env (Gymnasium's default: next step).
    **kwargs
        Passed to ``gymnasium.make`` for every copy: ``scene`` (which picks the
        id: ``"random"`` builds ``sonarsift/RandomOfficeNav-v0``, anything else
        ``sonarsift/OfficeNav-v0`` with that scene), the env's keyword
        arguments, and ``make``'s own (``max_episode_steps``, ``render_mode``, ...).

    Returns
    -------
    gymnasium.vector.VectorEnv

    Raises
    ------
    ValueError
        For a bad ``num_envs``, ``vectorization`` or ``context``; a bad env
        argument is the env's own ``ValueError``.
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
        raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
    if vectorization not in ("async", "sync"):
        raise ValueError(f"vectorization must be 'async' or 'sync', got {vectorization!r}")
    if context is not None and context not in mp.get_all_start_methods():
        raise ValueError(
            f"context must be None or one of {mp.get_all_start_methods()}, got {context!r}")
    scene = kwargs.get("scene", "office")
    env_id = _ID_OF_SCENE.get(scene, _BASE_ID) if isinstance(scene, str) else _BASE_ID
    fns = [functools.partial(_make_one, env_id, dict(kwargs)) for _ in range(int(num_envs))]
    vector_kwargs = {} if autoreset_mode is None else {"autoreset_mode": autoreset_mode}
    if vectorization == "sync":
        return gym.vector.SyncVectorEnv(fns, **vector_kwargs)
    return gym.vector.AsyncVectorEnv(fns, context=context or safe_start_method(),
                                     **vector_kwargs)
