"""Vectorized use: Async (fork, the default start method on Linux) and Sync vector envs.

Creating a GL context before the workers fork is the classic deadlock: the
env must open none in its constructor (AsyncVectorEnv builds a dummy env in
the parent) and only in the workers, lazily. Every wait below has a timeout,
so a deadlock fails the test instead of hanging the suite.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sim

TIMEOUT_S = 60.0
STEPS = 20


def _env_fn(seed_offset=0):
    def make():
        return gym.make(
            "sonarsift/OfficeNav-v0",
            use_sift=True,
            stereo_every=1,
            camera_obs=True,
            world_config=sim.WorldConfig(camera_width=160, camera_height=120),
        )

    return make


def _check_batch(obs, space, n):
    for key, sub in space.spaces.items():
        assert obs[key].shape == (n, *sub.shape), key
        assert obs[key].dtype == sub.dtype, key
        assert np.all(np.isfinite(obs[key])), key


@pytest.mark.gl
def test_async_vector_env_fork_stereo_20_steps():
    envs = gym.vector.AsyncVectorEnv([_env_fn(), _env_fn()])  # default context: fork on Linux
    try:
        envs.reset_async(seed=[0, 1])
        obs, _ = envs.reset_wait(timeout=TIMEOUT_S)
        _check_batch(obs, envs.single_observation_space, 2)
        # different seeds, different starts
        assert not np.array_equal(obs["pose"][0], obs["pose"][1])
        envs.action_space.seed(0)
        for _ in range(STEPS):
            envs.step_async(envs.action_space.sample())
            obs, reward, terminated, truncated, info = envs.step_wait(timeout=TIMEOUT_S)
            assert reward.shape == (2,) and np.all(np.isfinite(reward))
        _check_batch(obs, envs.single_observation_space, 2)
        assert obs["left"].std() > 0  # the workers really rendered
    finally:
        envs.close(timeout=TIMEOUT_S)
    assert envs.closed


@pytest.mark.gl
def test_sync_vector_env_stereo_20_steps():
    envs = gym.vector.SyncVectorEnv([_env_fn(), _env_fn()])
    obs, _ = envs.reset(seed=[0, 1])
    envs.action_space.seed(0)
    for _ in range(STEPS):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    _check_batch(obs, envs.single_observation_space, 2)
    envs.close()
    assert all(env.unwrapped.world is None for env in envs.envs)
