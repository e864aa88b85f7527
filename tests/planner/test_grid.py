import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import lil_matrix
from scipy.sparse.csgraph import dijkstra

from sonarsift.fusion import GridSpec
from sonarsift.planner import (
    FieldConfig,
    PotentialField,
    astar,
    astar_length,
    crossing_distance,
    crossing_path,
    navigation_function,
)

NB8 = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


def reference_graph(free, res):
    """8-connected graph built cell by cell, independently of planner.grid_graph."""
    h, w = free.shape
    g = lil_matrix((h * w, h * w))
    for r in range(h):
        for c in range(w):
            if not free[r, c]:
                continue
            for dr, dc in NB8:
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and free[rr, cc]:
                    g[r * w + c, rr * w + cc] = res * math.hypot(dr, dc)
    return g.tocsr()


def test_astar_hand_computed_empty_grid():
    spec = GridSpec((0.0, 0.0), 1.0, (5, 7))
    cfg = FieldConfig(robot_radius=0.0)
    # From cell (0, 0) to cell (2, 6): 2 diagonal moves, 4 straight ones.
    p = astar(np.zeros(spec.shape), spec, (0.5, 0.5), (6.5, 2.5), config=cfg)
    assert astar_length(np.zeros(spec.shape), spec, (0.5, 0.5), (6.5, 2.5), config=cfg) == (
        pytest.approx(2 * math.sqrt(2) + 4)
    )
    np.testing.assert_allclose(p[0], (0.5, 0.5))
    np.testing.assert_allclose(p[-1], (6.5, 2.5))
    assert np.all(np.abs(np.diff(p, axis=0)) <= 1.0 + 1e-12)


def test_astar_hand_computed_wall():
    # A wall in column 3, rows 0..3 of a 5x7 grid: the path must go over row 4.
    spec = GridSpec((0.0, 0.0), 1.0, (5, 7))
    m = np.zeros(spec.shape)
    m[0:4, 3] = 1.0
    cfg = FieldConfig(robot_radius=0.0)
    f = PotentialField(m, spec, cfg)
    # With robot radius 0 the step margin still bans cells touching the wall diagonally?
    # No: margin = sqrt(0.25 + 0.5) - 0.5 = 0.366 < 0.5 (a cell next to the wall has rho 0.5).
    assert f.free[4, 3]
    assert f.free[0, 2]
    # (0,0) -> (0,6): up 4 rows and down again around the wall's top at row 4:
    # (0,0)→(3,0)... shortest: diagonal to (4,3)? hand count: from (0,0) to (4,3) needs
    # 4 rows, 3 cols: 3 diagonals + 1 straight; then to (0,6): 3 diagonals + 1 straight.
    want = 2 * (3 * math.sqrt(2) + 1)
    got = astar_length(m, spec, (0.5, 0.5), (6.5, 0.5), config=cfg)
    assert got == pytest.approx(want)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 100_000), density=st.floats(0.0, 0.35))
def test_astar_equals_dijkstra(seed, density):
    rng = np.random.default_rng(seed)
    spec = GridSpec((-1.0, 2.0), 0.2, (14, 17))
    occ = rng.random(spec.shape) < density
    cfg = FieldConfig(robot_radius=0.0)
    f = PotentialField(occ, spec, cfg)
    free_cells = np.argwhere(f.free)
    if len(free_cells) < 2:
        return
    a, b = free_cells[rng.choice(len(free_cells), 2, replace=False)]
    s = spec.cell_to_world(*a)
    g = spec.cell_to_world(*b)
    w = spec.shape[1]
    ref = dijkstra(reference_graph(f.free, spec.resolution), indices=a[0] * w + a[1])[
        b[0] * w + b[1]
    ]
    got = astar_length(occ, spec, s, g, config=cfg)
    if np.isinf(ref):
        assert astar(occ, spec, s, g, config=cfg) is None
    else:
        assert got == pytest.approx(ref, rel=1e-12)
        p = astar(f, spec, s, g)
        cells = np.column_stack(spec.world_to_cell(p[:, 0], p[:, 1]))
        assert f.free[cells[:, 0], cells[:, 1]].all()
        assert np.abs(np.diff(cells, axis=0)).max() <= 1


def test_astar_none_when_blocked_or_outside():
    spec = GridSpec((0.0, 0.0), 0.1, (20, 20))
    m = np.zeros(spec.shape)
    m[:, 10] = 1.0
    assert astar(m, spec, (0.5, 0.5), (1.5, 0.5)) is None  # wall splits the map
    assert astar(m, spec, (1.05, 0.5), (0.5, 0.5)) is None  # start in the wall
    assert astar(m, spec, (-0.5, 0.5), (0.5, 0.5)) is None
    assert astar_length(m, spec, (0.5, 0.5), (1.5, 0.5)) == math.inf


def test_navigation_function_has_no_local_minima():
    rng = np.random.default_rng(5)
    spec = GridSpec((0.0, 0.0), 0.1, (30, 30))
    occ = rng.random(spec.shape) < 0.15
    f = PotentialField(occ, spec, FieldConfig(robot_radius=0.0))
    goal = tuple(np.argwhere(f.free)[0])
    nav = navigation_function(f.free, spec, goal)
    assert nav[goal] == 0.0
    h, w = spec.shape
    for r, c in np.argwhere(np.isfinite(nav)):
        if (r, c) == goal:
            continue
        nb = [nav[r + dr, c + dc] for dr, dc in NB8 if 0 <= r + dr < h and 0 <= c + dc < w]
        assert min(nb) < nav[r, c]
    assert np.all(np.isinf(nav[~f.free]))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    density=st.floats(0.0, 0.6),
    rows=st.integers(1, 16),
    cols=st.integers(1, 16),
    res=st.sampled_from([0.05, 0.1, 0.07, 1.0 / 3.0]),
)
def test_navigation_function_equals_scipy_dijkstra(seed, density, rows, cols, res):
    # Bit for bit, inf included: at these densities many free cells are walled
    # off from the goal, and the goal itself is sometimes an obstacle.
    rng = np.random.default_rng(seed)
    spec = GridSpec((0.3, -1.0), res, (rows, cols))
    free = rng.random(spec.shape) >= density
    goal = (int(rng.integers(rows)), int(rng.integers(cols)))
    want = dijkstra(reference_graph(free, res), indices=goal[0] * cols + goal[1])
    want = want.reshape(rows, cols)
    want[~free] = np.inf  # an obstacle goal reaches nothing, not even itself
    np.testing.assert_array_equal(navigation_function(free, spec, goal), want)


def test_navigation_function_unreachable_and_large_grid():
    # A full wall splits a 90 x 120 grid: the far side is free but unreachable.
    rng = np.random.default_rng(11)
    spec = GridSpec((0.0, 0.0), 0.05, (90, 120))
    free = rng.random(spec.shape) >= 0.25
    free[:, 70:72] = False
    goal = tuple(int(v) for v in np.argwhere(free[:, :70])[0])
    got = navigation_function(free, spec, goal)
    want = dijkstra(reference_graph(free, spec.resolution), indices=goal[0] * 120 + goal[1])
    np.testing.assert_array_equal(got, want.reshape(spec.shape))
    assert free[:, 72:].any()
    assert np.all(np.isinf(got[:, 70:]))
    assert np.isfinite(got[free]).sum() > 0.5 * free[:, :70].sum()
    # An open grid: the octile distance by hand.
    open_spec = GridSpec((0.0, 0.0), 0.5, (7, 9))
    nav = navigation_function(np.ones(open_spec.shape, bool), open_spec, (2, 3))
    dr, dc = np.abs(np.mgrid[0:7, 0:9] - np.array([2, 3])[:, None, None])
    octile = 0.5 * (np.maximum(dr, dc) + (math.sqrt(2) - 1) * np.minimum(dr, dc))
    np.testing.assert_allclose(nav, octile, rtol=1e-12)


def test_navigation_function_rejects_bad_input():
    spec = GridSpec((0.0, 0.0), 0.1, (4, 5))
    free = np.ones(spec.shape, bool)
    with pytest.raises(ValueError, match="shape"):
        navigation_function(free.T, spec, (0, 0))
    for cell in ((4, 0), (0, 5), (-1, 2)):
        with pytest.raises(ValueError, match="goal_cell"):
            navigation_function(free, spec, cell)


def _octile(dr, dc, res):
    a, b = abs(dr), abs(dc)
    return res * (max(a, b) - min(a, b) + math.sqrt(2.0) * min(a, b))


@settings(max_examples=40, deadline=None)
@given(st.integers(3, 14), st.integers(3, 14), st.integers(0, 2**32 - 1))
def test_crossing_distance_is_octile_on_open_floor_and_between_the_bounds(h, w, seed):
    """Cost 1 everywhere: the octile distance. Dearer cells: never below that, never above
    the free cells' wavefront, and equal to it where no cell is worth crossing."""
    rng = np.random.default_rng(seed)
    spec = GridSpec((0.0, 0.0), 0.1, (h, w))
    g = (int(rng.integers(h)), int(rng.integers(w)))
    rr, cc = np.mgrid[0:h, 0:w]
    octile = np.vectorize(lambda r, c: _octile(r - g[0], c - g[1], 0.1))(rr, cc)
    np.testing.assert_allclose(crossing_distance(np.ones((h, w)), spec, g), octile, atol=1e-9)
    blocked = rng.random((h, w)) < 0.3
    blocked[g] = False
    cost = np.where(blocked, 1.0 + rng.uniform(0.0, 30.0, (h, w)), 1.0)
    d = crossing_distance(cost, spec, g)
    wave = navigation_function(~blocked, spec, g)
    assert np.all(d >= octile - 1e-9)
    assert np.all(d[~blocked] <= wave[~blocked] + 1e-9)
    # So dear that any crossing costs more than the longest free detour.
    huge = crossing_distance(np.where(blocked, 1e6, 1.0), spec, g)
    finite = np.isfinite(wave)
    np.testing.assert_allclose(huge[finite], wave[finite], atol=1e-9)


def test_crossing_distance_crosses_where_the_barrier_is_cheapest():
    """A wall across the floor, dear everywhere but one weak stretch far from the straight line."""
    spec = GridSpec((0.0, 0.0), 0.1, (30, 40))
    cost = np.ones(spec.shape)
    cost[:, 20] = 100.0
    cost[25:28, 20] = 2.0              # the weak stretch, rows 25-27
    g = (5, 30)
    d = crossing_distance(cost, spec, g)
    # From (5, 10), straight across costs 100 × 0.1 m at least; round by the weak stretch
    # costs its octile detour plus 0.1 m × 2.
    through_weak = _octile(25 - 5, 20 - 10, 0.1) + _octile(5 - 25, 30 - 20, 0.1)
    assert d[5, 10] <= through_weak + 0.1 * 2.0 + 1e-9
    assert d[5, 10] < 0.1 * 100.0


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 12), st.integers(3, 12), st.integers(1, 6), st.integers(0, 2**32 - 1))
def test_crossing_distance_from_several_cells_is_the_least_of_each_and_names_it(h, w, n, seed):
    rng = np.random.default_rng(seed)
    spec = GridSpec((0.0, 0.0), 0.1, (h, w))
    cost = 1.0 + rng.uniform(0.0, 5.0, (h, w)) * (rng.random((h, w)) < 0.4)
    cells = np.column_stack([rng.integers(h, size=n), rng.integers(w, size=n)])
    each = np.stack([crossing_distance(cost, spec, tuple(c)) for c in cells])
    d, src = crossing_distance(cost, spec, cells, return_sources=True)
    np.testing.assert_allclose(d, each.min(axis=0), atol=1e-9)
    assert src.min() >= 0
    assert src.max() < n
    # Each cell's named source is one its distance is measured to.
    np.testing.assert_allclose(np.take_along_axis(each, src[None], 0)[0], d, atol=1e-9)


@pytest.mark.parametrize("cells", [np.zeros((0, 2), int), np.array([[0, 9]]), np.array([1, 2, 3])])
def test_crossing_distance_refuses_bad_sources(cells):
    with pytest.raises(ValueError, match="goal_cell"):
        crossing_distance(np.ones((4, 4)), GridSpec((0.0, 0.0), 0.1, (4, 4)), cells)


@pytest.mark.parametrize(("cost", "match"), [(np.zeros((4, 4)), ">= 1"),
                                             (np.full((4, 4), np.nan), "finite"),
                                             (np.ones((3, 4)), "shape")])
def test_crossing_distance_refuses_bad_costs(cost, match):
    with pytest.raises(ValueError, match=match):
        crossing_distance(cost, GridSpec((0.0, 0.0), 0.1, (4, 4)), (0, 0))


@settings(max_examples=40, deadline=None)
@given(st.integers(3, 12), st.integers(3, 12), st.integers(1, 5), st.integers(0, 2**32 - 1))
def test_crossing_path_costs_what_crossing_distance_measures(h, w, n, seed):
    """An 8-connected way from the start to a goal cell whose priced length, summed move by
    move, is the crossing distance from the goals at the start."""
    rng = np.random.default_rng(seed)
    spec = GridSpec((0.0, 0.0), 0.1, (h, w))
    cost = 1.0 + rng.uniform(0.0, 20.0, (h, w)) * (rng.random((h, w)) < 0.4)
    goals = np.column_stack([rng.integers(h, size=n), rng.integers(w, size=n)])
    start = (int(rng.integers(h)), int(rng.integers(w)))
    way = crossing_path(cost, spec, start, goals)
    assert tuple(way[0]) == start
    assert any((way[-1] == g).all() for g in goals)
    steps = np.abs(np.diff(way, axis=0))
    assert np.all(steps.max(axis=1) == 1)
    priced = sum(0.1 * math.hypot(*s) * 0.5 * (cost[tuple(a)] + cost[tuple(b)])
                 for s, a, b in zip(steps, way[:-1], way[1:], strict=True))
    assert priced == pytest.approx(crossing_distance(cost, spec, goals)[start], abs=1e-9)


def test_crossing_path_refuses_bad_input():
    spec = GridSpec((0.0, 0.0), 0.1, (4, 4))
    with pytest.raises(ValueError, match="cells"):
        crossing_path(np.ones((4, 4)), spec, (0, 0), np.zeros((0, 2), int))
    with pytest.raises(ValueError, match="cells"):
        crossing_path(np.ones((4, 4)), spec, (0, 9), [[1, 1]])
    with pytest.raises(ValueError, match=">= 1"):
        crossing_path(np.zeros((4, 4)), spec, (0, 0), [[1, 1]])
