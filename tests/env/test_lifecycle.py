"""close() releases the World and its GL context; a later reset() starts over, as if new.

Stable-Baselines3's ``check_env`` (render check on) renders, calls ``close()``
and then resets and steps the same env; RL loops that record videos do the same.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_array_equal

IDS = ["sonarsift/OfficeNav-v0", "sonarsift/RandomOfficeNav-v0"]


def _steps(env, n=3):
    out = []
    for k in range(n):
        obs, reward, *_ = env.step(np.array([0.3, 0.2 * (k - 1)], np.float32))
        out.append((obs, reward))
    return out


@pytest.mark.gl
@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("fusion_method", ["bayes", "ds"])
def test_close_then_reset_step_render(env_id, fusion_method, small_world):
    env = gym.make(env_id, fusion=fusion_method, world_config=small_world, use_sift=True,
                   render_mode="rgb_array")
    first_obs, _ = env.reset(seed=3)
    first_steps = _steps(env)
    first_frame = env.render()
    world = env.unwrapped.world
    assert world.has_renderer  # the renderer holds the GL context (sim/world.py)

    env.close()
    assert env.unwrapped.world is None
    assert env.unwrapped.mapper is None
    assert not world.has_renderer
    env.close()  # twice is fine
    for call in (lambda: env.step(np.zeros(2, np.float32)), env.render):
        with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
            call()

    # A new World, and the same episode as a new env would give for the seed.
    obs, _ = env.reset(seed=3)
    assert env.unwrapped.world is not None
    assert env.unwrapped.world is not world
    assert obs in env.observation_space
    for key in first_obs:
        assert_array_equal(obs[key], first_obs[key], err_msg=key)
    for (obs_a, rew_a), (obs_b, rew_b) in zip(first_steps, _steps(env), strict=True):
        assert rew_a == rew_b
        for key in obs_a:
            assert_array_equal(obs_a[key], obs_b[key], err_msg=key)
    frame = env.render()
    assert_array_equal(frame, first_frame)
    env.close()
    env.close()


def test_close_before_any_reset_and_reuse_without_gl():
    env = gym.make("sonarsift/OfficeNav-v0", use_sift=False)
    env.close()  # nothing to release yet
    obs, _ = env.reset(seed=0)
    env.close()
    obs_again, _ = env.reset(seed=0)
    assert_array_equal(obs["sonar"], obs_again["sonar"])
    env.step(np.zeros(2, np.float32))
    env.close()
