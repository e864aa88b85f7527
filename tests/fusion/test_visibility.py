"""What a perfect sensor could see: sectors against geometry, occlusion, the lidar anchor."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import GridSpec, SonarScan
from sonarsift.fusion.visibility import camera_visible, lidar_reference, sonar_visible

RES = 0.05
SPEC = GridSpec(origin=(0.0, 0.0), resolution=RES, shape=(120, 160))
APERTURE = math.radians(25.0)


def _centres():
    yy, xx = np.mgrid[0:SPEC.shape[0], 0:SPEC.shape[1]]
    return SPEC.origin[0] + (xx + 0.5) * RES, SPEC.origin[1] + (yy + 0.5) * RES


def _sector(x, y, th, half, reach, margin):
    """Cell centres inside the sector shrunk (margin < 0) or grown (margin > 0) by ``margin``."""
    cx, cy = _centres()
    dx, dy = cx - x, cy - y
    d = np.hypot(dx, dy)
    phi = np.abs(np.angle(np.exp(1j * (np.arctan2(dy, dx) - th))))
    # Grow/shrink the wedge by its perpendicular distance to the edge rays.
    lateral = d * np.sin(np.maximum(phi - half, 0.0))
    if margin >= 0:
        return (d <= reach + margin) & ((phi <= half) | (lateral <= margin))
    inner = d * np.sin(np.maximum(half - phi, 0.0))
    return (d <= reach + margin) & (phi <= half) & (inner >= -margin)


@settings(max_examples=20, deadline=None)
@given(x=st.floats(2.0, 6.0), y=st.floats(2.0, 4.0), th=st.floats(-math.pi, math.pi),
       rmax=st.floats(0.5, 1.8))
def test_sonar_sees_exactly_its_cone_in_an_empty_room(x, y, th, rmax):
    truth = np.zeros(SPEC.shape, bool)
    scan = SonarScan(ranges=[rmax], poses=[[x, y, th]], aperture=APERTURE, min_range=0.1,
                     max_range=rmax, no_echo=[True])
    vis = sonar_visible(truth, SPEC, [scan])
    # Every cell whose centre lies well inside the cone is seen; none whose
    # centre lies more than a cell's diagonal outside it.
    assert vis[_sector(x, y, th, 0.5 * APERTURE, rmax, -RES)].all()
    assert not vis[~_sector(x, y, th, 0.5 * APERTURE, rmax, RES * math.sqrt(2))].any()


def test_a_wall_hides_what_is_behind_it_and_is_itself_seen():
    truth = np.zeros(SPEC.shape, bool)
    truth[:, 80:82] = True  # a wall at x = 4.0 .. 4.1 m
    scan = SonarScan(ranges=[5.0], poses=[[2.5, 3.0, 0.0]], aperture=APERTURE, min_range=0.1,
                     max_range=5.0, no_echo=[True])
    vis = sonar_visible(truth, SPEC, [scan])
    assert vis[60, 80]  # the wall's face, on the axis
    assert not vis[:, 82:].any()  # nothing behind the wall
    assert vis[60, 51:80].all()  # the free cells before it on the axis


def test_camera_field_of_view_and_depth_limit():
    truth = np.zeros(SPEC.shape, bool)
    half = math.radians(30.0)
    vis = camera_visible(truth, SPEC, [[1.0, 3.0, 0.0]], half, 2.0)
    cx, cy = _centres()
    dx, dy = cx - 1.0, cy - 3.0
    depth, lateral = dx, np.abs(dy)
    inside = (depth > RES) & (depth <= 2.0 - RES) & (lateral <= depth * math.tan(half) - RES)
    outside = (depth > 2.0 + RES) | (lateral > depth * math.tan(half) + 2 * RES) | (dx < -RES)
    assert vis[inside].all()
    assert not vis[outside].any()


def test_lidar_reference_knows_walls_and_free_space():
    truth = np.zeros(SPEC.shape, bool)
    truth[:2, :] = truth[-2:, :] = truth[:, :2] = truth[:, -2:] = True
    truth[50:70, 70:90] = True  # a box in the middle
    poses = [[1.5, 1.5], [6.5, 4.5], [1.5, 4.5]]
    prob, seen = lidar_reference(truth, SPEC, poses, beams=720, max_range=10.0)
    assert seen.mean() > 0.5
    assert (prob[seen & ~truth] < 0.5).mean() > 0.97
    # Each box face seen from one pose is hit; most seen obstacle cells stay occupied.
    assert (prob[seen & truth] > 0.5).mean() > 0.8
    assert np.all(prob[~seen] == 0.5)


def test_bad_input():
    truth = np.zeros(SPEC.shape, bool)
    with pytest.raises(ValueError, match="half_fov"):
        camera_visible(truth, SPEC, [[1, 1, 0]], 2.0, 1.0)
    with pytest.raises(ValueError, match="max_depth"):
        camera_visible(truth, SPEC, [[1, 1, 0]], 0.5, -1.0)
    with pytest.raises(ValueError, match="beams"):
        lidar_reference(truth, SPEC, [[1, 1]], beams=0)
    with pytest.raises(ValueError, match="poses"):
        lidar_reference(truth, SPEC, np.zeros((2, 5)))
    with pytest.raises(ValueError, match="SonarScan"):
        sonar_visible(truth, SPEC, ["scan"])
    assert not sonar_visible(truth, SPEC, []).any()
