"""planner.GoalNavigator on synthetic worlds with an ideal range sensor (no MuJoCo).

The navigator sees only the map the sensor builds (unknown cells ½); the ground
truth scores: the goal must be reached on every task, the robot's centre never
within its half-width of an occupied cell. The worlds are built so that the
straight line, and the map the robot starts with, mislead it: the goal lies
behind a wall reached through a door far away, or past a dead-end pocket that
points at the goal.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from planner_helpers import blurred_door_world, ideal_sense, ring_scan, unicycle

from sonarsift.fusion import GridSpec
from sonarsift.planner import (
    ExploreConfig,
    FieldConfig,
    GoalNavigator,
    NavigatorConfig,
    PlannerConfig,
    PotentialField,
    clearance_grid,
)

RES = 0.1
BOX = (-0.2, 0.15, -0.15, 0.15)
HALF_WIDTH = 0.15
DT = 0.2
LIMITS = (0.5, 1.5)


def _walls(h, w):
    occ = np.zeros((h, w), bool)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    return occ


def _door_far_away(rng):
    """A wall across the floor with one 1 m door near one end; the goal is behind it."""
    occ = _walls(60, 80)
    occ[:, 40] = True
    top = bool(rng.integers(2))
    d0 = 45 if top else 5
    occ[d0:d0 + 10, 40] = False
    start = (1.0, 3.0, 0.0)
    goal = (6.5, float(rng.uniform(1.5, 4.5)))
    return occ, start, goal


def _dead_end(rng):
    """A pocket whose open side faces the start points at the goal; the way is round it."""
    occ = _walls(60, 90)
    y0 = int(rng.integers(20, 26))
    occ[y0:y0 + 16, 50] = True          # the pocket's back wall, between robot and goal
    occ[y0, 35:51] = True               # its two sides, open towards the start
    occ[y0 + 15, 35:51] = True
    start = (1.0, (y0 + 8) * RES, 0.0)
    goal = (7.5, (y0 + 8) * RES)
    return occ, start, goal


def _drive(truth, start, goal, steps=1500):
    spec = GridSpec((0.0, 0.0), RES, truth.shape)
    cfg = NavigatorConfig(planner=PlannerConfig(field=FieldConfig(robot_radius=0.25)))
    nav = GoalNavigator(spec, cfg, footprint=BOX)
    grid = np.full(spec.shape, 0.5, np.float32)
    seen = np.zeros(spec.shape, bool)
    clr = clearance_grid(truth, spec)
    pose = np.array(start, float)
    worst = math.inf
    for k in range(steps):
        ideal_sense(truth, spec, pose, grid, seen)
        if math.hypot(pose[0] - goal[0], pose[1] - goal[1]) < 0.3:
            return True, k, worst, nav
        v, w = nav.command(pose, grid, goal, speed_limits=LIMITS, unknown=~seen)
        for p in unicycle(pose, v, w, DT):
            r, c = spec.world_to_cell(p[0], p[1])
            worst = min(worst, clr[r, c])
    return False, steps, worst, nav


@pytest.mark.parametrize("world", [_door_far_away, _dead_end])
def test_reaches_goals_the_first_map_cuts_off(world):
    reached = 0
    for seed in range(4):
        truth, start, goal = world(np.random.default_rng(seed))
        ok, _, worst, nav = _drive(truth, start, goal)
        reached += ok
        assert worst >= HALF_WIDTH - RES / 2, (seed, worst)
    assert reached == 4, nav.stats


def test_goal_moves_reset_the_plan():
    truth, start, goal = _door_far_away(np.random.default_rng(0))
    spec = GridSpec((0.0, 0.0), RES, truth.shape)
    nav = GoalNavigator(spec)
    grid = np.where(truth, 0.95, 0.05).astype(np.float32)
    nav.command(start, grid, goal, speed_limits=LIMITS)
    first = nav.path.copy()
    nav.command(start, grid, (2.0, 1.0), speed_limits=LIMITS)
    assert np.hypot(*(nav.path[-1] - (2.0, 1.0))) <= PlannerConfig().tolerance
    assert not np.allclose(first[-1], nav.path[-1])


@pytest.mark.parametrize("bad", [dict(tight_factor=0.0), dict(replan_every=0),
                                 dict(fallbacks=("nope",)), dict(fallbacks="frontier"),
                                 dict(lookahead=-1.0), dict(planner="x")])
def test_config_is_checked(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        NavigatorConfig(**bad)


@pytest.mark.parametrize("bad", [dict(replan_every=0), dict(patience=1.0), dict(stuck_steps=True),
                                 dict(blacklist_resets=-1), dict(blacklist_resets=True),
                                 dict(progress=-0.1), dict(blacklist_radius=math.inf)])
@pytest.mark.parametrize("make", [lambda **kw: NavigatorConfig(**kw),
                                  lambda **kw: ExploreConfig(robot_radius=0.2, **kw)])
def test_the_shared_target_rules_are_checked_alike(make, bad):
    """Both drivers' configs refuse a bad shared field, naming their class and the field."""
    with pytest.raises(ValueError, match=rf"Config\.{next(iter(bad))} must be"):
        make(**bad)


def test_the_shared_target_rules_keep_each_configs_defaults():
    nav, ex = NavigatorConfig(), ExploreConfig(robot_radius=0.2)
    shared = ("replan_every", "patience", "progress", "stuck_steps", "blacklist_radius")
    assert [getattr(nav, k) for k in shared] == [10, 60, 0.2, 8, 0.5]
    assert [getattr(ex, k) for k in shared] == [10, 60, 0.2, 8, 0.5]
    assert (nav.blacklist_resets, ex.blacklist_resets) == (3, 10)
    cfg = NavigatorConfig(PlannerConfig(), 0.5, replan_every=3, lookahead=1.0, near=0.4,
                          blacklist_resets=0)
    assert (cfg.tight_factor, cfg.replan_every, cfg.lookahead, cfg.near,
            cfg.blacklist_resets) == (0.5, 3, 1.0, 0.4, 0)
    with pytest.raises(TypeError):  # past tight_factor the fields are keyword-only
        NavigatorConfig(PlannerConfig(), 0.5, 10)


@pytest.mark.parametrize(("progress", "given_up"), [(0.05, 0), (0.3, 1)])
def test_progress_sets_what_counts_as_getting_nearer_a_frontier(progress, given_up):
    """Closing 0.1 m a step is progress against 0.05 m, and none against 0.3 m."""
    nav = GoalNavigator(GridSpec((0.0, 0.0), RES, (10, 10)),
                        NavigatorConfig(patience=2, progress=progress))
    nav._frontier = (5.0, 0.0)
    for k in range(6):
        nav._track_frontier((0.1 * k, 0.0, 0.0))
    assert nav.stats["given_up"] == given_up


def _frontier_path_end(spec, grid, start, goal):
    """Where the first plan of a navigator (inflation 0.25 m) ends; it must be a frontier's."""
    nav = GoalNavigator(spec, NavigatorConfig(
        planner=PlannerConfig(field=FieldConfig(robot_radius=0.25))))
    nav.command(start, grid, goal, speed_limits=LIMITS)
    assert nav.source == "frontier"
    return nav.path[-1]


def test_an_unreachable_frontier_is_looked_at_from_the_nearest_reachable_cell():
    # The robot stands against a wall with the goal straight behind it; beyond
    # the wall a known-free strip borders the unknown: a frontier it cannot
    # reach; the only reachable frontier is a speck right beside the robot,
    # too near to be a target. The navigator must drive to a reachable cell
    # near the frontier it cannot reach.
    spec = GridSpec((0.0, 0.0), RES, (40, 60))
    grid = np.full(spec.shape, 0.05, np.float32)
    grid[:, 30] = 0.95                 # the wall
    grid[:, 36:] = 0.5                 # unknown beyond a known-free strip (cols 31-35)
    grid[[0, -1], :30] = 0.95
    grid[:, 0] = 0.95
    grid[19:21, 27:29] = 0.5           # a little unknown right beside the robot: too near to visit
    start = (2.6, 2.0, 0.0)
    end = _frontier_path_end(spec, grid, start, (4.5, 2.0))
    assert end[0] < 3.0  # on the robot's side of the wall
    assert math.hypot(end[0] - start[0], end[1] - start[1]) >= NavigatorConfig().near


def test_frontier_choice_with_only_too_near_and_unreachable_frontiers():
    # A reachable frontier cluster lying within `near` of the robot, and one
    # behind a wall: the choice must be a reachable cell looking at the second.
    spec = GridSpec((0.0, 0.0), RES, (40, 60))
    grid = np.full(spec.shape, 0.05, np.float32)
    grid[:, 30] = 0.95
    nav = GoalNavigator(spec)
    nav._goal = (2.95, 2.0)  # right behind the wall: no cell brings it nearer by `near`
    fld = PotentialField(grid, spec, FieldConfig(robot_radius=0.25))
    near = np.array([[20, 26], [21, 26]])       # 0.1 m from the robot, reachable
    behind = np.array([[r, 34] for r in range(10, 30)])  # beyond the wall
    target = nav._pick_frontier(fld, [near, behind], (2.6, 2.05))
    assert target is not None
    assert target[0] < 3.0
    assert math.hypot(target[0] - 2.6, target[1] - 2.05) >= nav.config.near


@pytest.mark.parametrize("side", [0, 1])
def test_a_shut_goal_is_sought_where_the_maps_barrier_is_weakest(side):
    """The map shuts the goal off behind a wall seen solid right across from the robot, with
    one stretch far away marked occupied only faintly (a doorway the cone's blur has
    closed). The navigator must go and look at the faint stretch, not at the solid wall
    nearest the goal in a straight line."""
    spec = GridSpec((0.0, 0.0), RES, (60, 60))
    grid = np.full(spec.shape, 0.05, np.float32)
    grid[[0, -1], :] = 0.97
    grid[:, [0, -1]] = 0.97
    grid[:, 30:32] = 0.97              # the wall, solid at the map's clamp
    rows = slice(48, 56) if side else slice(4, 12)
    grid[rows, 30:32] = 0.7            # the faint stretch: occupied on the map, weakly
    end = _frontier_path_end(spec, grid, (2.0, 3.0, 0.0), (4.5, 3.0))
    weak_y = 5.2 if side else 0.8
    assert end[0] < 3.0                # on the robot's side of the wall
    assert abs(end[1] - weak_y) < 0.6, (end, weak_y)


@pytest.mark.parametrize("door", [True, False])
@pytest.mark.parametrize("probe_range", [0.7, None])
def test_a_goal_past_a_blurred_barrier_is_reached_through_it_where_the_echoes_let(door,
                                                                                 probe_range):
    # The map holds the door (y 3.2-4.2 m) at P 0.7 whatever the robot sees;
    # the goal lies behind it. Once the robot has reached the cell nearest the
    # goal on the priced way, it drives through the barrier there, the guard
    # reading an ideal sonar ring on the ground truth: through a real door it
    # reaches the goal; where the truth has a wall it stops short of it.
    spec, grid, _ = blurred_door_world()
    grid[grid == 0.5] = 0.05                             # the second room seen free
    truth = np.zeros(spec.shape, bool)
    truth[[0, -1], :] = truth[:, [0, -1]] = True
    truth[:, 40] = True
    if door:
        truth[32:42, 40] = False
    cfg = NavigatorConfig(planner=PlannerConfig(field=FieldConfig(robot_radius=0.25)),
                          probe_range=probe_range)
    nav = GoalNavigator(spec, cfg, footprint=BOX)
    goal = (6.0, 3.0)
    pose = np.array((2.0, 1.0, 0.0))
    clr = clearance_grid(truth, spec)
    worst, far, reached = math.inf, -math.inf, False
    for _ in range(200):
        if math.hypot(pose[0] - goal[0], pose[1] - goal[1]) < 0.3:
            reached = True
            break
        v, w = nav.command(pose, grid, goal, speed_limits=LIMITS,
                           scan=ring_scan(truth, spec, pose))
        for p in unicycle(pose, v, w, DT):
            r, c = spec.world_to_cell(p[0], p[1])
            worst = min(worst, clr[r, c])
            far = max(far, p[0])
    assert worst >= HALF_WIDTH - RES / 2
    assert (nav.stats["probes"] >= 1) == (probe_range is not None), nav.stats
    assert reached == (door and probe_range is not None), (pose, nav.stats)
    if not reached:
        assert far < 4.0, far                            # never past the wall
