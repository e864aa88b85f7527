"""The exact grid walk, first-hit casting and insert_rays, against plain geometry and OctoMap.

The reference for the walk is a brute-force test of the segment against every
cell's square (Liang-Barsky clipping in numpy, nothing shared with the
numba walk): a cell whose interior the segment crosses (the square shrunk by
a tolerance ``EPS``) must be walked, and a walked cell must touch the segment
(the square widened by ``EPS``). For a generic segment (no corner or edge
within ``EPS``) the two sets coincide and pin the walk down exactly; at exact
corners the tie rule (row step first, OctoMap's) is tested on dyadic
geometry, where the tie is exact in floating point, and against pyoctomap.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sonarsift.fusion import (
    BayesGrid,
    DSGrid,
    GridSpec,
    Landmarks,
    StereoConfig,
    cast_rays,
    landmark_evidence,
    ray_cells,
    ray_evidence,
    scan_cells,
    visible_cells,
)

EPS = 1e-9


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


# ------------------------------------------------------------------ brute-force reference


def cell_boxes(spec: GridSpec, pad: float) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of every cell's square widened by ``pad`` (negative: shrunk)."""
    rows, cols = spec.shape
    r, c = np.divmod(np.arange(rows * cols), cols)
    ox, oy = spec.origin
    res = spec.resolution
    lo = np.column_stack([ox + c * res, oy + r * res]) - pad
    hi = np.column_stack([ox + (c + 1) * res, oy + (r + 1) * res]) + pad
    return lo, hi


def clip_to_boxes(p0, p1, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Parameters [t0, t1] of the segment p0 → p1 inside each closed box (t0 > t1: outside)."""
    p0 = np.asarray(p0, float)
    d = np.asarray(p1, float) - p0
    t0 = np.zeros(lo.shape[0])
    t1 = np.ones(lo.shape[0])
    for k in range(2):  # a tiny d[k] overflows to ±inf, which the min/max take as they should
        if d[k] == 0.0:
            inside = (p0[k] >= lo[:, k]) & (p0[k] <= hi[:, k])
            t1 = np.where(inside, t1, -1.0)
        else:
            with np.errstate(over="ignore"):
                ta = (lo[:, k] - p0[k]) / d[k]
                tb = (hi[:, k] - p0[k]) / d[k]
            t0 = np.maximum(t0, np.minimum(ta, tb))
            t1 = np.minimum(t1, np.maximum(ta, tb))
    return t0, t1


def crossed_and_touched(spec: GridSpec, p0, p1, eps: float = EPS):
    """(cells whose interior the segment crosses, cells it touches), as sets of flat indices."""
    t0, t1 = clip_to_boxes(p0, p1, *cell_boxes(spec, -eps))
    crossed = set(np.flatnonzero(t0 <= t1).tolist())
    t0, t1 = clip_to_boxes(p0, p1, *cell_boxes(spec, eps))
    touched = set(np.flatnonzero(t0 <= t1).tolist())
    return crossed, touched


def generic_walk(spec: GridSpec, p0, p1) -> list[int]:
    """The walk of a segment that passes no corner or edge: crossed cells by entry parameter."""
    crossed, touched = crossed_and_touched(spec, p0, p1)
    assert crossed == touched, "test geometry is not generic"
    t0, _ = clip_to_boxes(p0, p1, *cell_boxes(spec, 0.0))
    return sorted(crossed, key=lambda q: t0[q])


def cell_of(spec: GridSpec, p) -> int | None:
    """Flat index of the (half-open) cell holding point p, None off the grid.

    By ``world_to_cell``'s arithmetic, not ``contains``: a y a hair below the
    top edge (``-1e-52`` under ``oy + rows·res = 0``) rounds into row ``rows``,
    off the grid, and the walk follows ``world_to_cell``.
    """
    r, c = spec.world_to_cell(p[0], p[1], check=False)
    if not spec.in_bounds(r, c):
        return None
    return int(r) * spec.shape[1] + int(c)


def check_walk(spec: GridSpec, p0, p1, walk: list[int]) -> None:
    """Every property the walk of p0 → p1 must have, from the reference alone."""
    crossed, touched = crossed_and_touched(spec, p0, p1)
    got = set(walk)
    assert len(got) == len(walk), "a cell repeats"
    assert crossed <= got, f"cells crossed but not walked: {sorted(crossed - got)}"
    assert got <= touched, f"walked cells the segment does not touch: {sorted(got - touched)}"
    cols = spec.shape[1]
    rc = [divmod(q, cols) for q in walk]
    d = np.asarray(p1, float) - np.asarray(p0, float)
    for (r0, c0), (r1, c1) in itertools.pairwise(rc):
        # 4-connected, each step along the segment's direction.
        assert abs(r1 - r0) + abs(c1 - c0) == 1
        assert (r1 - r0) * d[1] >= 0
        assert (c1 - c0) * d[0] >= 0
    start, end = cell_of(spec, p0), cell_of(spec, p1)
    if start is not None:
        assert walk[0] == start
    if end is not None:
        assert walk[-1] == end
    # In order along the segment: entry parameters (widened squares) never decrease.
    if walk:
        t0, _ = clip_to_boxes(p0, p1, *cell_boxes(spec, EPS))
        assert np.all(np.diff(t0[walk]) >= -1e-6)


def walk_of(spec, p0, p1) -> list[int]:
    index, offsets = ray_cells(spec, np.asarray(p0, float), np.asarray([p1], float))
    assert offsets.tolist() == [0, index.shape[0]]
    return index.tolist()


# ------------------------------------------------------------------ the walk


@st.composite
def segments(draw):
    res = draw(st.sampled_from([0.25, 0.1, 0.05, 0.3, 0.125]))
    rows, cols = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    ox, oy = draw(st.sampled_from([(0.0, 0.0), (-0.7, 0.35), (1.0, -2.0)]))
    spec = GridSpec((ox, oy), res, (rows, cols))
    x_lo, x_hi = ox - 1.0, ox + cols * res + 1.0
    y_lo, y_hi = oy - 1.0, oy + rows * res + 1.0

    def lattice(axis_lo, n):
        # Corners, edge midpoints and centres: the degenerate places.
        k = draw(st.integers(-2, 2 * n + 2))
        return axis_lo + k * res / 2

    kind = draw(st.sampled_from(["random", "axis", "edge", "diagonal", "lattice", "hair",
                                 "zero"]))
    px = st.floats(x_lo, x_hi, allow_nan=False)
    py = st.floats(y_lo, y_hi, allow_nan=False)
    p0 = [draw(px), draw(py)]
    if kind == "random":
        p1 = [draw(px), draw(py)]
    elif kind == "axis":
        p1 = [draw(px), p0[1]] if draw(st.booleans()) else [p0[0], draw(py)]
    elif kind == "edge":  # along a cell edge
        if draw(st.booleans()):
            y = lattice(oy, rows) if draw(st.booleans()) else oy + draw(st.integers(0, rows)) * res
            p0, p1 = [draw(px), y], [draw(px), y]
        else:
            x = ox + draw(st.integers(0, cols)) * res
            p0, p1 = [x, draw(py)], [x, draw(py)]
    elif kind == "diagonal":  # through cell corners when the arithmetic is exact
        p0 = [lattice(ox, cols), lattice(oy, rows)]
        m = draw(st.integers(-14, 14)) * res / 2
        sy = draw(st.sampled_from([-1, 1]))
        p1 = [p0[0] + m, p0[1] + sy * m]
    elif kind == "lattice":
        p0 = [lattice(ox, cols), lattice(oy, rows)]
        p1 = [lattice(ox, cols), lattice(oy, rows)]
    elif kind == "hair":  # a hair off a lattice point: a subnormal or tiny direction component
        p0 = [lattice(ox, cols), lattice(oy, rows)]
        tiny = draw(st.sampled_from([5e-324, 1e-310, 1e-300, 1e-17]))
        p1 = [p0[0] + draw(st.sampled_from([-1, 0, 1])) * tiny, lattice(oy, rows)]
        if draw(st.booleans()):
            p1 = [lattice(ox, cols), p0[1] + draw(st.sampled_from([-1, 1])) * tiny]
    else:
        p1 = list(p0)
    return spec, p0, p1


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(segments())
def test_walk_matches_segment_square_reference(case) -> None:
    spec, p0, p1 = case
    check_walk(spec, p0, p1, walk_of(spec, p0, p1))


@settings(max_examples=100, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3),
       st.sampled_from([0.05, 0.1, 0.3]))
def test_generic_walk_is_exactly_the_crossed_cells(x0, y0, x1, y1, res) -> None:
    """A segment that meets no corner: the walk is the crossed cells, in order, nothing else."""
    spec = GridSpec((-2.0, -2.0), res, (int(4 / res), int(4 / res)))
    crossed, touched = crossed_and_touched(spec, (x0, y0), (x1, y1))
    if crossed != touched:  # a corner or edge within EPS: check_walk's subject, not this one
        return
    assert walk_of(spec, (x0, y0), (x1, y1)) == generic_walk(spec, (x0, y0), (x1, y1))


def test_corner_tie_takes_the_row_step_first() -> None:
    """Diagonals through exact corners, all four directions: (r±1, c) before (r±1, c±1)."""
    spec = GridSpec((0.0, 0.0), 0.25, (4, 4))
    cases = {
        ((0.125, 0.125), (0.875, 0.875)): [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2), (3, 2), (3, 3)],
        ((0.125, 0.875), (0.875, 0.125)): [(3, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2), (0, 3)],
        ((0.875, 0.875), (0.125, 0.125)): [(3, 3), (2, 3), (2, 2), (1, 2), (1, 1), (0, 1), (0, 0)],
        ((0.875, 0.125), (0.125, 0.875)): [(0, 3), (1, 3), (1, 2), (2, 2), (2, 1), (3, 1), (3, 0)],
    }
    for (p0, p1), want in cases.items():
        got = [divmod(q, 4) for q in walk_of(spec, p0, p1)]
        assert got == want, (p0, p1)
        check_walk(spec, p0, p1, walk_of(spec, p0, p1))


def test_edges_endpoints_and_clipping_by_hand() -> None:
    spec = GridSpec((0.0, 0.0), 0.25, (4, 4))
    # Along the edge y = 0.25, either way: the half-open row 1.
    assert walk_of(spec, (0.125, 0.25), (0.875, 0.25)) == [4, 5, 6, 7]
    assert walk_of(spec, (0.875, 0.25), (0.125, 0.25)) == [7, 6, 5, 4]
    # An endpoint on an edge: its half-open cell, reached or not.
    assert walk_of(spec, (0.1, 0.1), (0.5, 0.1)) == [0, 1, 2]
    assert walk_of(spec, (0.9, 0.1), (0.5, 0.1)) == [3, 2]
    # Zero length: the point's cell; off the grid: nothing.
    assert walk_of(spec, (0.3, 0.3), (0.3, 0.3)) == [5]
    assert walk_of(spec, (-0.3, 0.3), (-0.3, 0.3)) == []
    # Through the grid from far outside, both ends off it; beside it: nothing.
    assert walk_of(spec, (-1e6, 0.1), (1e6, 0.1)) == [0, 1, 2, 3]
    assert walk_of(spec, (-1.0, 1.0), (2.0, 1.0)) == []  # the top edge is outside (half-open)
    assert walk_of(spec, (-1.0, 2.0), (2.0, 2.0)) == []
    # A hair off an edge: a crossing at t = 0 (no NaN from a subnormal direction).
    assert walk_of(spec, (0.1, 0.0), (0.9, -1e-310)) == [0]
    assert walk_of(spec, (0.9, -1e-310), (0.1, 0.0)) == [0]
    assert walk_of(spec, (0.1, 0.0), (0.9, 5e-324)) == [0, 1, 2, 3]
    assert walk_of(spec, (0.0, 0.1), (-5e-324, 0.9)) == [0]


def test_ray_cells_many_rays_offsets_and_validation() -> None:
    rng = np.random.default_rng(5)
    spec = GridSpec((0.0, 0.0), 0.1, (30, 40))
    p0 = rng.uniform(-1, 5, (200, 3))
    p1 = rng.uniform(-1, 5, (200, 3))
    index, offsets = ray_cells(spec, p0, p1)
    assert offsets.shape == (201,)
    assert offsets[0] == 0
    assert offsets[-1] == index.shape[0]
    for i in range(200):
        assert index[offsets[i]:offsets[i + 1]].tolist() == walk_of(spec, p0[i, :2], p1[i, :2])
    # One origin for all rays equals the origin repeated.
    a = ray_cells(spec, p0[0], p1)
    b = ray_cells(spec, np.repeat(p0[:1], 200, axis=0), p1)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    for bad, msg in [
        ((np.zeros((3, 4)), np.zeros((3, 2))), "origins"),
        ((np.zeros((3, 2)), np.zeros(2)), "endpoints"),
        ((np.zeros((2, 2)), np.zeros((3, 2))), "origins has 2 rows"),
        ((np.zeros(2), [[0.0, np.nan]]), "not finite"),
        ((np.zeros(2), [[0.0, np.inf]]), "not finite"),
    ]:
        with pytest.raises(ValueError, match=msg):
            ray_cells(spec, *bad)
    with pytest.raises(ValueError, match="GridSpec"):
        ray_cells((0, 0, 1), np.zeros(2), np.zeros((1, 2)))
    empty, off = ray_cells(spec, np.zeros(2), np.zeros((0, 2)))
    assert empty.size == 0
    assert off.tolist() == [0]


# ------------------------------------------------------------------ insert_rays


def expected_scan(spec: GridSpec, origins, endpoints, max_range=None):
    """Occupied and free cell sets of insertPointCloud's rule, from the generic reference walk."""
    occ: set[int] = set()
    free: set[int] = set()
    for p0, p1 in zip(origins, endpoints, strict=True):
        v = np.asarray(p1, float) - np.asarray(p0, float)
        length = float(np.hypot(*v))
        end = np.asarray(p1, float)
        if max_range is not None and length > max_range:
            end = np.asarray(p0, float) + v * (max_range / length)
        else:
            q = cell_of(spec, end)
            if q is not None:
                occ.add(q)
        walk = generic_walk(spec, p0, end)
        last = cell_of(spec, end)
        free |= {q for q in walk if q != last}
    return occ, free - occ


def random_rays(rng, spec: GridSpec, n: int, one_origin: bool):
    xmin, xmax, ymin, ymax = spec.extent
    if one_origin:
        o = np.array([rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)])
        origins = np.repeat(o[None], n, axis=0)
    else:
        origins = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    ang = rng.uniform(-math.pi, math.pi, n)
    dist = rng.uniform(0.0, 0.6 * (xmax - xmin), n)
    ends = origins + dist[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    return origins, ends


@pytest.mark.parametrize("max_range", [None, 0.8])
@pytest.mark.parametrize("one_origin", [True, False])
def test_insert_rays_both_grids_equal_the_reference(max_range, one_origin) -> None:
    rng = np.random.default_rng(11 if one_origin else 12)
    spec = GridSpec((-0.3, 0.2), 0.1, (25, 30))
    origins, ends = random_rays(rng, spec, 60, one_origin)
    occ, free = expected_scan(spec, origins, ends, max_range)
    assert occ
    assert free
    o, f = scan_cells(spec, origins[0] if one_origin else origins, ends, max_range=max_range)
    assert set(o.tolist()) == occ
    assert len(o) == len(occ)
    assert set(f.tolist()) == free
    assert len(f) == len(free)

    n = spec.shape[0] * spec.shape[1]
    want_lo = np.zeros(n)
    want_lo[list(occ)] = logit(0.7)
    want_lo[list(free)] = logit(0.4)
    bayes = BayesGrid(spec)
    assert bayes.insert_rays(origins, ends, max_range=max_range) == len(occ) + len(free)
    np.testing.assert_allclose(bayes.log_odds.reshape(-1), want_lo, atol=1e-6)
    np.testing.assert_array_equal(bayes.observed.reshape(-1), want_lo != 0)

    want_p = np.full(n, 0.5)
    want_p[list(occ)] = 0.7
    want_p[list(free)] = 0.4
    ds = DSGrid(spec)
    ds.insert_rays(np.column_stack([origins, np.ones(60)]), ends, max_range=max_range)
    np.testing.assert_allclose(ds.pignistic().reshape(-1), want_p, atol=1e-6)
    np.testing.assert_allclose(ds.masses[..., 0].reshape(-1)[list(occ)], 0.4, atol=1e-6)
    np.testing.assert_allclose(ds.masses[..., 1].reshape(-1)[list(free)], 0.2, atol=1e-6)
    np.testing.assert_array_equal(ds.observed, bayes.observed)


def test_insert_rays_hit_free_and_octomap_defaults_by_hand() -> None:
    spec = GridSpec((0.0, 0.0), 0.25, (4, 8))
    g = BayesGrid(spec)
    # Along row 0 from column 0 to column 5: 0..4 free, 5 occupied.
    assert g.insert_rays(np.array([0.1, 0.1]), np.array([[1.4, 0.1]])) == 6
    lo = g.log_odds[0]
    np.testing.assert_allclose(lo[:5], logit(0.4), rtol=1e-6)
    assert lo[5] == pytest.approx(logit(0.7), rel=1e-6)
    assert np.all(lo[6:] == 0)
    assert np.all(g.log_odds[1:] == 0)
    assert g.prob()[0, 5] == pytest.approx(0.7, abs=1e-6)
    # Other probabilities: logit(p) exactly, and the clamp after repeats.
    g = BayesGrid(spec)
    for k in range(1, 7):
        g.insert_rays([0.1, 0.1], [[1.4, 0.1]], p_hit=0.9, p_miss=0.2)
        assert g.log_odds[0, 5] == pytest.approx(min(k * logit(0.9), g.lo_max), rel=1e-6)
        assert g.log_odds[0, 0] == pytest.approx(max(k * logit(0.2), g.lo_min), rel=1e-6)


def test_max_range_truncates_and_marks_nothing_occupied() -> None:
    spec = GridSpec((0.0, 0.0), 0.25, (1, 8))
    g = BayesGrid(spec)
    # Cut at 0.6 m: the cut point x = 0.7 lies in column 2, which gets nothing.
    g.insert_rays([0.1, 0.1], [[1.6, 0.1]], max_range=0.6)
    np.testing.assert_allclose(g.log_odds[0, :2], logit(0.4), rtol=1e-6)
    assert np.all(g.log_odds[0, 2:] == 0)
    assert g.observed[0].tolist() == [True, True] + [False] * 6
    # A ray exactly max_range long is a measurement: its end is occupied.
    g = BayesGrid(spec)
    g.insert_rays([0.125, 0.125], [[0.625, 0.125]], max_range=0.5)
    assert g.log_odds[0, 2] == pytest.approx(logit(0.7), rel=1e-6)
    # Per-ray limits.
    o, f = scan_cells(spec, [0.1, 0.1], [[1.6, 0.1], [1.6, 0.1]], max_range=[0.6, 5.0])
    assert o.tolist() == [6]
    assert sorted(f.tolist()) == [0, 1, 2, 3, 4, 5]


def test_occupied_wins_and_each_cell_once_per_call() -> None:
    spec = GridSpec((0.0, 0.0), 0.25, (1, 8))
    ends = np.array([[1.1, 0.1], [0.6, 0.1]])  # the second ends on the first one's path
    g = BayesGrid(spec)
    g.insert_rays([0.1, 0.1], ends)
    lo = g.log_odds[0]
    np.testing.assert_allclose(lo[[0, 1, 3]], logit(0.4), rtol=1e-6)
    np.testing.assert_allclose(lo[[2, 4]], logit(0.7), rtol=1e-6)
    # Fifty copies of the same rays: still one update per cell.
    many = BayesGrid(spec)
    many.insert_rays([0.1, 0.1], np.repeat(ends, 50, axis=0))
    np.testing.assert_array_equal(many.log_odds, g.log_odds)
    # The same cell as endpoint and free in one call, in a DS grid: BetP = p_hit.
    ds = DSGrid(spec)
    ds.insert_rays([0.1, 0.1], ends)
    np.testing.assert_allclose(ds.pignistic()[0, [2, 4]], 0.7, atol=1e-6)
    np.testing.assert_allclose(ds.pignistic()[0, [0, 1, 3]], 0.4, atol=1e-6)
    # A zero-length ray: its cell occupied, nothing freed (as computeRayKeys).
    g = BayesGrid(spec)
    g.insert_rays([0.3, 0.1], [[0.3, 0.1]])
    assert np.flatnonzero(g.log_odds[0]).tolist() == [1]
    assert g.log_odds[0, 1] > 0


def test_insert_rays_off_grid_parts_are_dropped() -> None:
    spec = GridSpec((0.0, 0.0), 0.25, (2, 2))
    g = BayesGrid(spec)
    g.insert_rays([-1.0, 0.1], [[3.0, 0.1]])  # crosses row 0, both ends off the grid
    np.testing.assert_allclose(g.log_odds[0], logit(0.4), rtol=1e-6)
    assert np.all(g.log_odds[1] == 0)
    g.insert_rays([-1.0, 5.0], [[3.0, 5.0]])  # misses the grid
    assert np.all(g.log_odds[1] == 0)


@pytest.mark.parametrize("grid_cls", [BayesGrid, DSGrid])
def test_insert_rays_bad_input_leaves_the_grid_unchanged(grid_cls) -> None:
    spec = GridSpec((0.0, 0.0), 0.25, (4, 4))
    g = grid_cls(spec)
    ok = np.array([[0.5, 0.5]])
    for kwargs, msg in [
        (dict(origins=[0.1, 0.1], endpoints=np.zeros((2, 4))), "endpoints"),
        (dict(origins=[0.1], endpoints=ok), "origins"),
        (dict(origins=[0.1, np.nan], endpoints=ok), "not finite"),
        (dict(origins=[0.1, 0.1], endpoints=[[np.inf, 0.0]]), "not finite"),
        (dict(origins=[0.1, 0.1], endpoints=ok, max_range=0.0), "max_range"),
        (dict(origins=[0.1, 0.1], endpoints=ok, max_range=-1.0), "max_range"),
        (dict(origins=[0.1, 0.1], endpoints=ok, max_range=np.nan), "max_range"),
        (dict(origins=[0.1, 0.1], endpoints=ok, max_range=np.inf), "max_range"),
        (dict(origins=[0.1, 0.1], endpoints=ok, p_hit=1.0), "p_hit"),
        (dict(origins=[0.1, 0.1], endpoints=ok, p_miss=0.0), "p_miss"),
        (dict(origins=[0.1, 0.1], endpoints=ok, p_hit=0.5), "p_miss < 0.5 < p_hit"),
        (dict(origins=[0.1, 0.1], endpoints=ok, p_miss=0.6), "p_miss < 0.5 < p_hit"),
    ]:
        with pytest.raises(ValueError, match=msg):
            g.insert_rays(**kwargs)
    assert not g.observed.any()
    with pytest.raises(ValueError, match="p_hit"):
        ray_evidence(spec, [0.1, 0.1], ok, p_hit=True)


# ------------------------------------------------------------------ first-hit casting


def brute_cast(occupied, spec, p0, u, max_range):
    """First occupied cell along the generic walk: (distance, cell, cells traversed)."""
    p1 = np.asarray(p0) + u * max_range
    walk = generic_walk(spec, p0, p1)
    t0, _ = clip_to_boxes(p0, p1, *cell_boxes(spec, 0.0))
    for k, q in enumerate(walk):
        if occupied.flat[q]:
            return float(t0[q]) * max_range, q, walk[: k + 1]
    return max_range, -1, walk


def test_cast_rays_and_visible_cells_equal_brute_force() -> None:
    rng = np.random.default_rng(3)
    spec = GridSpec((-1.0, 0.5), 0.1, (30, 35))
    occupied = rng.random(spec.shape) < 0.04
    n = 120
    xmin, xmax, ymin, ymax = spec.extent
    origins = np.column_stack([rng.uniform(xmin - 0.5, xmax, n), rng.uniform(ymin, ymax + 0.5, n)])
    angles = rng.uniform(-math.pi, math.pi, n)
    max_range = rng.uniform(0.2, 3.0, n)
    got = cast_rays(occupied, spec, origins, angles, max_range, return_cells=True)
    mask = np.zeros(spec.shape[0] * spec.shape[1], bool)
    for i in range(n):
        u = np.array([math.cos(angles[i]), math.sin(angles[i])])
        dist, cell, walk = brute_cast(occupied, spec, origins[i], u, max_range[i])
        assert got.hit[i] == (cell >= 0)
        assert got.cell[i] == cell
        assert got.distance[i] == pytest.approx(dist, abs=1e-9)
        np.testing.assert_allclose(got.endpoint[i], origins[i] + dist * u, atol=1e-9)
        assert got.index[got.offsets[i]:got.offsets[i + 1]].tolist() == walk
        mask[walk] = True
    assert got.hit.any()
    assert not got.hit.all()
    vis = visible_cells(occupied, spec, origins, angles, max_range)
    np.testing.assert_array_equal(vis.reshape(-1), mask)
    # Direction vectors (any length) give the same as angles; so does no return_cells.
    vec = 3.0 * np.column_stack([np.cos(angles), np.sin(angles)])
    again = cast_rays(occupied, spec, origins, vec, max_range)
    np.testing.assert_allclose(again.distance, got.distance, atol=1e-12)
    np.testing.assert_array_equal(again.cell, got.cell)
    assert again.index is None
    assert again.offsets is None


def test_cast_rays_by_hand() -> None:
    spec = GridSpec((0.0, 0.0), 0.25, (4, 4))
    occ = np.zeros((4, 4), bool)
    occ[0, 3] = True
    occ[2, 0] = True
    hits = cast_rays(occ, spec, [0.1, 0.1], [0.0, math.pi / 2, math.pi], 2.0)
    np.testing.assert_allclose(hits.distance, [0.65, 0.4, 2.0])
    assert hits.hit.tolist() == [True, True, False]
    assert hits.cell.tolist() == [3, 8, -1]
    np.testing.assert_allclose(hits.endpoint, [[0.75, 0.1], [0.1, 0.5], [-1.9, 0.1]])
    # Starting inside an occupied cell: distance 0.
    start = cast_rays(occ, spec, [0.8, 0.1], [1.0], 1.0)
    assert start.distance[0] == 0.0
    assert start.cell[0] == 3
    # A 360-beam perfect lidar in an empty room sees every cell within range.
    empty = np.zeros((4, 4), bool)
    vis = visible_cells(empty, spec, [0.5, 0.5], np.linspace(0, 2 * math.pi, 360,
                                                             endpoint=False), 5.0)
    assert vis.all()
    for bad, msg in [
        (dict(occupied=np.zeros((3, 4), bool)), "shape"),
        (dict(occupied=np.zeros((4, 4))), "bool"),
        (dict(angles_or_directions=[[0.0, 0.0]]), "zero"),
        (dict(angles_or_directions=[np.nan]), "NaN"),
        (dict(angles_or_directions=np.zeros((2, 3))), "angles"),
        (dict(max_range=0.0), "max_range"),
        (dict(max_range=[1.0, 2.0]), "max_range"),
        (dict(origins=[[0.1, 0.1], [0.2, 0.2]]), "origins has 2 rows"),
    ]:
        args = dict(occupied=occ, spec=spec, origins=[0.1, 0.1], angles_or_directions=[0.0],
                    max_range=1.0)
        args.update(bad)
        with pytest.raises(ValueError, match=msg):
            cast_rays(**args)
        with pytest.raises(ValueError, match=msg):
            visible_cells(**args)


# ------------------------------------------------------------------ landmark free rays


def test_landmark_free_rays_are_the_exact_walk() -> None:
    """Stereo free evidence: every cell the stopped camera → landmark segment crosses."""
    rng = np.random.default_rng(21)
    spec = GridSpec((0.0, 0.0), 0.05, (60, 80))
    cfg = StereoConfig()
    cam = np.array([1.03, 1.21, 0.3])
    n = 40
    ang = rng.uniform(-math.pi, math.pi, n)
    dist = rng.uniform(0.3, 3.0, n)
    pts = np.column_stack([cam[0] + dist * np.cos(ang), cam[1] + dist * np.sin(ang),
                           np.full(n, 0.3)])
    sigma = 0.004 + 0.01 * dist**2  # grows with range, as the depth error does
    cov = np.zeros((n, 3, 3))
    cov[:, 0, 0] = cov[:, 1, 1] = cov[:, 2, 2] = sigma**2
    ev = landmark_evidence(Landmarks(pts, cov, cam), spec, cfg)
    occ = set(ev.index[ev.phi_o > 0].tolist())
    want: set[int] = set()
    for p, s in zip(pts, sigma, strict=True):
        v = p[:2] - cam[:2]
        length = float(np.hypot(*v))
        stop = length - cfg.free_stop_sigmas * s  # isotropic: sqrt(uᵀΣu) = σ
        want |= set(generic_walk(spec, cam[:2], cam[:2] + v * (stop / length)))
    assert set(ev.index[ev.phi_e > 0].tolist()) == want - occ


# ------------------------------------------------------------------ against OctoMap


def octomap_slice(tree, res: float) -> dict[tuple[int, int], float]:
    """(row, col) -> log-odds of every leaf of a one-voxel-thick tree at z in [0, res)."""
    out = {}
    for leaf in tree.begin_leafs():
        assert leaf.getSize() == pytest.approx(res)  # nothing pruned in a slice
        x, y, z = leaf.getCoordinate()
        assert 0.0 <= z < res
        out[(math.floor(y / res), math.floor(x / res))] = leaf.current_node.getLogOdds()
    return out


def near_lattice(p0, p1, res: float, tol: float) -> bool:
    """Whether the segment passes within tol of a cell corner, or an end within tol of an edge.

    There OctoMap's float32 arithmetic and ours may round differently; the
    rule itself is tested on exact geometry.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    for p in (p0, p1):
        f = p / res
        if np.any(np.abs(f - np.round(f)) < tol / res):
            return True
    lo = np.floor(np.minimum(p0, p1) / res) - 1
    hi = np.floor(np.maximum(p0, p1) / res) + 2
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0]) * res, np.arange(lo[1], hi[1]) * res)
    corners = np.column_stack([gx.ravel(), gy.ravel()])
    d = p1 - p0
    length2 = float(d @ d)
    if length2 == 0:
        return False
    t = np.clip((corners - p0) @ d / length2, 0.0, 1.0)
    dist = np.hypot(*(p0 + t[:, None] * d - corners).T)
    return bool(np.any(dist < tol))


@pytest.mark.parametrize("res", [0.05, 0.125])
def test_insert_rays_equals_octomap_insert_point_cloud(res) -> None:
    octomap = pytest.importorskip("pyoctomap")
    rng = np.random.default_rng(7)
    spec = GridSpec((0.0, 0.0), res, (round(4.0 / res), round(4.0 / res)))
    tree = octomap.OcTree(res)
    tree.setClampingThresMin(0.12)  # BayesGrid's clamp
    tree.setClampingThresMax(0.97)
    grid = BayesGrid(spec)
    z = 0.5 * res
    n_rays = 0
    for scan in range(6):
        origin = rng.uniform(0.5, 3.5, 2).astype(np.float32).astype(np.float64)
        ang = rng.uniform(-math.pi, math.pi, 300)
        dist = rng.uniform(0.0, 2.5, 300)
        ends = origin + dist[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
        ends = np.clip(ends, 0.01, 3.99).astype(np.float32).astype(np.float64)  # what OctoMap keeps
        keep = [i for i in range(300) if not near_lattice(origin, ends[i], res, 1e-4 * res)]
        ends = ends[keep]
        n_rays += len(keep)
        max_range = 1.5 if scan % 2 else None
        cloud = np.column_stack([ends, np.full(len(keep), z)])
        tree.insertPointCloud(cloud, np.array([*origin, z]),
                              max_range=-1.0 if max_range is None else max_range)
        grid.insert_rays(origin, ends, max_range=max_range)
    assert n_rays > 1500
    theirs = octomap_slice(tree, res)
    rows, cols = np.nonzero(grid.observed)
    ours = {(int(r), int(c)): float(grid.log_odds[r, c]) for r, c in zip(rows, cols, strict=True)}
    assert set(ours) == set(theirs)
    for key, value in theirs.items():
        assert ours[key] == pytest.approx(value, abs=1e-5), key


def test_tie_and_edge_rules_equal_octomap() -> None:
    octomap = pytest.importorskip("pyoctomap")
    res = 0.25
    spec = GridSpec((0.0, 0.0), res, (4, 4))
    z = 0.125
    rays = [((0.125, 0.125), (0.875, 0.875)), ((0.125, 0.875), (0.875, 0.125)),
            ((0.875, 0.875), (0.125, 0.125)), ((0.875, 0.125), (0.125, 0.875)),
            ((0.125, 0.25), (0.875, 0.25)), ((0.875, 0.25), (0.125, 0.25)),
            ((0.25, 0.125), (0.25, 0.875)), ((0.1, 0.1), (0.5, 0.1)), ((0.9, 0.1), (0.5, 0.1)),
            ((0.3, 0.3), (0.3, 0.3)), ((0.125, 0.125), (0.625, 0.375))]
    for p0, p1 in rays:
        tree = octomap.OcTree(res)
        tree.insertPointCloud(np.array([[*p1, z]]), np.array([*p0, z]))
        theirs = octomap_slice(tree, res)
        occ, free = scan_cells(spec, p0, [p1])
        ours = {divmod(int(q), 4): logit(0.7) for q in occ}
        ours.update({divmod(int(q), 4): logit(0.4) for q in free})
        assert set(ours) == set(theirs), (p0, p1)
        for key, value in theirs.items():
            assert ours[key] == pytest.approx(value, abs=1e-6)
