"""The autopilot: the paper's pipeline end to end (sense, fuse, plan, follow) in the office."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sim


def _drive(env, policy, start, goal, seed):
    obs, _ = env.reset(seed=seed, options={"start": start, "goal": goal})
    info = {}
    for _ in range(env.spec.max_episode_steps):
        action = policy(obs)
        assert action.shape == (2,)
        assert np.all(np.abs(action) <= 1.0)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return info


# The full pipeline: SIFT on (stereo every 5th step) for both methods. With
# T_o = 0.6 in place of fusion.Mapper's default 0.9, the Bayes fused map
# shuts the office's doorways (see docs/env.md, Known limits). Every fallback
# of the policy is needed for these two runs (checked by disabling each).
@pytest.mark.slow
@pytest.mark.gl
@pytest.mark.parametrize(("fusion_method", "use_sift"), [("bayes", True), ("ds", True)])
def test_autopilot_reaches_default_goal(fusion_method, use_sift, office_task):
    start, goal = office_task
    env = gym.make(
        "sonarsift/OfficeNav-v0",
        fusion=fusion_method,
        use_sift=use_sift,
        stereo_every=5,
        map_resolution=0.1,
        world_config=sim.WorldConfig(camera_width=160, camera_height=120),
    )
    policy = sim.PotentialFieldPolicy(env)
    info = _drive(env, policy, start, goal, seed=0)
    env.close()
    assert info["success"], f"stopped {info['distance']:.2f} m from the goal: {info}"
    assert not info["collision"]
    assert policy.stats["plan"] > 0  # the potential field planned at least once
    # the episode-end metrics of both methods come with the final step
    assert {"bayes_fused", "ds_fused"} <= set(info["metrics"])


def test_policy_rejects_other_envs():
    with pytest.raises(ValueError, match="OfficeNavEnv"):
        sim.PotentialFieldPolicy(gym.make("CartPole-v1"))
