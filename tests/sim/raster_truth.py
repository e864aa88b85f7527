"""Brute-force geometry for the rasterizer tests: signed distances and supersampling.

Independent of ``sim.raster``: a footprint is given by its signed distance
function and sampled n × n times per cell.
"""

import math

import numpy as np


def rect_sd(X, Y, cx, cy, hx, hy, yaw=0.0):
    """Signed distance to a rotated rectangle (<= 0 inside)."""
    c, s = math.cos(yaw), math.sin(yaw)
    u = np.abs((X - cx) * c + (Y - cy) * s) - hx
    v = np.abs(-(X - cx) * s + (Y - cy) * c) - hy
    out = np.hypot(np.maximum(u, 0), np.maximum(v, 0))
    return out + np.minimum(np.maximum(u, v), 0)


def disc_sd(X, Y, cx, cy, r):
    """Signed distance to a disc (<= 0 inside)."""
    return np.hypot(X - cx, Y - cy) - r


def assert_sandwich(occ, spec, sd, n=10):
    """Check ``occ`` against n × n samples per cell of a footprint given by its signed distance.

    A cell with a sample inside must be marked; a marked cell must have a
    sample within one sample diagonal of the footprint (an exact overlap
    thinner than the sample spacing can hide between samples).
    """
    res = spec.resolution
    X, Y = spec.cell_centres()
    offs = (np.arange(n) + 0.5) / n * res - res / 2
    inside = np.zeros(spec.shape, bool)
    near = np.zeros(spec.shape, bool)
    for ox in offs:
        for oy in offs:
            d = sd(X + ox, Y + oy)
            inside |= d <= 0
            near |= d <= res / n * math.sqrt(2)
    assert not np.any(inside & ~occ), "a cell holding part of a footprint is free"
    assert not np.any(occ & ~near), "a cell marked occupied holds no footprint"
