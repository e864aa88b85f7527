import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.planner import FollowerConfig, PathFollower


def simulate(follower, pose, dt=0.05, t_max=120.0):
    """Integrate a unicycle exactly (arcs) under the follower's commands."""
    x, y, th = pose
    cfg = follower.config
    poses, cmds = [], []
    for _ in range(int(t_max / dt)):
        v, w = follower.command((x, y, th))
        cmds.append((v, w))
        if follower.reached:
            break
        if abs(w) < 1e-9:
            x += v * dt * math.cos(th)
            y += v * dt * math.sin(th)
        else:
            x += v / w * (math.sin(th + w * dt) - math.sin(th))
            y -= v / w * (math.cos(th + w * dt) - math.cos(th))
        th += w * dt
        poses.append((x, y, th))
    cmds = np.array(cmds)
    assert np.all(np.abs(cmds[:, 0]) <= cfg.max_v + 1e-12)
    assert np.all(np.abs(cmds[:, 1]) <= cfg.max_omega + 1e-12)
    assert np.all(cmds[:, 0] >= 0)
    return np.array(poses), cmds


def cross_track(points, path):
    dense = np.vstack(
        [np.linspace(a, b, 20, endpoint=False) for a, b in itertools.pairwise(path)] + [path[-1:]]
    )
    return np.hypot(
        points[:, None, 0] - dense[None, :, 0], points[:, None, 1] - dense[None, :, 1]
    ).min(1)


def test_follows_curved_path_to_goal():
    # A quarter circle of radius 2 m then a straight leg.
    t = np.linspace(0, math.pi / 2, 40)
    arc = np.column_stack([2 * np.sin(t), 2 - 2 * np.cos(t)])
    path = np.vstack([arc, [[2.0, 2.0 + s] for s in np.linspace(0.1, 2.0, 20)]])
    cfg = FollowerConfig(lookahead=0.4, max_v=0.5, max_omega=1.0, goal_tolerance=0.1)
    fol = PathFollower(path, cfg)
    poses, _ = simulate(fol, (0.0, 0.0, 0.0))
    assert fol.reached
    assert np.hypot(*(poses[-1, :2] - path[-1])) <= cfg.goal_tolerance + cfg.max_v * 0.05
    assert cross_track(poses[:, :2], path).max() < 0.15
    assert fol.command(poses[-1]) == (0.0, 0.0)


def test_turns_in_place_when_facing_away():
    fol = PathFollower([[0.0, 0.0], [2.0, 0.0]], FollowerConfig(turn_in_place=1.0))
    v, w = fol.command((0.0, 0.0, math.pi))  # facing backwards
    assert v == 0.0
    assert w != 0.0
    poses, _ = simulate(fol, (0.0, 0.0, math.pi))
    assert fol.reached
    assert poses[:, 0].min() > -0.2  # it turned before driving


@settings(max_examples=20, deadline=None)
@given(
    gx=st.floats(-4, 4),
    gy=st.floats(-4, 4),
    th=st.floats(-math.pi, math.pi),
)
def test_reaches_any_goal_from_any_heading(gx, gy, th):
    path = np.array([[0.0, 0.0], [gx / 2, gy / 2 + 0.5], [gx, gy]])
    fol = PathFollower(path)
    simulate(fol, (0.0, 0.0, th), t_max=200.0)
    assert fol.reached


def test_reset_and_bad_inputs():
    fol = PathFollower([[0.0, 0.0], [1.0, 0.0]])
    simulate(fol, (0.0, 0.0, 0.0))
    assert fol.reached
    fol.reset([[1.0, 0.0], [1.0, 1.0]])
    assert not fol.reached
    assert fol.command((1.0, 0.0, math.pi / 2))[0] > 0
    with pytest.raises(ValueError, match="path"):
        PathFollower(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="NaN"):
        PathFollower([[0.0, np.nan]])
    with pytest.raises(ValueError, match="pose"):
        fol.command((0.0, 0.0))
    with pytest.raises(ValueError, match="max_v"):
        FollowerConfig(max_v=0.0)
    with pytest.raises(ValueError, match="lookahead"):
        FollowerConfig(lookahead=-1.0)


def test_sub_nanometre_segment():
    # Found by hypothesis: a segment of 4e-219 m made L² underflow to 0 (NaN).
    path = np.array([[0.0, 0.0], [3.6e-219, 1.0], [7.3e-219, 1.0]])
    fol = PathFollower(path)
    v, w = fol.command((0.0, 0.0, 0.0))
    assert math.isfinite(v)
    assert math.isfinite(w)
    simulate(fol, (0.0, 0.0, 0.0))
    assert fol.reached


def _polyline_distance(points, path):
    """Exact distance of each point from the polyline ``path``."""
    a, b = path[:-1], path[1:]
    d = b - a
    L2 = (d**2).sum(1).clip(1e-18)
    t = (((points[:, None, :] - a[None]) * d[None]).sum(-1) / L2).clip(0.0, 1.0)
    q = a[None] + t[..., None] * d[None]
    return np.hypot(*(points[:, None, :] - q).transpose(2, 0, 1)).min(1)


def _random_polylines(n, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        pts, th = [np.zeros(2)], 0.0
        for i in range(int(rng.integers(2, 5))):
            if i:
                th += rng.uniform(-2.6, 2.6)  # turns up to 150 degrees
            pts.append(pts[-1] + rng.uniform(0.5, 2.5) * np.array([math.cos(th), math.sin(th)]))
        path = np.array(pts)
        if np.hypot(*path[-1]) > 0.5:  # the goal is not where the robot starts
            out.append(path)
    return out


@pytest.mark.parametrize("tol", [0.0125, 0.025])
def test_a_corner_tolerance_keeps_the_robot_near_the_path_at_every_corner(tol):
    # Each arc keeps the tolerance from where the robot is; the next starts
    # from where the last left it, so the bound is about twice the tolerance
    # (plus part of one integration step, 0.025 m at full speed).
    worst = []
    for path in _random_polylines(40, seed=7):
        fol = PathFollower(path, FollowerConfig(corner_tolerance=tol))
        poses, _ = simulate(fol, (0.0, 0.0, 0.0))
        assert fol.reached
        worst.append(_polyline_distance(poses[:, :2], path).max())
    assert max(worst) <= 2 * tol + 0.01


def test_plain_pure_pursuit_cuts_those_corners():
    # The same paths without the tolerance: the look-ahead cuts corners by
    # far more than the bound above, on nearly every path.
    worst = []
    for path in _random_polylines(40, seed=7):
        fol = PathFollower(path, FollowerConfig())
        poses, _ = simulate(fol, (0.0, 0.0, 0.0))
        worst.append(_polyline_distance(poses[:, :2], path).max())
    assert np.mean(np.array(worst) > 2 * 0.025 + 0.01) >= 0.9


@pytest.mark.parametrize("bad", [0.0, -0.1, math.nan, math.inf, True])
def test_corner_tolerance_is_checked(bad):
    with pytest.raises(ValueError, match="corner_tolerance"):
        FollowerConfig(corner_tolerance=bad)
