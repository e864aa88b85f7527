"""planner.FrontierExplorer on synthetic worlds with an ideal range sensor (no MuJoCo).

The robot is a unicycle integrated exactly; its sensor reveals every cell that
a ray from the robot reaches within ``SENSE`` metres (72 rays), marking the
first occupied cell it meets occupied and the cells before it free. The
explorer sees only that map; the ground truth only scores: every free cell
the robot can reach must end up observed, and the robot's centre must never
come within its half-width of an occupied cell.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from planner_helpers import ideal_sense, unicycle

from sonarsift.fusion import GridSpec
from sonarsift.planner import (
    ExploreConfig,
    FrontierExplorer,
    clearance_grid,
    free_for_robot,
    frontier_clusters,
    frontier_mask,
    reachable_component,
)

RES = 0.1
SENSE = 2.5
BOX = (-0.2, 0.15, -0.15, 0.15)  # chassis box in the base frame
HALF_WIDTH = 0.15
DT = 0.2
LIMITS = (0.5, 1.5)


def _rooms(rng: np.random.Generator) -> np.ndarray:
    """A 10 m x 6 m floor split into 2-4 rooms by walls with one 1 m door each."""
    h, w = 60, 100
    occ = np.zeros((h, w), bool)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    n = int(rng.integers(2, 5))
    xs = np.sort(rng.choice(np.arange(15, 85), size=n - 1, replace=False))
    for i, x in enumerate(xs):
        if i and x - xs[i - 1] < 12:
            continue
        occ[:, x] = True
        door = int(rng.integers(5, h - 15))
        occ[door:door + 10, x] = False
    # a pillar in the first room
    occ[28:31, 6:9] = True
    return occ


def _explore(truth, spec, start, steps=2500):
    grid = np.full(spec.shape, 0.5, np.float32)
    seen = np.zeros(spec.shape, bool)
    ex = FrontierExplorer(spec, ExploreConfig(robot_radius=0.25, tight_radius=0.2), BOX)
    pose = np.array(start, float)
    clr = clearance_grid(truth, spec)
    worst = math.inf
    for _ in range(steps):
        ideal_sense(truth, spec, pose, grid, seen, reach=SENSE)
        v, w = ex.command(pose, grid, ~seen, speed_limits=LIMITS)
        if ex.done:
            break
        for p in unicycle(pose, v, w, DT):
            r, c = spec.world_to_cell(p[0], p[1])
            worst = min(worst, clr[r, c])
    return ex, seen, worst


@pytest.mark.parametrize("seed", range(6))
def test_explores_every_reachable_room_without_touching_a_wall(seed):
    rng = np.random.default_rng(seed)
    truth = _rooms(rng)
    spec = GridSpec((0.0, 0.0), RES, truth.shape)
    start = (0.55, 0.55, 0.0)
    ex, seen, worst = _explore(truth, spec, start)
    assert ex.done, ex.stats
    reach = reachable_component(free_for_robot(truth, spec, HALF_WIDTH), spec, start[:2])
    assert seen[reach].mean() >= 0.99
    assert worst >= HALF_WIDTH - RES / 2  # the centre's cell keeps the half-width


def test_frontier_mask_is_known_free_next_to_unknown():
    grid = np.array([[0.1, 0.1, 0.5], [0.1, 0.9, 0.5], [0.1, 0.1, 0.1]], np.float32)
    unknown = np.array([[0, 0, 1], [0, 0, 1], [0, 0, 0]], bool)
    got = frontier_mask(grid, unknown, free_threshold=0.45)
    want = np.array([[0, 1, 0], [0, 0, 0], [0, 1, 1]], bool)  # the 0.9 cell is no frontier
    np.testing.assert_array_equal(got, want)


def test_small_frontier_clusters_are_dropped():
    spec = GridSpec((0.0, 0.0), 0.1, (10, 10))
    front = np.zeros((10, 10), bool)
    front[0, 0] = True  # one cell: diagonal 0.14 m
    front[5, 2:8] = True  # six cells: 0.61 m
    cl = frontier_clusters(front, spec, 0.3)
    assert len(cl) == 1
    assert len(cl[0]) == 6


def test_nothing_left_to_explore_ends_at_once():
    truth = np.zeros((20, 20), bool)
    truth[[0, -1], :] = truth[:, [0, -1]] = True
    spec = GridSpec((0.0, 0.0), 0.1, truth.shape)
    grid = np.where(truth, 0.95, 0.05).astype(np.float32)
    ex = FrontierExplorer(spec, ExploreConfig(robot_radius=0.2), BOX)
    assert ex.command((1.0, 1.0, 0.0), grid, np.zeros_like(truth), speed_limits=LIMITS) == (0, 0)
    assert ex.done


@pytest.mark.parametrize("bad", [dict(robot_radius=-1.0), dict(robot_radius=0.2, patience=0),
                                 dict(robot_radius=0.2, free_threshold=0.7),
                                 dict(robot_radius=0.2, tight_radius=math.inf)])
def test_config_is_checked(bad):
    with pytest.raises(ValueError, match="ExploreConfig"):
        ExploreConfig(**bad)


@pytest.mark.parametrize("bad", [dict(reach_distance=-0.1), dict(reach_distance="0.3"),
                                 dict(min_frontier=math.nan), dict(tight_radius=-0.1),
                                 dict(blacklist_resets=-1), dict(replan_every=True)])
def test_each_bad_field_is_named(bad):
    with pytest.raises(ValueError, match=f"ExploreConfig.{next(iter(bad))}"):
        ExploreConfig(robot_radius=0.2, **bad)


def test_config_keywords_and_positions():
    cfg = ExploreConfig(0.3, 0.2, 0.7, 0.4, 0.5, replan_every=4, patience=9, progress=0.1,
                        stuck_steps=2, blacklist_radius=0.8, blacklist_resets=np.int64(1),
                        reach_distance=0.25)
    assert (cfg.robot_radius, cfg.tight_radius, cfg.obstacle_threshold, cfg.free_threshold,
            cfg.min_frontier) == (0.3, 0.2, 0.7, 0.4, 0.5)
    assert (cfg.replan_every, cfg.patience, cfg.progress, cfg.stuck_steps, cfg.blacklist_radius,
            cfg.blacklist_resets, cfg.reach_distance) == (4, 9, 0.1, 2, 0.8, 1, 0.25)
    assert type(cfg.blacklist_resets) is int
    # Past min_frontier the fields are keyword-only: a sixth positional value is refused
    # rather than landing in another field.
    with pytest.raises(TypeError):
        ExploreConfig(0.3, 0.2, 0.7, 0.4, 0.5, 10)


def test_a_frontier_that_looking_cannot_resolve_is_visited_once_not_circled():
    # A 6 m x 4 m room whose 1 m x 1 m patch in the middle the sensor can
    # never reveal (a glass table, a hole in the floor map): its edge stays a
    # frontier however close the robot comes. Once the robot has been there
    # and looked, the explorer must move on and finish, not pick the next
    # cell of the same edge for ever.
    truth = np.zeros((40, 60), bool)
    truth[[0, -1], :] = truth[:, [0, -1]] = True
    spec = GridSpec((0.0, 0.0), RES, truth.shape)
    dark = np.zeros_like(truth)
    dark[15:25, 25:35] = True
    grid = np.full(spec.shape, 0.5, np.float32)
    seen = np.zeros(spec.shape, bool)
    ex = FrontierExplorer(spec, ExploreConfig(robot_radius=0.25, tight_radius=0.2), BOX)
    pose = np.array((0.55, 0.55, 0.0))
    for _ in range(3000):
        ideal_sense(truth, spec, pose, grid, seen, reach=SENSE)
        seen[dark], grid[dark] = False, 0.5
        v, w = ex.command(pose, grid, ~seen, speed_limits=LIMITS)
        if ex.done:
            break
        for _ in unicycle(pose, v, w, DT):
            pass
    assert ex.done, ex.stats
    reach = reachable_component(free_for_robot(truth, spec, HALF_WIDTH), spec, (0.55, 0.55))
    assert seen[reach & ~dark].mean() >= 0.99


def test_a_run_of_guard_vetoes_makes_a_new_plan_and_keeps_the_frontier():
    """An echo 0.04 m before the nose vetoes every command but backing off; the robot is
    held where it stands (a desk the guard keeps backing away from). After ``stuck_steps``
    vetoes the explorer plans again; it must not blacklist the frontier it was going to,
    which nothing says is wrong (only ``patience`` gives a target up)."""
    from sonarsift.fusion import SonarScan

    spec = GridSpec((-1.0, -2.0), RES, (40, 60))
    grid = np.full(spec.shape, 0.05, np.float32)
    grid[[0, -1], :] = grid[:, [0, -1]] = 0.95
    unknown = np.zeros(spec.shape, bool)
    unknown[1:-1, 35:-1] = True                     # x > 2.5 m: not seen yet
    grid[unknown] = 0.5
    cfg = ExploreConfig(robot_radius=0.25, tight_radius=0.2)
    ex = FrontierExplorer(spec, cfg, BOX)
    pose = np.array((0.0, 0.0, 0.0))
    scan = SonarScan(ranges=np.array([0.04]), poses=np.array([[0.15, 0.0, 0.0]]),
                     aperture=math.radians(2.0), min_range=0.02, max_range=5.0,
                     no_echo=np.array([False]))
    ex.command(pose, grid, unknown, speed_limits=LIMITS)      # plan, no echo yet
    first = ex.target
    assert first is not None
    assert first[0] > 2.0
    for _ in range(2 * cfg.stuck_steps + 2):
        v, _w = ex.command(pose, grid, unknown, speed_limits=LIMITS, scan=scan)
        assert v <= 0.0                                       # the guard holds the nose back
    assert ex.stats["guard"] >= 2 * cfg.stuck_steps
    assert ex.stats["blacklisted"] == 0, ex.stats
    assert ex.target is not None
    assert math.dist(ex.target, first) <= cfg.blacklist_radius
