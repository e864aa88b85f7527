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
from hypothesis import given, settings
from hypothesis import strategies as st
from planner_helpers import blurred_door_world, ideal_sense, ring_scan, unicycle

from sonarsift.fusion import GridSpec
from sonarsift.planner import (
    ExploreConfig,
    FrontierExplorer,
    Retrace,
    clearance_grid,
    footprint_distances,
    free_for_robot,
    frontier_clusters,
    frontier_mask,
    reachable_component,
    unresolved_barriers,
)
from sonarsift.planner.explore import approach_cell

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


def _drive(ex, truth, spec, pose, grid, seen, *, reach=SENSE, steps=2500):
    """Sense ideally, command, move, until done or ``steps``; the worst clearance of the centre."""
    clr = clearance_grid(truth, spec)
    worst = math.inf
    for _ in range(steps):
        ideal_sense(truth, spec, pose, grid, seen, reach=reach)
        v, w = ex.command(pose, grid, ~seen, speed_limits=LIMITS)
        if ex.done:
            break
        for p in unicycle(pose, v, w, DT):
            r, c = spec.world_to_cell(p[0], p[1])
            worst = min(worst, clr[r, c])
    return worst


def _explore(truth, spec, start, steps=2500):
    grid = np.full(spec.shape, 0.5, np.float32)
    seen = np.zeros(spec.shape, bool)
    ex = FrontierExplorer(spec, ExploreConfig(robot_radius=0.25, tight_radius=0.2), BOX)
    worst = _drive(ex, truth, spec, np.array(start, float), grid, seen, steps=steps)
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


APERTURE = math.radians(25.0)


def _cone_sense(truth, spec, pose, logodds, seen, *, reach=4.0, beams=16,
                aperture=APERTURE, sub=11):
    """A ring of wide-cone range sensors, mapped by log-odds (clamped, so cells stay revisable).

    Each cone reports its nearest echo over ``sub`` rays spread across its
    aperture. The cells its rays cross before the echo are freed (−0.4) and
    the whole arc at the echo's range is marked occupied (+0.9): from afar
    the arc of one jamb spans a doorway, as a real sonar's does.
    """
    a = pose[2] + np.repeat(np.arange(beams) * 2 * math.pi / beams, sub) \
        + np.tile(np.linspace(-aperture / 2, aperture / 2, sub), beams)
    t = np.arange(0.0, reach, spec.resolution / 3)
    xs = pose[0] + np.cos(a)[:, None] * t
    ys = pose[1] + np.sin(a)[:, None] * t
    r, c = spec.world_to_cell(xs, ys, check=False)
    inside = spec.in_bounds(r, c)
    r, c = np.where(inside, r, 0), np.where(inside, c, 0)
    hit = truth[r, c] & inside
    first = np.where(hit.any(axis=1), t[np.argmax(hit, axis=1)], np.inf)
    echo = np.repeat(first.reshape(beams, sub).min(axis=1), sub)[:, None]
    free = inside & (t[None] < echo - spec.resolution)
    arc = inside & (np.abs(t[None] - echo) <= spec.resolution / 2)
    occ_cells = np.unique(r[arc] * spec.shape[1] + c[arc])
    free_cells = np.setdiff1d(np.unique(r[free] * spec.shape[1] + c[free]), occ_cells)
    flat = logodds.reshape(-1)
    flat[free_cells] -= 0.4
    flat[occ_cells] += 0.9
    np.clip(flat, -2.0, 2.0, out=flat)
    seen.reshape(-1)[np.concatenate([free_cells, occ_cells])] = True


def _two_rooms(rng):
    """A 9 m x 5 m floor, a wall at x = 5 m with one 1 m door at a random height."""
    truth = np.zeros((50, 90), bool)
    truth[[0, -1], :] = truth[:, [0, -1]] = True
    truth[:, 50] = True
    door = int(rng.integers(8, 32))
    truth[door:door + 10, 50] = False
    return truth


def _cone_explore(truth, spec, start, resolve_range, steps=3000):
    logodds = np.zeros(spec.shape)
    seen = np.zeros(spec.shape, bool)
    cfg = ExploreConfig(robot_radius=0.25, tight_radius=0.2, resolve_range=resolve_range)
    ex = FrontierExplorer(spec, cfg, BOX)
    pose = np.array(start, float)
    for _ in range(steps):
        _cone_sense(truth, spec, pose, logodds, seen)
        grid = (1.0 / (1.0 + np.exp(-logodds))).astype(np.float32)
        v, w = ex.command(pose, grid, ~seen, speed_limits=LIMITS)
        if ex.done:
            break
        for _ in unicycle(pose, v, w, DT):
            pass
    reach = reachable_component(free_for_robot(truth, spec, HALF_WIDTH), spec, start[:2])
    far_room = reach & (spec.cell_centres()[0] > 5.1)
    return ex, seen[far_room].mean()


@pytest.mark.parametrize("seed", range(4))
def test_a_doorway_a_wide_cone_closed_from_afar_is_looked_at_from_close_up(seed):
    # A 25° cone's echo arc is wider than the 1 m door from farther than
    # 2.3 m, so seen from the first room's far end the door maps shut and the
    # second room stays unknown behind it: believing the map, exploration
    # ends there. With resolve_range (the 0.3 m chassis' 0.68 m) the robot
    # goes to look at the barrier next to the unknown from close up, where
    # the cone fits through the door, and explores the second room.
    truth = _two_rooms(np.random.default_rng(seed))
    spec = GridSpec((0.0, 0.0), RES, truth.shape)
    start = (1.0, 2.5, 0.0)
    width = BOX[3] - BOX[2]
    ex, far = _cone_explore(truth, spec, start, width / (2 * math.tan(APERTURE / 2)))
    assert ex.done, ex.stats
    assert far >= 0.95
    blind, far_blind = _cone_explore(truth, spec, start, None)
    assert blind.done
    assert far_blind < 0.5  # the premise: without the closer look the room is missed


def test_unresolved_barriers_reach_depth_into_a_barrier_next_to_a_roomy_unknown():
    spec = GridSpec((0.0, 0.0), 0.1, (30, 30))
    grid = np.full(spec.shape, 0.1, np.float32)
    unknown = np.zeros(spec.shape, bool)
    unknown[:, 20:] = True                 # a 1 m wide unseen room
    grid[unknown] = 0.5
    grid[:, 15:20] = 0.9                   # a 0.5 m barrier before it
    grid[:, 3:8] = 0.9                     # a wall whose unseen inside is one cell wide
    unknown[:, 5] = True
    grid[:, 5] = 0.5
    got = unresolved_barriers(grid, unknown, spec, free_threshold=0.45, depth=0.3, room=0.2)
    want = np.zeros(spec.shape, bool)
    want[:, 17:20] = True                  # three steps into the barrier; the thin wall not
    np.testing.assert_array_equal(got, want)
    # A grey cell (not known free) is a barrier too; a known-free one stops the walk.
    grid[:, 17] = 0.05
    got = unresolved_barriers(grid, unknown, spec, free_threshold=0.45, depth=0.3, room=0.2)
    np.testing.assert_array_equal(got, want & (np.arange(30) >= 18)[None, :])
    with pytest.raises(ValueError, match="shape"):
        unresolved_barriers(grid[:-1], unknown, spec, free_threshold=0.45, depth=0.3, room=0.2)


def test_a_target_picked_again_a_cell_off_keeps_its_patience():
    """A robot held still while each plan picks its target a cell off (the map shifts)
    must still give the target up after ``patience`` steps: restarting the count on
    every plan kept a robot in front of one corner for 480 s of a survey."""
    spec = GridSpec((-1.0, -2.0), RES, (40, 60))
    grid = np.full(spec.shape, 0.05, np.float32)
    grid[[0, -1], :] = grid[:, [0, -1]] = 0.95
    unknown = np.zeros(spec.shape, bool)
    unknown[1:-1, 35:-1] = True
    grid[unknown] = 0.5
    cfg = ExploreConfig(robot_radius=0.25, tight_radius=0.2, replan_every=2, patience=12)

    class Jittery(FrontierExplorer):
        k = 0

        def _nearest_frontier(self, fld, dist, clusters, start, **kw):
            self.k += 1
            return 2.0, 0.1 * (self.k % 2), None

    ex = Jittery(spec, cfg, BOX)
    pose = np.array((0.0, 0.0, 0.0))
    for _ in range(cfg.patience + 2 * cfg.replan_every):
        ex.command(pose, grid, unknown, speed_limits=LIMITS)
    assert ex.stats["blacklisted"] >= 1, ex.stats


def test_an_approach_cell_must_lie_within_max_gap_of_the_frontier():
    # A frontier 6 m away in a straight line from where the robot stands, and
    # 0.3 m from a cell it can reach by driving 9 m round. Gap plus distance
    # driven prefers standing still (6 < 9.3); a look from 6 m tells nothing,
    # so with max_gap the near cell wins, and with nothing near, none.
    spec = GridSpec((0.0, 0.0), 0.1, (100, 100))
    clusters = [np.array([[50, 60], [50, 61]])]
    fx, fy = spec.cell_to_world(50, 60)
    xs = np.array([fx - 6.0, fx, fx + 5.0])
    ys = np.array([fy, fy - 0.3, fy])
    driven = np.array([0.0, 9.0, 3.0])
    assert approach_cell(xs, ys, driven, clusters, spec)[0] == 0
    assert approach_cell(xs, ys, driven, clusters, spec, max_gap=0.85) == (1, 0)
    assert approach_cell(xs[[0, 2]], ys[[0, 2]], driven[[0, 2]], clusters, spec,
                         max_gap=0.85) is None


def test_with_resolve_range_the_robot_looks_all_round_once_before_it_finishes():
    truth = np.zeros((20, 20), bool)
    truth[[0, -1], :] = truth[:, [0, -1]] = True
    spec = GridSpec((0.0, 0.0), RES, truth.shape)
    grid = np.where(truth, 0.95, 0.05).astype(np.float32)
    nothing = np.zeros_like(truth)
    assert FrontierExplorer(spec, ExploreConfig(robot_radius=0.2), BOX).command(
        (1.0, 1.0, 0.0), grid, nothing, speed_limits=LIMITS) == (0, 0)
    ex = FrontierExplorer(spec, ExploreConfig(robot_radius=0.2, resolve_range=0.7), BOX)
    pose = np.array((1.0, 1.0, 0.0))
    steps = 0
    while steps < 100:
        v, w = ex.command(pose, grid, nothing, speed_limits=LIMITS)
        if ex.done:
            break
        assert v == 0.0
        assert w == LIMITS[1]
        pose[2] += w * DT
        steps += 1
    assert ex.done
    assert steps == math.ceil(2 * math.pi / (LIMITS[1] * DT))  # one full turn, then done
    # A second stop within resolve_range of the first does not turn again.
    ex.done = False
    assert ex.command((1.3, 1.0, 0.0), grid, nothing, speed_limits=LIMITS) == (0, 0)
    assert ex.done


def test_a_door_the_robot_drove_through_stays_open_to_it_whatever_the_blur():
    # Two rooms joined by a 0.6 m door; the robot drove from the second room
    # into the first through it. Blur then narrows the door on the map to
    # 0.3 m, too narrow for either inflation; the second room still holds an
    # unknown corner. The driven track keeps the way back open.
    spec = GridSpec((0.0, 0.0), RES, (40, 80))
    grid = np.full(spec.shape, 0.05, np.float32)
    grid[[0, -1], :] = grid[:, [0, -1]] = 0.95
    grid[:, 40] = 0.95
    grid[17:23, 40] = 0.05                       # the door, rows 17-22
    unknown = np.zeros(spec.shape, bool)
    unknown[30:39, 70:79] = True                 # a corner of the second room unseen
    grid[unknown] = 0.5
    cfg = ExploreConfig(robot_radius=0.25, tight_radius=0.2)
    ex = FrontierExplorer(spec, cfg, BOX)
    for x in np.arange(6.0, 2.0, -0.1):          # the drive through the door
        ex._trace(np.array((x, 2.0, math.pi)))
    grid[17:19, 40] = grid[21:23, 40] = 0.9      # blur: 0.3 m of door left
    ex.command((2.0, 2.0, math.pi), grid, unknown, speed_limits=LIMITS)
    assert not ex.done
    assert ex.target is not None
    assert ex.target[0] > 4.1, ex.target
    fresh = FrontierExplorer(spec, cfg, BOX)
    fresh.command((2.0, 2.0, math.pi), grid, unknown, speed_limits=LIMITS)
    assert fresh.target is None or fresh.target[0] < 4.0  # the premise: the map alone shuts it


def test_a_frontier_past_a_blurred_door_is_looked_at_from_the_door():
    # No frontier is reachable, and none lies within resolve_range of a
    # reachable cell. The way to it is priced through the map: through the
    # wall right in front of the robot (P 0.95) it costs more than the detour
    # to the blurred door (P 0.7), so the robot drives to the door's free
    # side, not to the nearest point of the wall, and arrives facing it.
    spec, grid, unknown = blurred_door_world()
    cfg = ExploreConfig(robot_radius=0.25, tight_radius=0.2, resolve_range=0.7)
    ex = FrontierExplorer(spec, cfg, BOX)
    pose = np.array((2.0, 1.0, 0.0))
    ex.command(pose, grid, unknown, speed_limits=LIMITS)
    assert ex.target is not None
    assert not ex.done
    tx, ty = ex.target
    # Beside the door (within a robot radius of its span), not in front of the robot.
    assert 3.2 - cfg.robot_radius <= ty <= 4.2 + cfg.robot_radius, ex.target
    assert 4.0 - cfg.robot_radius - 0.3 <= tx < 4.0, ex.target
    for _ in range(400):
        if ex.target is None or math.dist(ex.target, (tx, ty)) > cfg.blacklist_radius:
            break
        v, w = ex.command(pose, grid, unknown, speed_limits=LIMITS)
        for _ in unicycle(pose, v, w, DT):
            pass
    assert math.dist(pose[:2], (tx, ty)) <= cfg.reach_distance + 0.2, pose
    door = math.atan2(3.7 - pose[1], 4.0 - pose[0])
    assert abs(math.remainder(pose[2] - door, math.tau)) < math.radians(60), pose
    # The premise: without the priced way, nothing is within resolve_range
    # of the frontier, and exploration ends where the robot stands.
    blind = FrontierExplorer(spec, cfg, BOX)
    blind._cross_to_frontier = lambda *a: None
    pose = np.array((2.0, 1.0, 0.0))
    for _ in range(100):
        v, w = blind.command(pose, grid, unknown, speed_limits=LIMITS)
        for _ in unicycle(pose, v, w, DT):
            pass
    assert blind.done
    assert math.dist(pose[:2], (2.0, 1.0)) < 0.1


def _notch():
    """A 6 m x 5 m room, and in its top wall a notch 0.65 m wide and 0.4 m deep (x 2.6-3.25 m).

    A robot that drove up beside the notch's west wall and turned into it
    on an arc (``_into_notch``) faces across it, east: the notch's top and
    east walls lie 0.2 m from its centre, nearer than its circumscribed
    radius (0.25 m) plus the guard's margin, so it cannot turn there, and
    creeping ahead or backing off moves it only along the notch.
    """
    spec = GridSpec((0.0, 0.0), 0.05, (120, 120))
    X, Y = spec.cell_centres()
    truth = (X < 0.05) | (X > 5.95) | (Y < 0.05) | (Y > 5.0)
    truth &= ~((X > 2.5) & (X < 3.3) & (Y > 4.9) & (Y < 5.45))
    return spec, truth


def _into_notch():
    """The drive in: north along x = 2.8 m, then a quarter circle (0.25 m) to (3.05, 5.2), east."""
    line = [(2.8, y, math.pi / 2) for y in np.arange(2.5, 4.95, 0.05)]
    arc = [(3.05 - 0.25 * math.cos(a), 4.95 + 0.25 * math.sin(a), math.pi / 2 - a)
           for a in np.linspace(0.0, math.pi / 2, 16)]
    return np.array(line + arc)


@pytest.mark.parametrize("backtrack", [3.0, None])
def test_a_notch_too_tight_to_turn_in_is_backed_out_of_over_the_track(backtrack):
    # The robot drove into the notch on an arc and faces across it; the room
    # still has unseen corners. Every way out begins with a turn the guard
    # vetoes (the map within 1 m stands in for a scan), and creeping ahead or
    # backing off leaves it in the notch. Backing out over its own track, the
    # arc undone, gets it to where it can turn, and it explores the rest.
    spec, truth = _notch()
    occ_xy = np.stack(spec.cell_to_world(*np.nonzero(truth)), axis=1)
    drive = _into_notch()
    gaps = [footprint_distances(occ_xy, p, BOX).min() - spec.resolution / 2 for p in drive]
    assert min(gaps) >= 0.04                             # the drive in was a legal one
    grid = np.full(spec.shape, 0.5, np.float32)
    seen = np.zeros(spec.shape, bool)
    cfg = ExploreConfig(robot_radius=0.25, tight_radius=0.2, backtrack=backtrack)
    ex = FrontierExplorer(spec, cfg, BOX)
    for p in drive:
        ideal_sense(truth, spec, p, grid, seen, reach=1.5)
        ex.command(p, grid, ~seen, speed_limits=LIMITS)
    pose = drive[-1].copy()
    worst = _drive(ex, truth, spec, pose, grid, seen, reach=1.5, steps=600)
    reach = reachable_component(free_for_robot(truth, spec, HALF_WIDTH), spec, (3.0, 2.0))
    if backtrack is None:
        # The premise: without the retrace the robot never gets out.
        assert pose[1] > 4.9, pose
        assert seen[reach].mean() < 0.9
        return
    assert ex.stats["retraces"] >= 1, ex.stats
    assert ex.done, (ex.stats, pose)
    assert seen[reach].mean() >= 0.99
    assert worst >= HALF_WIDTH - spec.resolution / 2


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 0.4), st.floats(-1.2, 1.2)), min_size=1, max_size=8))
def test_a_retrace_undoes_a_motion_and_stays_on_its_track(legs):
    # A unicycle drives legs of (v, ω), each for 1 s, the poses kept every
    # 2.5 cm or 0.08 rad; retracing them must bring it back to where it
    # started, heading included, never straying from the driven track.
    pose = np.array((0.0, 0.0, 0.3))
    kept = [pose.copy()]
    track = [pose[:2].copy()]
    for v, w in legs:
        for _ in range(5):
            for p in unicycle(pose, v, w, DT, substeps=8):
                track.append(p[:2].copy())
                last = kept[-1]
                if math.dist(p[:2], last[:2]) >= 0.025 or \
                        abs(math.remainder(p[2] - last[2], math.tau)) * 0.3 >= 0.025:
                    kept.append(p.copy())
    kept.append(pose.copy())
    rt = Retrace(np.array(kept[::-1]), max_v=0.2, max_omega=1.5, tolerance=0.025, lever=0.3)
    track = np.array(track)
    far = 0.0
    for _ in range(2000):
        v, w = rt.command(pose)
        if rt.reached:
            break
        assert v <= 0.025 * Retrace.K_V + 1e-12               # reverse gear (at most a nudge)
        for p in unicycle(pose, v, w, DT, substeps=8):
            far = max(far, np.hypot(*(track - p[:2]).T).min())
    assert rt.reached
    assert math.dist(pose[:2], kept[0][:2]) <= 0.05
    assert abs(math.remainder(pose[2] - kept[0][2], math.tau)) <= 0.1
    assert far <= 0.05


def test_retrace_refuses_bad_input():
    for bad in (np.zeros((0, 3)), np.zeros((3, 2)), [[0.0, np.nan, 0.0]]):
        with pytest.raises(ValueError, match="poses"):
            Retrace(bad, max_v=0.2, max_omega=1.0, tolerance=0.02)
    for kw in ({"max_v": 0.0}, {"max_omega": -1.0}, {"tolerance": math.inf}, {"lever": True}):
        args = {"max_v": 0.2, "max_omega": 1.0, "tolerance": 0.02, **kw}
        with pytest.raises(ValueError, match=next(iter(kw))):
            Retrace([[0.0, 0.0, 0.0]], **args)
    with pytest.raises(ValueError, match="pose"):
        Retrace([[0.0, 0.0, 0.0]], max_v=0.2, max_omega=1.0, tolerance=0.02).command((0, 0))


@pytest.mark.parametrize("door", [True, False])
@pytest.mark.parametrize("probe", [True, False])
def test_a_blurred_barrier_is_driven_through_only_where_the_echoes_let_the_robot(door, probe):
    # The map holds the door (y 3.2-4.2 m) at P 0.7, whatever the robot sees,
    # as jamb blur that close-up readings through the doorway never clear.
    # Having looked at it from its free side, the robot drives through along
    # the priced way, the guard reading an ideal sonar ring on the ground
    # truth: through the real door it gets into the second room; where the
    # truth has a wall instead it is stopped before touching it.
    spec, grid, unknown = blurred_door_world()
    truth = np.zeros(spec.shape, bool)
    truth[[0, -1], :] = truth[:, [0, -1]] = True
    truth[:, 40] = True
    if door:
        truth[32:42, 40] = False
    cfg = ExploreConfig(robot_radius=0.25, tight_radius=0.2, resolve_range=0.7, probe=probe)
    ex = FrontierExplorer(spec, cfg, BOX)
    pose = np.array((2.0, 1.0, 0.0))
    clr = clearance_grid(truth, spec)
    worst, far = math.inf, -math.inf
    for _ in range(600):
        v, w = ex.command(pose, grid, unknown, speed_limits=LIMITS,
                          scan=ring_scan(truth, spec, pose))
        if ex.done:
            break
        for p in unicycle(pose, v, w, DT):
            r, c = spec.world_to_cell(p[0], p[1])
            worst = min(worst, clr[r, c])
            far = max(far, p[0])
    assert ex.stats["probes"] == (1 if probe else 0), ex.stats
    assert worst >= HALF_WIDTH - RES / 2
    if door and probe:
        assert far > 4.0 + 0.25, far                     # through, into the second room
    else:
        assert far < 4.0, far                            # never past the wall
