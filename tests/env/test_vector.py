"""Vectorized use: Async (fork, the default start method on Linux) and Sync vector envs.

Creating a GL context before the workers fork is the classic deadlock: the
env must open none in its constructor (AsyncVectorEnv builds a dummy env in
the parent to read the spaces) and only lazily, in the workers. The async
test runs in a fresh interpreter: the pytest process has usually rendered
already (other tests), and a forked child of a process that initialised EGL
can hang whatever the env does. A subprocess with a timeout also turns a
deadlock into a failure instead of a hung suite.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

from sonarsift import sim

STEPS = 20

ASYNC_SCRIPT = textwrap.dedent(
    """
    import multiprocessing as mp
    import gymnasium as gym
    import numpy as np
    from sonarsift import sim

    def make():
        return gym.make("sonarsift/OfficeNav-v0", use_sift=True, stereo_every=1,
                        camera_obs=True,
                        world_config=sim.WorldConfig(camera_width=160, camera_height=120))

    assert mp.get_start_method() == "fork", mp.get_start_method()
    envs = gym.vector.AsyncVectorEnv([make, make])  # default context
    obs, _ = envs.reset(seed=[0, 1])
    assert not np.array_equal(obs["pose"][0], obs["pose"][1])
    envs.action_space.seed(0)
    for _ in range({steps}):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert reward.shape == (2,) and np.all(np.isfinite(reward))
    space = envs.single_observation_space
    for key, sub in space.spaces.items():
        assert obs[key].shape == (2, *sub.shape) and obs[key].dtype == sub.dtype, key
        assert np.all(np.isfinite(obs[key])), key
    assert obs["left"].std() > 0  # the workers really rendered
    envs.close()
    assert envs.closed
    print("ASYNC-OK")
    """
).format(steps=STEPS)


@pytest.mark.gl
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork is the default on Linux")
def test_async_vector_env_fork_stereo_20_steps():
    done = subprocess.run([sys.executable, "-c", ASYNC_SCRIPT], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "ASYNC-OK" in done.stdout


FORK_AFTER_RENDER_SCRIPT = textwrap.dedent(
    """
    import sys
    import gymnasium as gym
    import numpy as np
    from sonarsift import sim

    small = sim.WorldConfig(camera_width=160, camera_height=120)
    with sim.make_world("office", config=small) as world:
        assert world.stereo().left.std() > 0   # the parent renders before forking
    context = sys.argv[1] if len(sys.argv) > 1 else None

    def stereo():
        return gym.make("sonarsift/OfficeNav-v0", use_sift=True, world_config=small)

    def sonar():
        return gym.make("sonarsift/OfficeNav-v0", use_sift=False)

    # Sonar only needs no GL: forking is fine.
    envs = gym.vector.AsyncVectorEnv([sonar, sonar], context="fork")
    envs.reset(seed=[0, 1])
    envs.step(np.zeros((2, 2), np.float32))
    envs.close()
    envs = gym.vector.AsyncVectorEnv([stereo, stereo], context=context)
    try:
        obs, _ = envs.reset(seed=[0, 1])
        envs.step(np.zeros((2, 2), np.float32))
        print("RENDERED")
    except sim.GLUnavailableError as exc:
        print("RAISED", exc)
    envs.close()
    """
)


@pytest.mark.gl
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork is the default on Linux")
def test_fork_after_parent_rendered_raises_instead_of_hanging():
    # Forked from a process with an EGL display, a worker's first GL call would
    # block forever; the env must say so (and name the fix) in reset().
    done = subprocess.run([sys.executable, "-c", FORK_AFTER_RENDER_SCRIPT, "fork"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "RAISED" in done.stdout, done.stdout
    assert "forked" in done.stdout
    assert "context='forkserver'" in done.stdout


@pytest.mark.gl
def test_default_context_after_parent_rendered_just_works():
    # The parent's first GL context made forkserver the default start method
    # (nobody had chosen one), so AsyncVectorEnv's default workers can render.
    done = subprocess.run([sys.executable, "-c", FORK_AFTER_RENDER_SCRIPT],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "RENDERED" in done.stdout, done.stdout


def _make():
    return gym.make("sonarsift/OfficeNav-v0", use_sift=True, stereo_every=1, camera_obs=True,
                    world_config=sim.WorldConfig(camera_width=160, camera_height=120))


@pytest.mark.gl
def test_sync_vector_env_stereo_20_steps():
    envs = gym.vector.SyncVectorEnv([_make, _make])
    obs, _ = envs.reset(seed=[0, 1])
    envs.action_space.seed(0)
    for _ in range(STEPS):
        obs, reward, _terminated, _truncated, _info = envs.step(envs.action_space.sample())
        assert np.all(np.isfinite(reward))
    for key, sub in envs.single_observation_space.spaces.items():
        assert obs[key].shape == (2, *sub.shape), key
        assert obs[key].dtype == sub.dtype, key
    assert obs["left"].std() > 0
    envs.close()
    assert all(env.unwrapped.world is None for env in envs.envs)
