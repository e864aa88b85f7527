import math

import numpy as np
import pytest
from planner_helpers import brute_clearance

from sonarsift.fusion import GridSpec
from sonarsift.planner import astar, path_metrics
from sonarsift.planner.metrics import clearance, densify


def test_hand_path_metrics():
    spec = GridSpec((0.0, 0.0), 0.1, (50, 50))
    occ = np.zeros(spec.shape, bool)
    occ[25, 10] = True  # one cell centred at (1.05, 2.55), off the diagonal
    path = np.array([[0.55, 0.55], [4.55, 0.55], [4.55, 4.55]])
    pm = path_metrics(path, occ, spec, robot_radius=0.25)
    assert pm["length_m"] == pytest.approx(8.0)
    assert pm["turning_rad"] == pytest.approx(math.pi / 2)
    # Nearest approach: the first leg passes 2.0 m below the cell centre.
    assert pm["min_clearance_m"] == pytest.approx(2.0 - 0.05)
    assert not pm["collides"]
    # A* on an almost empty grid goes straight diagonally: 40 cells of √2·0.1.
    assert pm["length_ratio"] == pytest.approx(8.0 / (40 * math.sqrt(2) * 0.1))


def test_collision_is_swept():
    spec = GridSpec((0.0, 0.0), 0.1, (20, 40))
    occ = np.zeros(spec.shape, bool)
    occ[:, 20] = True  # a wall at x in [2.0, 2.1)
    # Two vertices well clear of the wall, the segment between them crosses it.
    pm = path_metrics([[1.0, 1.0], [3.0, 1.0]], occ, spec, robot_radius=0.2)
    assert pm["collides"]
    assert pm["min_clearance_m"] == 0.0
    assert math.isnan(pm["length_ratio"])  # no route on the truth
    # Grazing: passes 0.15 m from the wall, below a 0.2 m radius.
    occ2 = np.zeros(spec.shape, bool)
    occ2[10, 20] = True
    pm2 = path_metrics([[0.5, 1.25], [3.5, 1.25]], occ2, spec, robot_radius=0.2)
    assert pm2["min_clearance_m"] == pytest.approx(0.2 - 0.05)
    assert pm2["collides"]
    pm3 = path_metrics([[0.5, 1.25], [3.5, 1.25]], occ2, spec, robot_radius=0.1)
    assert not pm3["collides"]


def test_clearance_matches_brute_force():
    rng = np.random.default_rng(0)
    spec = GridSpec((0.0, 0.0), 0.1, (30, 30))
    occ = rng.random(spec.shape) < 0.05
    pts = rng.uniform(0, 3, (500, 2))
    got = clearance(pts, occ, spec)
    r, c = spec.world_to_cell(pts[:, 0], pts[:, 1])
    want = np.where(occ[r, c], 0.0, np.maximum(brute_clearance(pts, occ, spec), 0))
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_astar_on_truth_is_collision_free():
    rng = np.random.default_rng(2)
    spec = GridSpec((0.0, 0.0), 0.05, (80, 80))
    occ = np.zeros(spec.shape, bool)
    occ[rng.integers(15, 65, 8), rng.integers(15, 65, 8)] = True
    occ[30:50, 40] = True
    p = astar(occ, spec, (0.3, 0.3), (3.7, 3.6))
    assert p is not None
    pm = path_metrics(p, occ, spec)
    assert not pm["collides"]
    assert pm["length_ratio"] == pytest.approx(1.0)


def test_densify_spacing():
    d = densify(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.3]]), 0.25)
    assert np.all(np.hypot(*np.diff(d, axis=0).T) <= 0.25 + 1e-12)
    np.testing.assert_allclose(d[-1], [1.0, 0.3])


def test_bad_inputs():
    spec = GridSpec((0.0, 0.0), 0.1, (10, 10))
    occ = np.zeros(spec.shape, bool)
    with pytest.raises(ValueError, match="path"):
        path_metrics(np.zeros((3, 3)), occ, spec)
    with pytest.raises(ValueError, match="NaN"):
        path_metrics([[0.1, 0.1], [np.nan, 0.2]], occ, spec)
    with pytest.raises(ValueError, match="shape"):
        path_metrics([[0.1, 0.1]], np.zeros((5, 5), bool), spec)
