"""Vectorized use: Async (fork, the default start method on Linux), Sync and ``make_vec``.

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
from sonarsift.sim.vector import make_vector_env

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


FORK_IS_DEFAULT = sys.platform.startswith("linux") and sys.version_info < (3, 14)


@pytest.mark.gl
@pytest.mark.skipif(not FORK_IS_DEFAULT, reason="fork is the default on Linux before 3.14")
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
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs fork and EGL/OSMesa")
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


# ---------------------------------------------------------------- make_vec

MAKE_VEC_AFTER_RENDER_SCRIPT = textwrap.dedent(
    """
    import sys
    import multiprocessing as mp
    import gymnasium as gym
    import numpy as np
    from sonarsift import sim

    env_id, mode = sys.argv[1], sys.argv[2]
    small = sim.WorldConfig(camera_width=160, camera_height=120)
    parent = gym.make(env_id, use_sift=True, world_config=small, render_mode="rgb_array")
    parent.reset(seed=0)
    assert parent.render().std() > 0   # the parent has rendered: fork would be unsafe now
    assert mp.get_start_method() == "forkserver", mp.get_start_method()

    kwargs = {} if mode == "entry_point" else {"vectorization_mode": mode}
    envs = gym.make_vec(env_id, num_envs=2, use_sift=True, camera_obs=True, world_config=small,
                        **kwargs)
    assert envs.spec.id == env_id, envs.spec
    obs, _ = envs.reset(seed=[0, 1])
    for _ in range(3):
        obs, reward, terminated, truncated, info = envs.step(np.zeros((2, 2), np.float32))
        assert np.all(np.isfinite(reward))
    assert obs["left"].std() > 0   # the workers rendered
    ids = [spec.id for spec in envs.get_attr("spec")]
    assert ids == [env_id, env_id], ids
    truths = envs.get_attr("ground_truth")
    print("SAME-LAYOUT" if np.array_equal(truths[0], truths[1]) else "OTHER-LAYOUT")
    envs.close()
    parent.close()
    print("MAKE-VEC-OK")
    """
)


@pytest.mark.gl
@pytest.mark.parametrize(
    ("env_id", "mode", "layout"),
    [
        # no mode: the registered vector entry point (forkserver workers)
        ("sonarsift/RandomOfficeNav-v0", "entry_point", "OTHER-LAYOUT"),
        # Gymnasium's own AsyncVectorEnv on the default start method, which the
        # parent's first GL context made forkserver
        ("sonarsift/OfficeNav-v0", "async", "SAME-LAYOUT"),
    ],
)
def test_make_vec_after_parent_rendered(env_id, mode, layout):
    done = subprocess.run(
        [sys.executable, "-c", MAKE_VEC_AFTER_RENDER_SCRIPT, env_id, mode],
        capture_output=True, text=True, timeout=180,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "MAKE-VEC-OK" in done.stdout, done.stdout
    # each worker of the random id builds its own layout; the office is one scene
    assert layout in done.stdout, done.stdout


@pytest.mark.parametrize(
    ("env_id", "scene_prefix"),
    [("sonarsift/OfficeNav-v0", "office"), ("sonarsift/RandomOfficeNav-v0", "random:")],
)
def test_vector_entry_point_gets_what_make_vec_passes(env_id, scene_prefix):
    # make_vec hands the entry point the spec's kwargs (scene), its max_episode_steps
    # and the caller's kwargs (render_mode, env arguments), but not the id.
    envs = gym.make_vec(env_id, num_envs=2, vectorization="sync", use_sift=False,
                        render_mode="rgb_array", max_episode_steps=3, fusion="ds")
    assert isinstance(envs, gym.vector.SyncVectorEnv)
    assert envs.render_mode == "rgb_array"
    envs.reset(seed=[0, 1])
    for env in envs.envs:
        assert env.spec.id == env_id
        assert env.spec.max_episode_steps == 3
        assert env.unwrapped.fusion == "ds"
        assert env.unwrapped.render_mode == "rgb_array"
        assert env.unwrapped.world.scene_name.startswith(scene_prefix)
    if scene_prefix == "random:":
        names = [env.unwrapped.world.scene_name for env in envs.envs]
        assert names[0] != names[1]
    truncated = [envs.step(np.zeros((2, 2), np.float32))[3] for _ in range(3)]
    assert [bool(t.all()) for t in truncated] == [False, False, True]
    envs.close()


def test_vector_entry_point_default_time_limit_and_autoreset_mode():
    envs = gym.make_vec("sonarsift/OfficeNav-v0", num_envs=1, vectorization="sync",
                        use_sift=False, autoreset_mode="SameStep")
    assert envs.envs[0].spec.max_episode_steps is None  # the env's own limit
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    envs.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": -2}, "num_envs"),
        ({"num_envs": 1.5}, "num_envs"),
        ({"num_envs": True}, "num_envs"),
        ({"num_envs": "2"}, "num_envs"),
        ({"vectorization": "threads"}, "vectorization"),
        ({"context": "thread"}, "context"),
    ],
)
def test_make_vector_env_bad_arguments(kwargs, match):
    kwargs = {"num_envs": 2, **kwargs}
    with pytest.raises(ValueError, match=match):
        make_vector_env(use_sift=False, **kwargs)


def test_make_vector_env_accepts_numpy_integers():
    envs = make_vector_env(np.int64(2), vectorization="sync", use_sift=False)
    assert envs.num_envs == 2
    envs.close()
