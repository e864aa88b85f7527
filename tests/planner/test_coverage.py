import numpy as np
import pytest
from planner_helpers import box, brute_clearance

from sonarsift.fusion import GridSpec
from sonarsift.planner import coverage_waypoints


def two_rooms():
    spec = GridSpec((0.0, 0.0), 0.1, (60, 100))
    occ = np.zeros(spec.shape)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 1
    box(occ, spec, 4.95, 0.0, 5.05, 6.0)  # wall between the rooms ...
    box(occ, spec, 4.95, 2.5, 5.05, 3.5, value=0)  # ... with a 1 m door
    box(occ, spec, 8.0, 4.0, 10.0, 4.1)  # closes off a pocket at x > 8, y > 4.1
    box(occ, spec, 8.0, 4.0, 8.1, 6.0)
    return occ > 0.5, spec


def test_waypoints_cover_reachable_free_space():
    occ, spec = two_rooms()
    wp = coverage_waypoints(~occ, spec, (1.0, 1.0), spacing=1.0, robot_radius=0.25)
    assert wp.shape[1] == 2
    assert len(wp) > 20
    assert brute_clearance(wp, occ, spec).min() > 0.25
    # None in the closed pocket; some in each room.
    assert not np.any((wp[:, 0] > 8.1) & (wp[:, 1] > 4.1))
    assert np.any(wp[:, 0] < 4.9)
    assert np.any(wp[:, 0] > 5.1)
    # Every reachable free cell is within about a block diagonal of a waypoint.
    X, Y = spec.cell_centres()
    reach = (brute_clearance(np.column_stack([X.ravel(), Y.ravel()]), occ, spec) > 0.3).reshape(
        spec.shape
    ) & ~((X > 8.1) & (Y > 4.1))
    pts = np.column_stack([X[reach], Y[reach]])
    d = np.hypot(pts[:, None, 0] - wp[None, :, 0], pts[:, None, 1] - wp[None, :, 1]).min(1)
    assert d.max() < 1.5
    # The first waypoint is one of the nearest to the start.
    d0 = np.hypot(*(wp - [1.0, 1.0]).T)
    assert d0[0] <= np.sort(d0)[2] + 1e-9


def test_coverage_bad_inputs():
    occ, spec = two_rooms()
    with pytest.raises(ValueError, match="bool"):
        coverage_waypoints(occ.astype(float), spec, (1.0, 1.0))
    with pytest.raises(ValueError, match="obstacle"):
        coverage_waypoints(~occ, spec, (5.0, 1.0))
    with pytest.raises(ValueError, match="outside"):
        coverage_waypoints(~occ, spec, (50.0, 1.0))
    with pytest.raises(ValueError, match="spacing"):
        coverage_waypoints(~occ, spec, (1.0, 1.0), spacing=0.01)
