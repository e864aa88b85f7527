"""planner.SafetyGuard on hand-made echoes, against distances worked out by hand.

The chassis box spans x in [-0.2, 0.2], y in [-0.15, 0.15] (base frame); the
robot stands at the origin facing +x; v_max 0.5 m/s, w_max 1.5 rad/s; margin
0.03 m, horizon 0.3 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import GridSpec, SonarScan
from sonarsift.planner import (
    GuardConfig,
    SafetyGuard,
    echo_arc_points,
    footprint_distances,
    footprint_reach,
    occupied_points_near,
)

BOX = (-0.2, 0.2, -0.15, 0.15)
LIMITS = (0.5, 1.5)
POSE = (0.0, 0.0, 0.0)


NARROW = math.radians(2.0)


def _scan(ranges, angles, aperture=NARROW):
    angles = np.asarray(angles, float)
    poses = np.stack([0.2 * np.cos(angles), 0.15 * np.sin(angles), angles], axis=1)
    return SonarScan(ranges=np.asarray(ranges, float), poses=poses, aperture=aperture,
                     min_range=0.02, max_range=5.0, no_echo=np.zeros(len(angles), bool),
                     time=0.0)


def _guard(points, v, omega, offset=0.0):
    return SafetyGuard(BOX).filter(POSE, v, omega, speed_limits=LIMITS,
                                   points=[(points, offset)])


def test_stops_forward_motion_into_a_close_echo():
    # An echo straight ahead 0.1 m beyond the front face (x = 0.3): 0.5 m/s for
    # 0.3 s covers 0.15 m, past it; 0.05 m/s ends 0.085 m away, over the margin.
    echo = echo_arc_points(_scan([0.1], [0.0]))
    cmd = _guard(echo, 0.5, 0.0)
    assert cmd is not None
    assert cmd[0] <= 0.0
    assert _guard(echo, 0.05, 0.0) is None
    assert _guard(echo, -0.2, 0.0) is None  # backing away is always allowed


def test_ignores_echoes_beside_the_swept_path():
    # 0.2 m left of the left face (y = 0.35): 0.15 m ahead leaves it 0.2 m away.
    assert _guard(echo_arc_points(_scan([0.2], [math.pi / 2])), 0.5, 0.0) is None


def test_backs_off_when_turning_would_swing_the_front_into_an_echo():
    # Echo 0.04 m ahead (x = 0.24). Turning 1.5 rad/s for 0.3 s: x' = 0.24 cos 0.45
    # = 0.216, 0.016 m from the face, under the margin either way round; creeping
    # at 0.125 m/s closes 0.0375 of the 0.04 m; backing off is what is left.
    echo = echo_arc_points(_scan([0.04], [0.0]))
    assert _guard(echo, 0.0, 1.5) == pytest.approx((-0.125, 0.0))
    # 0.2 rad/s turns 0.06 rad: x' = 0.24 cos 0.06 = 0.2396, still clear.
    assert _guard(echo, 0.0, 0.2) is None


def test_a_refused_turn_is_answered_by_backing_off_not_by_the_opposite_turn():
    """A post at (0.12, -0.23), 0.08 m off the right face: turning right for 0.3 s swings
    the front-right corner (radius 0.25 m) within 0.01 m of it (radius 0.26 m). A point
    ahead-left at (0.24, 0.10), 0.04 m before the front face: creeping 0.0375 m leaves
    0.0025 m; turning left carries the face away from it (0.26 cos(22.6° − θ) grows) and
    leaves the post alone. The opposite turn is safe, but the driver still wants the right
    turn and would ask again next step: the guard backs off instead, which makes room."""
    post = np.array([[0.12, -0.23]])
    ahead = np.array([[0.24, 0.10]])
    assert _guard(ahead, 0.0, 1.5) is None          # the left turn alone is safe
    assert _guard(post, 0.0, -1.5) == pytest.approx((0.125, 0.0))   # creeping is, here
    assert _guard(np.vstack([post, ahead]), 0.0, -1.5) == pytest.approx((-0.125, 0.0))


def test_a_cell_surface_counts_half_a_cell_nearer():
    # A point 0.07 m ahead of the face; 0.05 m/s for 0.3 s closes 0.015 m: 0.055
    # left as an echo (safe), 0.055 - 0.04 = 0.015 as the centre of a 0.08 m cell.
    pt = np.array([[0.27, 0.0]])
    assert _guard(pt, 0.05, 0.0) is None
    assert _guard(pt, 0.05, 0.0, offset=0.04) is not None


def test_no_points_means_no_veto():
    assert SafetyGuard(BOX).filter(POSE, 0.5, 0.0, speed_limits=LIMITS,
                                   points=[(None, 0.0)]) is None


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-2, 2), y=st.floats(-2, 2), th=st.floats(-math.pi, math.pi),
       px=st.floats(-2, 2), py=st.floats(-2, 2))
def test_footprint_distance_matches_a_brute_force_box(x, y, th, px, py):
    # Sample the box's boundary finely in the world and take the nearest sample.
    u = np.linspace(0, 1, 401)
    x0, x1, y0, y1 = BOX
    edges = np.concatenate([
        np.stack([x0 + (x1 - x0) * u, np.full_like(u, y0)], 1),
        np.stack([x0 + (x1 - x0) * u, np.full_like(u, y1)], 1),
        np.stack([np.full_like(u, x0), y0 + (y1 - y0) * u], 1),
        np.stack([np.full_like(u, x1), y0 + (y1 - y0) * u], 1)])
    c, s = math.cos(th), math.sin(th)
    world = np.stack([x + c * edges[:, 0] - s * edges[:, 1],
                      y + s * edges[:, 0] + c * edges[:, 1]], 1)
    # Inside the box the distance is 0.
    lx = c * (px - x) + s * (py - y)
    ly = -s * (px - x) + c * (py - y)
    inside = x0 <= lx <= x1 and y0 <= ly <= y1
    want = 0.0 if inside else float(np.hypot(*(world - [px, py]).T).min())
    got = float(footprint_distances(np.array([[px, py]]), (x, y, th), BOX)[0])
    assert got == pytest.approx(want, abs=1.5e-3)


def test_echo_arcs_span_the_cone_and_skip_no_echo_readings():
    scan = _scan([1.0, 2.0], [0.0, math.pi], aperture=np.radians(30.0))
    scan = SonarScan(ranges=scan.ranges, poses=scan.poses, aperture=scan.aperture,
                     min_range=0.02, max_range=5.0, no_echo=np.array([False, True]), time=0.0)
    pts = echo_arc_points(scan)
    assert pts.shape == (5, 2)
    # All at range 1 from the transducer at (0.2, 0), bearings within ±15°.
    d = np.hypot(pts[:, 0] - 0.2, pts[:, 1])
    np.testing.assert_allclose(d, 1.0)
    bearings = np.degrees(np.arctan2(pts[:, 1], pts[:, 0] - 0.2))
    np.testing.assert_allclose([bearings.min(), bearings.max()], [-15.0, 15.0])


def test_occupied_points_near_leaves_out_the_cells_under_the_chassis():
    spec = GridSpec((-2.0, -2.0), 0.02, (200, 200))
    grid = np.zeros(spec.shape, np.float32)
    for x, y in ((0.0, 0.0), (0.5, 0.0), (1.5, 0.0)):  # under, near, beyond 1 m
        grid[spec.world_to_cell(x, y)] = 1.0
    pts = occupied_points_near(grid, spec, POSE, radius=1.0, threshold=0.65, box=BOX)
    np.testing.assert_allclose(pts, [[0.51, 0.01]])  # the cell centre nearest (0.5, 0)
    assert occupied_points_near(grid * 0, spec, POSE, radius=1.0, threshold=0.65) is None


def test_an_echo_inside_the_blind_zone_still_stops_the_robot():
    # 0.05 m ahead of the front face, under the ring's 0.1 m minimum range: the
    # map must not trust it, but driving on would hit it.
    scan = SonarScan(ranges=np.array([0.05]), poses=np.array([[0.2, 0.0, 0.0]]),
                     aperture=NARROW, min_range=0.1, max_range=5.0,
                     no_echo=np.zeros(1, bool), time=0.0)
    pts = echo_arc_points(scan)
    np.testing.assert_allclose(pts[:, 0], 0.25, atol=1e-4)
    assert SafetyGuard(BOX).check(POSE, 0.3, 0.0, speed_limits=LIMITS, scan=scan) is not None


def test_check_reads_the_map_only_within_its_zone():
    # No echo near (one reading 4 m behind); a mapped cell 0.05 m ahead of the
    # front face (x = 0.25), or one about 0.13 m ahead (x = 0.33).
    spec = GridSpec((-2.0, -2.0), 0.02, (200, 200))
    grid = np.zeros(spec.shape, np.float32)
    scan = _scan([4.0], [math.pi])

    def check(zone, cells):
        g = grid.copy()
        for x in cells:
            g[spec.world_to_cell(x, 0.0)] = 1.0
        return SafetyGuard(BOX, GuardConfig(map_zone=zone)).check(
            POSE, 0.5, 0.0, speed_limits=LIMITS, scan=scan, grid=g, spec=spec)

    assert check(None, [0.25]) is None  # the default reads the echoes only
    assert check(0.1, [0.25]) is not None  # within the zone: it stops
    # Beyond the zone the cell is left to the planner, though 0.5 m/s for
    # 0.3 s (0.15 m) would drive the front face past it.
    assert check(0.1, [0.33]) is None
    assert check(0.2, [0.33]) is not None


def test_the_low_grid_stops_the_robot_where_no_echo_does():
    # An obstacle under the ring: no echo near (one reading 4 m behind), the
    # low grid's cell 0.05 m ahead of the front face. Read within LOW_ZONE
    # whatever map_zone says; a cell 1.3 m ahead is beyond it.
    spec = GridSpec((-2.0, -2.0), 0.02, (200, 200))
    scan = _scan([4.0], [math.pi])

    def check(x):
        low = np.zeros(spec.shape, np.float32)
        low[spec.world_to_cell(x, 0.0)] = 0.9
        return SafetyGuard(BOX).check(POSE, 0.5, 0.0, speed_limits=LIMITS, scan=scan,
                                      grid=np.zeros(spec.shape, np.float32), spec=spec,
                                      low_grid=low)

    assert check(0.25) is not None
    assert check(1.5) is None
    assert SafetyGuard(BOX).check(POSE, 0.5, 0.0, speed_limits=LIMITS, scan=scan,
                                  grid=np.zeros(spec.shape, np.float32), spec=spec) is None


def test_a_run_of_vetoes_keeps_backing_off_rather_than_rocking():
    # Side point (0, 0.16), 0.01 m off the left face: the commanded left turn
    # swings the front-left corner into it. With a second point 0.01 m ahead
    # of the front face creeping is unsafe too, so the guard backs off. With
    # the side point alone both creeping and backing off are safe; a fresh
    # guard creeps (first in its order), but one that is backing off keeps
    # backing off, or creep and back-off would undo each other step after
    # step. A command that stands ends the run.
    side, ahead = (0.0, 0.16), (0.21, 0.0)
    creep = 0.25 * LIMITS[0]

    def veto(guard, pts, omega=1.0):
        return guard.filter(POSE, 0.0, omega, speed_limits=LIMITS,
                            points=[(np.array(pts, float), 0.0)])

    assert veto(SafetyGuard(BOX), [side]) == (creep, 0.0)
    g = SafetyGuard(BOX)
    assert veto(g, [side, ahead]) == (-creep, 0.0)
    assert veto(g, [side]) == (-creep, 0.0)
    assert veto(g, [side], omega=0.0) is None  # standing still is safe: the run ends
    assert veto(g, [side]) == (creep, 0.0)
    g.reset()
    veto(g, [side, ahead])
    g.reset()
    assert veto(g, [side]) == (creep, 0.0)


@pytest.mark.parametrize("bad", [dict(margin=-0.1), dict(horizon=0.0), dict(step=math.nan),
                                 dict(creep_fraction=0.0), dict(min_turn_fraction=2.0),
                                 dict(map_zone=-0.1), dict(map_zone=math.inf),
                                 dict(map_zone=True)])
def test_config_is_checked(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        GuardConfig(**bad)


def test_box_is_checked():
    with pytest.raises(ValueError, match="box"):
        SafetyGuard((0.2, -0.2, -0.1, 0.1))


# ----------------------------------------------------------------- echo memory

# A post 0.04 m off the right face, behind the axle: turning left in place
# swings the rear-right corner into it within the horizon (hand geometry: the
# face point at the post's radius sits 18° clockwise of it; 0.3 s at 1.5 rad/s
# turns 26°).
POST = np.array([-0.1, -0.19])


def _one_cone(at, aim, rng, no_echo=False):
    """One narrow cone at ``at`` aimed at ``aim``, reading ``rng``."""
    at, aim = np.asarray(at, float), np.asarray(aim, float)
    heading = math.atan2(*(aim - at)[::-1])
    return SonarScan(ranges=np.array([rng]), poses=np.array([[at[0], at[1], heading]]),
                     aperture=NARROW, min_range=0.02, max_range=5.0,
                     no_echo=np.array([no_echo]), time=0.0)


SONAR = np.array([-0.1, -0.15])  # on the right face, looking straight at the post
NOTHING = _one_cone((0.2, 0.0), (1.0, 0.0), 5.0, no_echo=True)


def test_a_remembered_echo_vetoes_a_turn_into_the_ring_s_gap():
    seen = _one_cone(SONAR, POST, float(np.hypot(*(POST - SONAR))))
    assert footprint_distances(POST[None], POSE, BOX)[0] == pytest.approx(0.04)
    for memory, vetoed in ((None, False), (0.5, True)):
        g = SafetyGuard(BOX, GuardConfig(memory=memory))
        assert g.check(POSE, 0.0, 0.0, speed_limits=LIMITS, scan=seen) is None
        # The next scan no longer holds the post (it is in a gap of the ring).
        out = g.check(POSE, 0.0, 1.5, speed_limits=LIMITS, scan=NOTHING)
        assert (out is not None) == vetoed
        if vetoed:
            assert out != (0.0, 1.5)
            assert np.min(footprint_distances(g.memory, POSE, BOX)) == pytest.approx(0.04,
                                                                                    abs=1e-3)


def test_a_cone_that_sees_past_a_remembered_echo_clears_it():
    seen = _one_cone(SONAR, POST, float(np.hypot(*(POST - SONAR))))
    beyond = _one_cone(SONAR, POST, 1.0)
    dropout = _one_cone(SONAR, POST, 5.0, no_echo=True)
    g = SafetyGuard(BOX)
    g.check(POSE, 0.0, 0.0, speed_limits=LIMITS, scan=seen)
    g.check(POSE, 0.0, 0.0, speed_limits=LIMITS, scan=dropout)  # says nothing
    assert len(g.memory) > 0
    g.check(POSE, 0.0, 0.0, speed_limits=LIMITS, scan=beyond)  # sees 1 m past it
    assert np.all(footprint_distances(g.memory, POSE, BOX) > 0.5)  # only the 1 m echo, if kept
    assert g.check(POSE, 0.0, 1.5, speed_limits=LIMITS, scan=NOTHING) is None


def test_memory_keeps_only_echoes_near_the_chassis_and_resets():
    seen = _one_cone(SONAR, POST, float(np.hypot(*(POST - SONAR))))
    g = SafetyGuard(BOX)
    g.check(POSE, 0.0, 0.0, speed_limits=LIMITS, scan=seen)
    for _ in range(20):  # standing still re-reads the same echo: no pile-up
        g.check(POSE, 0.0, 0.0, speed_limits=LIMITS, scan=seen)
    assert len(g.memory) <= 2 * 5
    g.check((2.0, 0.0, 0.0), 0.0, 0.0, speed_limits=LIMITS, scan=NOTHING)
    assert len(g.memory) == 0
    g.check(POSE, 0.0, 0.0, speed_limits=LIMITS, scan=seen)
    g.reset()
    assert len(g.memory) == 0
    with pytest.raises(ValueError, match="memory"):
        GuardConfig(memory=0.0)


def test_footprint_reach_is_the_farthest_corner_and_what_a_turn_in_place_sweeps():
    box = (-0.265, 0.185, -0.1885, 0.1885)
    assert footprint_reach(box) == pytest.approx(math.hypot(0.265, 0.1885))
    # Every point of the box lies within it, and a corner lies on it.
    xs, ys = np.meshgrid(np.linspace(box[0], box[1], 9), np.linspace(box[2], box[3], 9))
    assert np.hypot(xs, ys).max() == pytest.approx(footprint_reach(box))
    assert footprint_reach((0.1, 0.3, 0.2, 0.4)) == pytest.approx(0.5)
