"""Open-loop plans keep to observed free space; replanning plans may cross the unknown.

A 6 m x 4 m room, free (P = 0.2) except an unobserved band (P = 1/2) across
its middle with a known free gap at one end: the straight line from start to
goal crosses the band, the known route detours through the gap.
"""

import dataclasses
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


def _stub_world():
    from types import SimpleNamespace

    return SimpleNamespace(robot_geometry=SimpleNamespace(half_width=0.19,
                                                          circumscribed_radius=0.33))


def _leg_and_door():
    """The room split at x = 3 m by a wall with a 0.6 m door (y 1.7-2.3 m); a
    5 cm table leg 0.28 m beside the straight line from start to goal."""
    grid = np.full(SPEC.shape, 0.05, np.float32)
    grid[[0, -1], :] = grid[:, [0, -1]] = 1.0
    xs, ys = SPEC.cell_centres()
    grid[(np.abs(xs - 3.0) < 0.05) & ((ys < 1.7) | (ys > 2.3))] = 1.0
    grid[(np.abs(xs - 1.5) < 0.03) & (np.abs(ys - 2.28) < 0.03)] = 1.0
    return grid


def test_open_loop_plans_keep_room_to_turn_in_place_unless_that_closes_the_way(monkeypatch):
    from sonarsift.experiment import survey

    world, pre = _stub_world(), survey.get_preset("fast")
    full, tight = survey.plan_radii(world, pre)
    assert full == 0.33 + 0.5 * pre.resolution
    assert tight == survey.plan_radius(world, pre) == 0.19 + 0.5 * pre.resolution
    monkeypatch.setattr(survey, "drive_path", lambda w, path, start, p: survey.DriveResult(
        True, False, np.asarray([start]), 0.0))
    grid = _leg_and_door()
    truth = grid > 0.5
    maps = {"bayes_fused": grid}
    # Beside the leg, in the first room: the plan keeps the circumscribed disc clear of it.
    out = survey.plan_and_drive(world, maps, ["bayes_fused"], SPEC, truth,
                                (0.5, 2.0, 0.0), (2.5, 2.0), pre)["bayes_fused"]
    assert out["plan_reached"]
    assert out["plan_radius_m"] == full
    assert out["min_clearance_m"] >= 0.33 - 0.5 * pre.resolution
    # Through the 0.6 m door only the half-width fits: the fallback plans it.
    out = survey.plan_and_drive(world, maps, ["bayes_fused"], SPEC, truth,
                                (1.0, 2.0, 0.0), (5.0, 2.0), pre)["bayes_fused"]
    assert out["plan_reached"]
    assert out["plan_radius_m"] == tight
    fixed = dataclasses.replace(pre, plan_robot_radius=0.25)
    assert survey.plan_radii(world, fixed) == (0.25,)


def test_a_long_path_gets_a_drive_budget_from_its_own_length():
    from sonarsift import sim
    from sonarsift.experiment import survey

    pre = survey.get_preset("fast")
    # 3 x the time at top speed, never less than the preset's budget.
    assert survey.drive_budget(40.0, 0.5, pre) == sim.ROUTE_TIME_FACTOR * 80.0
    assert survey.drive_budget(2.0, 0.5, pre) == pre.max_drive_s
