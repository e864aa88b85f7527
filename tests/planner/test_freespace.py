"""planner.freespace against an independent clearance (k-d tree) and hand-made grids."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sonarsift.fusion import GridSpec
from sonarsift.planner import (
    clear_discs,
    clearance,
    clearance_grid,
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
