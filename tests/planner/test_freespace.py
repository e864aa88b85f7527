"""planner.freespace against independent references (k-d tree, brute force, BFS) and hand grids."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sonarsift.fusion import GridSpec
from sonarsift.planner import (
    clear_discs,
    clearance,
    clearance_grid,
    components_touching,
    draw_goal,
    draw_start,
    free_for_robot,
    nearest_reachable,
    reachable_component,
)

SPEC = GridSpec((0.0, 0.0), 0.1, (12, 15))


@settings(max_examples=60, deadline=None)
@given(occ=arrays(bool, SPEC.shape, elements=st.booleans()))
def test_clearance_grid_equals_the_kd_tree_clearance_at_cell_centres(occ):
    if not occ.any():
        assert np.isinf(clearance_grid(occ, SPEC)).all()
        return
    xs, ys = SPEC.cell_centres()
    pts = np.stack([xs.ravel(), ys.ravel()], 1)
    want = clearance(pts, occ, SPEC).reshape(SPEC.shape)  # 0 on occupied cells
    np.testing.assert_allclose(clearance_grid(occ, SPEC), want, atol=1e-9)


def _two_rooms():
    occ = np.zeros(SPEC.shape, bool)
    occ[:, 7] = True  # a wall splits the grid into x < 0.7 and x > 0.8
    return occ


def test_free_for_robot_keeps_the_radius_from_every_occupied_cell():
    occ = _two_rooms()
    free = free_for_robot(occ, SPEC, 0.2)
    # Column 7 is the wall; the clearance of column c is 0.1·|c − 7| − 0.05.
    cols = np.nonzero(free.any(axis=0))[0]
    np.testing.assert_array_equal(cols, [0, 1, 2, 3, 4, 10, 11, 12, 13, 14])
    with pytest.raises(ValueError, match="radius"):
        free_for_robot(occ, SPEC, -1.0)


def test_reachable_component_is_one_side_of_the_wall():
    free = free_for_robot(_two_rooms(), SPEC, 0.0)
    left = reachable_component(free, SPEC, (0.25, 0.55))
    assert left[:, :7].all()
    assert not left[:, 7:].any()
    # Standing in the wall: the nearest free cell's side (x = 0.75 is nearer the right).
    assert reachable_component(free, SPEC, (0.79, 0.5)).any()
    assert not reachable_component(free, SPEC, (0.75, 0.5), snap=False).any()
    with pytest.raises(ValueError, match="no cell is free"):
        reachable_component(np.zeros(SPEC.shape, bool), SPEC, (0.5, 0.5))


def test_nearest_reachable_stays_on_the_robots_side():
    free = free_for_robot(_two_rooms(), SPEC, 0.0)
    # The goal is across the wall: the nearest reachable cell is the last column before it.
    got = nearest_reachable(free, SPEC, (0.15, 0.55), (1.2, 0.55))
    assert got == pytest.approx((0.65, 0.55))
    assert nearest_reachable(free, SPEC, (0.6, 0.55), (1.2, 0.55), min_distance=0.3) is None
    assert nearest_reachable(free, SPEC, (0.75, 0.55), (1.2, 0.55)) is None  # start in the wall


def test_clear_discs_lowers_only_cells_within_the_radius():
    grid = np.ones(SPEC.shape, np.float32)
    out = clear_discs(grid, SPEC, [(0.55, 0.55)], 0.11, 0.4)
    xs, ys = SPEC.cell_centres()
    inside = np.hypot(xs - 0.55, ys - 0.55) <= 0.11
    assert inside.sum() == 5  # the centre cell and its four neighbours
    np.testing.assert_array_equal(out[inside], np.float32(0.4))
    np.testing.assert_array_equal(out[~inside], 1.0)
    assert grid.min() == 1.0  # the input is untouched


def test_strict_free_for_robot_leaves_out_cells_exactly_at_the_radius():
    occ = _two_rooms()
    # Columns 6 and 8 are 0.1 − 0.05 = 0.05 m clear, exactly the radius.
    loose = np.nonzero(free_for_robot(occ, SPEC, 0.05).any(axis=0))[0]
    strict = np.nonzero(free_for_robot(occ, SPEC, 0.05, strict=True).any(axis=0))[0]
    np.testing.assert_array_equal(loose, [0, 1, 2, 3, 4, 5, 6, 8, 9, 10, 11, 12, 13, 14])
    np.testing.assert_array_equal(strict, [0, 1, 2, 3, 4, 5, 9, 10, 11, 12, 13, 14])
    # Radius 0 strict is still every unoccupied cell: clearance is at least half a cell.
    np.testing.assert_array_equal(free_for_robot(occ, SPEC, 0.0, strict=True), ~occ)


def _centre_distances(occ: np.ndarray) -> np.ndarray:
    """Distance of every cell centre to the nearest occupied cell centre (brute force)."""
    xs, ys = SPEC.cell_centres()
    ox, oy = xs[occ], ys[occ]
    d = np.hypot(xs[..., None] - ox, ys[..., None] - oy)
    return d.min(axis=-1)


@settings(max_examples=60, deadline=None)
@given(occ=arrays(bool, SPEC.shape, elements=st.booleans()),
       distance=st.floats(0.0, 0.6, allow_nan=False))
def test_the_centre_distance_rule_in_the_freespace_convention(occ, distance):
    # The module docstring's translation: centre distance > d  <=>
    # free_for_robot(occ, spec, max(d − res/2, 0), strict=True).
    occ[0, 0] = True
    centre = _centre_distances(occ)
    assume(np.all(np.abs(centre - distance) > 1e-9))  # no ties, where rounding decides
    got = free_for_robot(occ, SPEC, max(distance - 0.05, 0.0), strict=True)
    np.testing.assert_array_equal(got, centre > distance)


def _components(free: np.ndarray) -> np.ndarray:
    """8-connected component labels by breadth-first search (0 = not free)."""
    labels = np.zeros(free.shape, int)
    n = 0
    for seed in zip(*np.nonzero(free), strict=True):
        if labels[seed]:
            continue
        n += 1
        labels[seed] = n
        todo = [seed]
        while todo:
            r, c = todo.pop()
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if (0 <= rr < free.shape[0] and 0 <= cc < free.shape[1]
                            and free[rr, cc] and not labels[rr, cc]):
                        labels[rr, cc] = n
                        todo.append((rr, cc))
    return labels


def _cell(xy) -> tuple[int, int]:
    return round(xy[1] / 0.1 - 0.5), round(xy[0] / 0.1 - 0.5)


def _is_centre(xy) -> bool:
    r, c = _cell(xy)
    return bool(np.allclose(SPEC.cell_to_world(r, c), xy, atol=1e-12))


@settings(max_examples=60, deadline=None)
@given(occ=arrays(bool, SPEC.shape, elements=st.booleans()),
       margin=arrays(bool, SPEC.shape, elements=st.booleans()),
       seed=st.integers(0, 2**32 - 1))
def test_draw_start_picks_a_pool_cell_with_somewhere_to_go(occ, margin, seed):
    free = ~occ
    pool = free & margin
    labels = _components(free)
    sizes = np.bincount(labels[pool], minlength=labels.max() + 1)
    ok = pool & (sizes[labels] > 1) & (labels > 0)
    rng = np.random.default_rng(seed)
    if not ok.any():
        with pytest.raises(ValueError, match="wide enough"):
            draw_start(free, SPEC, rng, pool=pool)
        return
    xy = draw_start(free, SPEC, rng, pool=pool)
    assert _is_centre(xy)
    assert ok[_cell(xy)]
    # One rng.integers draw over the eligible cells (row-major), nothing else.
    twin = np.random.default_rng(seed)
    k = np.flatnonzero(ok)[twin.integers(int(ok.sum()))]
    assert _cell(xy) == np.unravel_index(k, SPEC.shape)
    assert rng.random() == twin.random()


def test_draw_start_with_a_goal_stays_in_the_goals_room_and_covers_it():
    free = free_for_robot(_two_rooms(), SPEC, 0.0)
    rng = np.random.default_rng(0)
    goal = (1.25, 0.55)  # the right room: x > 0.8
    drawn = {_cell(draw_start(free, SPEC, rng, goal=goal)) for _ in range(2000)}
    want = {(int(r), int(c)) for r, c in zip(*np.nonzero(free[:, 8:]), strict=True)}
    assert drawn == {(r, c + 8) for r, c in want}  # uniform: every cell of the room comes up
    with pytest.raises(ValueError, match="reachable from the goal"):
        draw_start(free, SPEC, rng, goal=(0.75, 0.55))  # a goal in the wall
    one = np.zeros(SPEC.shape, bool)
    one[3, 3] = True
    with pytest.raises(ValueError, match="room for a goal"):
        draw_start(one, SPEC, rng)  # a single cell: nowhere else to go


@settings(max_examples=60, deadline=None)
@given(occ=arrays(bool, SPEC.shape, elements=st.booleans()),
       seed=st.integers(0, 2**32 - 1),
       start=st.tuples(st.integers(0, 11), st.integers(0, 14)),
       min_distance=st.floats(0.0, 2.0), fallback=st.floats(0.0, 0.5),
       quantile=st.sampled_from([0.0, 0.5, 0.75]))
def test_draw_goal_obeys_component_distance_and_quantile(occ, seed, start, min_distance,
                                                        fallback, quantile):
    occ[start] = False
    free = ~occ
    sxy = tuple(float(v) for v in SPEC.cell_to_world(*start))
    labels = _components(free)
    comp = labels == labels[start]
    xs, ys = SPEC.cell_centres()
    d = np.hypot(xs - sxy[0], ys - sxy[1])
    keep = comp & (d >= np.quantile(d[comp], quantile))
    far = keep & (d >= min_distance)
    ok = far if far.any() else keep & (d > fallback)
    rng = np.random.default_rng(seed)
    if not ok.any():
        with pytest.raises(ValueError, match="no goal cell reachable"):
            draw_goal(free, SPEC, sxy, rng, min_distance=min_distance,
                      fallback_distance=fallback, far_quantile=quantile)
        return
    g = draw_goal(free, SPEC, sxy, rng, min_distance=min_distance, fallback_distance=fallback,
                  far_quantile=quantile)
    assert _is_centre(g)
    assert ok[_cell(g)]
    twin = np.random.default_rng(seed)
    k = np.flatnonzero(ok)[twin.integers(int(ok.sum()))]
    assert _cell(g) == np.unravel_index(k, SPEC.shape)


def test_draw_goal_snaps_a_start_in_a_wall_and_checks_its_arguments():
    occ = _two_rooms()
    occ[:, 6] = True  # a wall two cells thick, columns 6 and 7
    free = free_for_robot(occ, SPEC, 0.0)
    rng = np.random.default_rng(1)
    # The start's cell (column 7) is one cell from the right room, two from the left.
    for _ in range(50):
        assert draw_goal(free, SPEC, (0.75, 0.55), rng)[0] > 0.8
    pool = np.zeros(SPEC.shape, bool)
    pool[5, 12] = True
    assert draw_goal(free, SPEC, (1.25, 0.15), rng, pool=pool) == pytest.approx((1.25, 0.55))
    for kwargs, match in [({"min_distance": -1.0}, "min_distance"),
                          ({"fallback_distance": float("nan")}, "fallback_distance"),
                          ({"far_quantile": 1.0}, "far_quantile"),
                          ({"pool": np.ones((3, 3), bool)}, "pool has shape")]:
        with pytest.raises(ValueError, match=match):
            draw_goal(free, SPEC, (0.25, 0.55), rng, **kwargs)


@settings(max_examples=60, deadline=None)
@given(arrays(bool, (9, 11)), arrays(bool, (9, 11)))
def test_components_touching_equals_a_flood_from_the_seeds(mask, seeds):
    # The flood (scipy's binary propagation inside the mask) is the definition.
    from scipy import ndimage

    want = ndimage.binary_propagation(seeds & mask, structure=np.ones((3, 3), bool), mask=mask)
    np.testing.assert_array_equal(components_touching(mask, seeds), want)


def test_components_touching_refuses_shapes_that_differ():
    with pytest.raises(ValueError, match="shape"):
        components_touching(np.ones((3, 3), bool), np.ones((3, 4), bool))
