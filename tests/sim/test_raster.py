"""sim.raster against brute-force supersampling of footprints given by their signed distance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from raster_truth import assert_sandwich, disc_sd, rect_sd

from sonarsift.fusion.types import GridSpec
from sonarsift.sim import raster

SPEC = GridSpec.from_bounds(0.0, 0.0, 3.0, 2.0, 0.1)
BAND = (0.1, 0.3)


coord = st.floats(0.2, 2.8)
half = st.floats(0.005, 0.6)
yaw = st.floats(-math.pi, math.pi)


@settings(max_examples=60, deadline=None)
@given(cx=coord, cy=st.floats(0.2, 1.8), hx=half, hy=half, a=yaw, axis_aligned=st.booleans())
def test_upright_box_matches_supersampling(cx, cy, hx, hy, a, axis_aligned):
    a = round(a / (math.pi / 2)) * (math.pi / 2) if axis_aligned else a
    box = raster.upright_box(cx, cy, hx, hy, 0.0, 1.0, a)
    occ = raster.rasterize([box], SPEC, BAND)
    assert_sandwich(occ, SPEC, lambda X, Y: rect_sd(X, Y, cx, cy, hx, hy, a))


@settings(max_examples=40, deadline=None)
@given(cx=coord, cy=st.floats(0.2, 1.8), r=st.floats(0.01, 0.5))
def test_upright_cylinder_matches_supersampling(cx, cy, r):
    occ = raster.rasterize([raster.upright_cylinder(cx, cy, r, 0.0, 2.0)], SPEC, BAND)
    assert_sandwich(occ, SPEC, lambda X, Y: disc_sd(X, Y, cx, cy, r))


@settings(max_examples=40, deadline=None)
@given(pts=st.lists(st.tuples(coord, st.floats(0.2, 1.8)), min_size=3, max_size=8))
def test_convex_polygon_matches_supersampling(pts):
    hull = raster.convex_hull(np.array(pts))
    if len(hull) < 3:
        return  # collinear: polygon_mask refuses it, as test_bad_input checks
    x, y = hull[:, 0], hull[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 1e-6:
        return  # no area to rasterize

    def sd(X, Y):
        # Convex polygon: the largest signed distance to its CCW edges' lines, exact outside
        # only up to corners, so compare inside/outside by the sign and nearness by edges.
        out = np.full(X.shape, -np.inf)
        for i in range(len(hull)):
            a, b = hull[i], hull[(i + 1) % len(hull)]
            e = (b - a) / np.linalg.norm(b - a)
            out = np.maximum(out, e[0] * (Y - a[1]) * -1 + e[1] * (X - a[0]))
        return out

    occ = raster.polygon_mask(hull, SPEC)
    res = SPEC.resolution
    X, Y = SPEC.cell_centres()
    offs = (np.arange(10) + 0.5) / 10 * res - res / 2
    inside = np.zeros(SPEC.shape, bool)
    for ox in offs:
        for oy in offs:
            inside |= sd(X + ox, Y + oy) <= 0
    assert not np.any(inside & ~occ)
    # A marked cell's square reaches the polygon: its nearest point lies within the cell.
    grow = sd(X, Y) <= res * math.sqrt(2) / 2 + 1e-12
    assert not np.any(occ & ~grow)


@settings(max_examples=40, deadline=None)
@given(z0=st.floats(-1.0, 1.0), height=st.floats(0.0, 1.0))
def test_band_decides_whether_a_box_counts(z0, height):
    occ = raster.rasterize([raster.upright_box(1.5, 1.0, 0.3, 0.2, z0, height)], SPEC, BAND)
    meets = z0 <= BAND[1] and z0 + height >= BAND[0]
    assert occ.any() == meets


def test_sphere_is_cut_by_the_band():
    # Centre 0.35 above the floor, radius 0.2: the band's top (0.3) cuts a circle of
    # radius sqrt(0.2² − 0.05²); a sphere wholly above the band is not there.
    ball = raster.Solid(raster.SPHERE, np.array([0.2, 0, 0]), np.array([1.5, 1.0, 0.35]),
                        np.eye(3))
    occ = raster.rasterize([ball], SPEC, BAND)
    assert_sandwich(occ, SPEC, lambda X, Y: disc_sd(X, Y, 1.5, 1.0, math.sqrt(0.2**2 - 0.05**2)))
    high = ball._replace(pos=np.array([1.5, 1.0, 0.51]))
    assert not raster.rasterize([high], SPEC, BAND).any()


def test_tilted_box_uses_its_slab_cut():
    # A 0.6 × 0.6 × 0.12 plate stood on edge (90° about x): 0.6 wide in x, 0.12 thick in y.
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    plate = raster.Solid(raster.BOX, np.array([0.3, 0.3, 0.06]), np.array([1.5, 1.0, 0.2]), rot)
    occ = raster.rasterize([plate], SPEC, BAND)
    assert_sandwich(occ, SPEC, lambda X, Y: rect_sd(X, Y, 1.5, 1.0, 0.3, 0.06))


def test_face_on_a_cell_boundary_marks_no_neighbour():
    occ = raster.rasterize([raster.upright_box(1.0, 1.0, 0.2, 0.2, 0.0, 1.0)], SPEC, BAND)
    rows, cols = np.nonzero(occ)
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (8, 11, 8, 11)


def test_clearance_is_centre_distance():
    occ = np.zeros((5, 7), bool)
    occ[2, 3] = True
    d = raster.clearance(occ, 0.1)
    assert d[2, 3] == 0
    assert d[2, 6] == pytest.approx(0.3)
    assert d[0, 0] == pytest.approx(0.1 * math.hypot(2, 3))


def test_bad_input():
    box = raster.upright_box(1.0, 1.0, 0.2, 0.2, 0.0, 1.0)
    with pytest.raises(ValueError, match="band"):
        raster.rasterize([box], SPEC, (0.3, 0.1))
    with pytest.raises(ValueError, match="band"):
        raster.rasterize([box], SPEC, "high")
    with pytest.raises(ValueError, match="kind"):
        raster.rasterize([box._replace(kind="mesh")], SPEC, BAND)
    with pytest.raises(ValueError, match="polygon"):
        raster.polygon_mask([(0, 0), (1, 1)], SPEC)
