import math
import time

import numpy as np
import pytest
from planner_helpers import box, brute_clearance

from sonarsift.fusion import GridSpec
from sonarsift.planner import (
    FieldConfig,
    PlannerConfig,
    PlanStatus,
    PotentialField,
    path_length,
    path_metrics,
    plan,
    shortcut,
)

R = 0.25


def assert_clear(path, occ, spec, radius=R):
    """Every path point and the segments between them keep clearance >= radius."""
    from sonarsift.planner.metrics import densify

    d = densify(path, 0.25 * spec.resolution)
    assert brute_clearance(d, occ, spec).min() >= radius


def u_trap(spec):
    m = np.zeros(spec.shape)
    m[0, :] = m[-1, :] = m[:, 0] = m[:, -1] = 1.0
    box(m, spec, 5.9, 2.5, 6.1, 7.5)  # closed end, facing the goal
    box(m, spec, 3.0, 2.4, 6.1, 2.6)  # arms
    box(m, spec, 3.0, 7.4, 6.1, 7.6)
    return m


def test_open_room_is_straight(room):
    m, spec = room
    start, goal = np.array([2.0, 3.0]), np.array([8.0, 6.5])
    res = plan(m, spec, start, goal)
    assert res.reached
    assert res.status == "reached"
    assert res.escapes == 0
    straight = np.hypot(*(goal - start))
    assert path_length(res.path) <= 1.02 * straight
    np.testing.assert_allclose(res.path[0], start)
    assert np.hypot(*(res.path[-1] - goal)) <= PlannerConfig().tolerance
    # Straight: every point within a cell of the start-goal line.
    d = goal - start
    rel = res.path - start
    off = np.abs(d[0] * rel[:, 1] - d[1] * rel[:, 0]) / np.hypot(*d)
    assert off.max() < spec.resolution


def test_wall_passed_with_clearance(room):
    m, spec = room
    box(m, spec, 4.9, 1.5, 5.1, 7.0)
    occ = m > 0.5
    res = plan(m, spec, (2.0, 4.3), (8.0, 4.0))
    assert res.reached
    assert_clear(res.path, occ, spec)
    pm = path_metrics(res.path, occ, spec, robot_radius=R)
    assert not pm["collides"]
    assert pm["min_clearance_m"] >= R
    # It went round the wall's free end (y > 7) or under its lower end (y < 1.5).
    assert (res.path[:, 1].max() > 7.0 + R) or (res.path[:, 1].min() < 1.5 - R)


@pytest.mark.parametrize("escape", [False, True])
def test_every_point_outside_inflated_obstacles(room, escape):
    m, spec = room
    rng = np.random.default_rng(3)
    for _ in range(12):
        x, y = rng.uniform(1.0, 9.0, 2)
        box(m, spec, x, y, x + 0.3, y + 0.3)
    occ = m > 0.5
    cfg = PlannerConfig(escape=escape)
    f = PotentialField(m, spec, cfg.field)
    n_reached = 0
    for _ in range(6):
        while True:
            s, g = rng.uniform(0.5, 9.5, (2, 2))
            if f.rho_at(*s) > 0.05 and f.rho_at(*g) > 0.05:
                break
        res = plan(m, spec, s, g, cfg, field=f)
        n_reached += res.reached
        assert_clear(res.path, occ, spec)
    if escape:
        assert n_reached == 6


def test_u_trap_plain_descent_stalls_escape_reaches():
    spec = GridSpec((0.0, 0.0), 0.1, (100, 100))
    m = u_trap(spec)
    start, goal = (4.5, 5.0), (8.5, 5.0)
    plain = plan(m, spec, start, goal, PlannerConfig(escape=False))
    assert plain.status in (PlanStatus.LOCAL_MINIMUM, PlanStatus.OSCILLATION)
    assert plain.escapes == 0
    assert not plain.reached
    # It stalled in the mouth of the trap, in front of the closed end.
    end = plain.path[-1]
    assert 4.5 <= end[0] < 5.9
    assert 2.6 < end[1] < 7.4
    esc = plan(m, spec, start, goal)
    assert esc.reached
    assert esc.escapes >= 1
    assert_clear(esc.path, m > 0.5, spec)
    # Same seed, same path; the nav fallback alone also gets out.
    again = plan(m, spec, start, goal)
    np.testing.assert_array_equal(esc.path, again.path)
    nav = plan(m, spec, start, goal, PlannerConfig(max_random_escapes=0))
    assert nav.reached
    assert nav.escapes == 1


def test_no_route_fails_fast(room):
    m, spec = room
    box(m, spec, 6.0, 6.0, 8.0, 8.0)
    box(m, spec, 6.4, 6.4, 7.6, 7.6, value=0.0)  # a hollow box around the goal
    for cfg in (PlannerConfig(escape=False), PlannerConfig(), PlannerConfig(max_steps=500)):
        t0 = time.perf_counter()
        res = plan(m, spec, (2.0, 2.0), (7.0, 7.0), cfg)
        assert time.perf_counter() - t0 < 3.0
        assert not res.reached
        assert res.status in (
            PlanStatus.LOCAL_MINIMUM,
            PlanStatus.OSCILLATION,
            PlanStatus.BUDGET_EXHAUSTED,
        )
        assert len(res.path) <= cfg.max_steps + 1


def test_budget_exhausted(room):
    m, spec = room
    res = plan(m, spec, (1.0, 1.0), (9.0, 9.0), PlannerConfig(max_steps=10, smooth=False))
    assert res.status is PlanStatus.BUDGET_EXHAUSTED
    assert len(res.path) == 11
    np.testing.assert_allclose(np.hypot(*np.diff(res.path, axis=0).T), spec.resolution)


def test_step_length(room):
    m, spec = room
    res = plan(m, spec, (2.0, 2.0), (7.0, 2.0),
               PlannerConfig(step=0.25, tolerance=0.05, smooth=False))
    assert res.reached
    steps = np.hypot(*np.diff(res.path, axis=0).T)
    assert np.all(steps <= 0.25 + 1e-12)
    np.testing.assert_allclose(steps[:-1], 0.25)


def test_statuses_for_bad_endpoints(room):
    m, spec = room
    box(m, spec, 4.0, 4.0, 5.0, 5.0)
    cases = [
        ((-1.0, 5.0), (8.0, 8.0), PlanStatus.OUTSIDE_MAP),
        ((2.0, 2.0), (8.0, 10.5), PlanStatus.OUTSIDE_MAP),
        ((4.5, 4.5), (8.0, 8.0), PlanStatus.START_BLOCKED),
        ((5.1, 4.5), (8.0, 8.0), PlanStatus.START_BLOCKED),  # within the robot radius
        ((2.0, 2.0), (4.5, 4.5), PlanStatus.GOAL_BLOCKED),
        ((2.0, 2.0), (0.05, 5.0), PlanStatus.GOAL_BLOCKED),  # inside the border wall
    ]
    for s, g, want in cases:
        res = plan(m, spec, s, g)
        assert res.status is want, (s, g)
        assert not res.reached
        assert res.path.shape == (1, 2)


def test_bad_inputs_raise(room):
    m, spec = room
    with pytest.raises(ValueError, match="start"):
        plan(m, spec, (np.nan, 1.0), (2.0, 2.0))
    with pytest.raises(ValueError, match="goal"):
        plan(m, spec, (1.0, 1.0), (2.0, 2.0, 3.0))
    bad = m.copy()
    bad[5, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        plan(bad, spec, (2.0, 2.0), (3.0, 3.0))
    with pytest.raises(ValueError, match="shape"):
        plan(m[:, :50], spec, (2.0, 2.0), (3.0, 3.0))
    with pytest.raises(ValueError, match="xi"):
        PlannerConfig(field=FieldConfig(xi=0.0))
    with pytest.raises(ValueError, match="eta"):
        PlannerConfig(field=FieldConfig(eta=-1.0))
    for kw in ({"step": 0.0}, {"max_steps": 0}, {"tolerance": -1.0}, {"walk_length": -1}):
        with pytest.raises(ValueError, match=next(iter(kw))):
            PlannerConfig(**kw)
    f = PotentialField(m, spec, FieldConfig(robot_radius=0.1))
    with pytest.raises(ValueError, match="FieldConfig"):
        plan(m, spec, (2.0, 2.0), (3.0, 3.0), field=f)


def test_oscillation_status():
    # Steps of 0.45 m are longer than the trap's basin: the descent hops to
    # and fro across its minimum instead of settling in one cell.
    spec = GridSpec((0.0, 0.0), 0.1, (100, 100))
    res = plan(u_trap(spec), spec, (4.5, 5.0), (8.5, 5.0), PlannerConfig(escape=False, step=0.45))
    assert res.status is PlanStatus.OSCILLATION
    last = res.path[-PlannerConfig().oscillation_window - 1 :]
    d = np.diff(last, axis=0)
    assert np.all(np.sum(d[1:] * d[:-1], axis=1) < 0)  # every step reverses the last
    assert np.ptp(last, axis=0).max() <= 0.45 + 1e-9
    assert 3.0 < last[:, 0].min()
    assert last[:, 0].max() < 5.9


def test_stalled_progress_is_a_local_minimum(room):
    # Steps of a fifth of a cell along x: the cell's U cannot drop for up to
    # four steps, so stall_steps=3 declares a stall (in the second cell: the
    # first sets the best U), 8 does not.
    m, spec = room
    s, g = (2.05, 5.05), (8.05, 5.05)
    stalled = plan(m, spec, s, g, PlannerConfig(step=0.02, stall_steps=3, escape=False))
    assert stalled.status is PlanStatus.LOCAL_MINIMUM
    assert stalled.path[:, 0].max() < 2.2
    assert plan(m, spec, s, g, PlannerConfig(step=0.02, stall_steps=8, escape=False)).reached


def test_failed_random_walks_are_discarded():
    # No walk of <= 320 moves leaves the 3 m deep trap (seed 0): RPP's
    # backtracking cuts each one, so the path is the plain descent's.
    spec = GridSpec((0.0, 0.0), 0.1, (100, 100))
    m = u_trap(spec)
    plain = plan(m, spec, (4.5, 5.0), (8.5, 5.0), PlannerConfig(escape=False))
    walks = plan(m, spec, (4.5, 5.0), (8.5, 5.0), PlannerConfig(navigation_fallback=False))
    assert walks.escapes == PlannerConfig().max_random_escapes
    assert walks.status is plain.status
    np.testing.assert_array_equal(walks.path, plain.path)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_walk_escapes_a_shallow_cup(room, seed):
    # A 0.8 m wide, 0.3 m deep cup facing the start: plain descent stalls in
    # it, the random walks alone (no wavefront fallback) get out.
    m, spec = room
    box(m, spec, 5.0, 4.6, 5.1, 5.4)
    box(m, spec, 4.7, 4.5, 5.1, 4.6)
    box(m, spec, 4.7, 5.4, 5.1, 5.5)
    s, g = (2.0, 5.0), (8.0, 5.0)
    assert plan(m, spec, s, g, PlannerConfig(escape=False)).status is PlanStatus.LOCAL_MINIMUM
    res = plan(m, spec, s, g, PlannerConfig(seed=seed, navigation_fallback=False))
    assert res.reached
    assert 1 <= res.escapes <= PlannerConfig().max_random_escapes
    assert_clear(res.path, m > 0.5, spec)


def test_smooth_cuts_escape_loops():
    spec = GridSpec((0.0, 0.0), 0.1, (100, 100))
    m = u_trap(spec)
    occ = m > 0.5
    start, goal = (4.5, 5.0), (8.5, 5.0)
    raw = plan(m, spec, start, goal, PlannerConfig(smooth=False))
    smooth = plan(m, spec, start, goal, PlannerConfig(smooth=True))
    assert raw.reached
    assert smooth.reached
    assert smooth.escapes == raw.escapes
    np.testing.assert_array_equal(smooth.path[[0, -1]], raw.path[[0, -1]])
    assert_clear(smooth.path, occ, spec)
    # Into the trap and out again, then round an arm: the loop is gone, what
    # is left is no longer than the (8-connected) A* path on the truth and
    # turns through about half a turn (two corners), not a zig-zag.
    pm_raw = path_metrics(raw.path, occ, spec)
    pm = path_metrics(smooth.path, occ, spec)
    assert pm["length_m"] < pm_raw["length_m"]
    assert pm["length_ratio"] <= 1.0
    assert pm["turning_rad"] <= math.pi + 0.1 < pm_raw["turning_rad"]
    # Every vertex is one of the raw path's.
    d = np.hypot(*(smooth.path[:, None, :] - raw.path[None, :, :]).transpose(2, 0, 1))
    assert d.min(axis=1).max() == 0.0


def test_smooth_paths_stay_clear(room):
    m, spec = room
    rng = np.random.default_rng(11)
    for _ in range(14):
        x, y = rng.uniform(1.0, 9.0, 2)
        box(m, spec, x, y, x + 0.4, y + 0.4)
    occ = m > 0.5
    f = PotentialField(m, spec)
    for _ in range(5):
        while True:
            s, g = rng.uniform(0.5, 9.5, (2, 2))
            if f.rho_at(*s) > 0.05 and f.rho_at(*g) > 0.05:
                break
        raw = plan(m, spec, s, g, field=f)
        res = plan(m, spec, s, g, PlannerConfig(smooth=True), field=f)
        assert res.status is raw.status
        assert_clear(res.path, occ, spec)
        assert path_length(res.path) <= path_length(raw.path) + 1e-9


def test_shortcut_bad_inputs(room):
    m, spec = room
    f = PotentialField(m, spec)
    with pytest.raises(ValueError, match="path"):
        shortcut(np.zeros((3, 3)), f)
    with pytest.raises(ValueError, match="PotentialField"):
        shortcut(np.zeros((3, 2)), m)
    with pytest.raises(ValueError, match="smooth"):
        PlannerConfig(smooth="yes")


def test_goal_inside_the_inflation_is_planned_to_within_tolerance(room):
    """As nav2's planners take their tolerance: the path ends on an admissible
    point within ``tolerance`` of a goal the robot may not stand on."""
    m, spec = room
    box(m, spec, 4.0, 4.0, 5.0, 5.0)
    occ = m > 0.5
    tol = PlannerConfig().tolerance
    fld = PotentialField(m, spec, FieldConfig(robot_radius=R))
    y = 4.55
    # The edge of the admissible set along this row, by bisection.
    lo, hi = 5.0, 6.0
    assert not fld.admissible(lo, y)
    assert fld.admissible(hi, y)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if not fld.admissible(mid, y) else (lo, mid)
    for inset in (0.02, 0.05, 0.08):
        goal = (lo - inset, y)
        assert not fld.admissible(*goal)
        res = plan(m, spec, (8.0, 8.0), goal)
        assert res.reached, goal
        end = res.path[-1]
        # The admissible point (hi, y) lies inset + ε away; the nearest may be nearer.
        assert np.hypot(end[0] - goal[0], end[1] - goal[1]) <= inset + tol / 8 + 1e-9
        assert fld.admissible(*end)
        assert_clear(res.path, occ, spec)
    # Nothing admissible within the tolerance: still blocked.
    far = (lo - tol - 0.02, y)
    assert brute_clearance(np.array([far]), occ, spec)[0] < R
    assert plan(m, spec, (8.0, 8.0), far).status is PlanStatus.GOAL_BLOCKED
