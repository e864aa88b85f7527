"""Open-loop plans keep to observed free space; replanning plans may cross the unknown.

A 6 m x 4 m room, free (P = 0.2) except an unobserved band (P = 1/2) across
its middle with a known free gap at one end: the straight line from start to
goal crosses the band, the known route detours through the gap.
"""

import itertools

import numpy as np

from sonarsift import planner
from sonarsift.experiment.survey import open_loop_plan_config, plan_config
from sonarsift.fusion import GridSpec

SPEC = GridSpec((0.0, 0.0), 0.05, (80, 120))
START, GOAL = (1.0, 1.0), (1.0, 3.0)


def _room():
    grid = np.full(SPEC.shape, 0.2, np.float32)
    grid[[0, -1], :] = grid[:, [0, -1]] = 1.0  # walls
    xs, ys = SPEC.cell_centres()
    band = (ys > 1.7) & (ys < 2.3) & (xs < 4.5)
    grid[band] = 0.5
    return grid, band


def _share_over(path, mask):
    dense = np.vstack([np.linspace(a, b, 20) for a, b in itertools.pairwise(path)])
    r, c = SPEC.world_to_cell(dense[:, 0], dense[:, 1])
    return float(mask[r, c].mean())


def test_the_open_loop_plan_detours_round_unobserved_cells_the_replanning_one_crosses():
    grid, band = _room()
    blind = planner.plan(grid, SPEC, START, GOAL, open_loop_plan_config(0, 0.2))
    free = planner.plan(grid, SPEC, START, GOAL, plan_config(0, 0.2))
    assert blind.reached
    assert free.reached
    assert _share_over(np.asarray(blind.path), band) == 0.0
    assert _share_over(np.asarray(free.path), band) > 0.0
    assert open_loop_plan_config(0, 0.2).field.unknown == "obstacle"
    assert plan_config(0, 0.2).field.unknown == "free"
