"""The autopilot: the paper's pipeline end to end (sense, fuse, plan, follow) in the office."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from sonarsift import sim


def _drive(env, policy, start, goal, seed):
    obs, _ = env.reset(seed=seed, options={"start": start, "goal": goal})
    info = {}
    for _ in range(env.unwrapped.max_steps):
        action = policy(obs)
        assert action.shape == (2,)
        assert np.all(np.abs(action) <= 1.0)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return info


# The full pipeline: SIFT on (stereo every 5th step) for both methods. With
# T_o = 0.6 in place of fusion.Mapper's default 0.9, the Bayes fused map
# shuts the office's doorways (see docs/env.md, Known limits). The Bayes run
# needs the policy's frontier fallback (checked by disabling it); the other
# fallbacks earn their place on random tasks (docs/env.md).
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


# ----------------------------------------------------------------- sonar guard
# A stand-in env with a hand-made scan and map, so the guard's geometry can be
# checked against distances worked out by hand: the chassis box spans
# x in [-0.2, 0.2], y in [-0.15, 0.15] (robot frame), the robot stands at the
# origin facing +x.

class _World:
    robot_footprint = (-0.2, 0.2, -0.15, 0.15)


class _GuardEnv:
    def __init__(self, ranges, angles, occupied=()):
        from sonarsift.fusion import GridSpec, SonarScan

        n = len(ranges)
        angles = np.asarray(angles, float)
        # Transducers on the chassis edge in the direction they face.
        poses = np.stack([0.2 * np.cos(angles), 0.15 * np.sin(angles), angles], axis=1)
        self.last_scan = SonarScan(
            ranges=np.asarray(ranges, float), poses=poses, aperture=np.radians(2.0),
            min_range=0.02, max_range=5.0, no_echo=np.zeros(n, bool), time=0.0)
        self.map_spec = GridSpec((-2.0, -2.0), 0.02, (200, 200))
        self._grid = np.zeros(self.map_spec.shape, np.float32)
        for x, y in occupied:
            r, c = self.map_spec.world_to_cell(x, y)
            self._grid[r, c] = 1.0
        self.world = _World()
        self.goal = np.array([1.5, 0.0])
        self.speed_limits = (0.5, 1.5)
        self.episode = 0
        self.robot_radius = 0.25
        self.unwrapped = self
        self.planned_path = None

    def current_map(self):
        return self._grid

    def low_map(self):
        return None  # nothing mapped under the ring

    def pose(self):
        return np.zeros(3)


def _guard(env, v, omega, **kw):
    return sim.PotentialFieldPolicy(env, **kw).guard_command(env.pose(), v, omega)


def test_guard_stops_forward_motion_into_a_close_echo():
    # An echo straight ahead 0.1 m beyond the front face (x = 0.3): driving at
    # 0.5 m/s for 0.3 s would cover 0.15 m, past it.
    env = _GuardEnv([0.1], [0.0])
    cmd = _guard(env, 0.5, 0.0)
    assert cmd is not None
    assert cmd[0] <= 0.0  # no forward motion
    # 0.05 m/s for 0.3 s ends 0.085 m from the echo, more than the margin.
    assert _guard(env, 0.05, 0.0) is None
    # Backing away from it is always allowed.
    assert _guard(env, -0.2, 0.0) is None


def test_guard_ignores_echoes_beside_the_swept_path():
    # An echo 0.2 m to the left of the left face (y = 0.35), abeam the robot:
    # 0.15 m straight ahead leaves it at x = -0.15, still 0.2 m from the face.
    env = _GuardEnv([0.2], [math.pi / 2])
    assert _guard(env, 0.5, 0.0) is None


def test_guard_backs_off_when_turning_would_swing_the_front_into_an_echo():
    # An echo 0.04 m ahead of the front face (x = 0.24). Turning in place at
    # 1.5 rad/s for 0.3 s (0.45 rad) brings it to x' = 0.24 cos 0.45 = 0.216,
    # 0.016 m from the face: under the 0.03 m margin, either way round.
    # Creeping ahead at a quarter of v_max (0.125 m/s) would close 0.0375 m of
    # the 0.04 m; backing off at that speed is what is left.
    env = _GuardEnv([0.04], [0.0])
    assert _guard(env, 0.0, 1.5) == pytest.approx((-0.125, 0.0))
    # 0.2 rad/s turns 0.06 rad: x' = 0.24 cos 0.06 = 0.2396, still clear.
    assert _guard(env, 0.0, 0.2) is None


def test_guard_reads_the_sonar_not_the_map():
    # No echo near (the only reading is far away), but the map has a cell
    # 0.05 m ahead of the front face: like a collision monitor, the guard
    # acts on the raw echoes; the mapped cell is the planner's to avoid.
    env = _GuardEnv([4.0], [math.pi], occupied=[(0.26, 0.0)])
    assert _guard(env, 0.5, 0.0) is None
    # The same map cell with a real echo at it: the guard stops.
    env = _GuardEnv([0.06], [0.0], occupied=[(0.26, 0.0)])
    assert _guard(env, 0.5, 0.0) is not None
    assert _guard(env, 0.5, 0.0, guard_margin=None) is None  # switched off


def test_guard_margin_and_horizon_are_checked():
    env = _GuardEnv([1.0], [0.0])
    with pytest.raises(ValueError, match="guard_margin"):
        sim.PotentialFieldPolicy(env, guard_margin=-0.1)
    with pytest.raises(ValueError, match="guard_horizon"):
        sim.PotentialFieldPolicy(env, guard_horizon=0.0)
