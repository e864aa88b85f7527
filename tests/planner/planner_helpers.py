"""Shared helpers of the planner tests (independent of the planner's own code)."""

import numpy as np


def brute_clearance(points, occ, spec):
    """Distance from each point to the nearest occupied cell centre minus half a cell."""
    r, c = np.nonzero(occ)
    ox, oy = spec.cell_to_world(r, c)
    pts = np.asarray(points, float).reshape(-1, 2)
    d = np.hypot(pts[:, :1] - ox[None], pts[:, 1:] - oy[None]).min(axis=1)
    return d - 0.5 * spec.resolution


def box(m, spec, x0, y0, x1, y1, value=1.0):
    """Fill the cells whose centres lie in [x0, x1] x [y0, y1]."""
    X, Y = spec.cell_centres()
    m[(X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1)] = value
    return m
