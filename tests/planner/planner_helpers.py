"""Shared helpers of the planner tests (independent of the planner's own code)."""

import math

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


def ideal_sense(truth, spec, pose, grid, seen, *, reach=2.5, rays=72):
    """An ideal range sensor: every ray from the robot reveals the cells it crosses.

    The first occupied cell a ray meets is marked 0.95 (and seen), the cells
    before it 0.05; nothing beyond is touched.
    """
    x, y = pose[0], pose[1]
    t = np.arange(0.0, reach, spec.resolution / 3)
    for a in np.linspace(-math.pi, math.pi, rays, endpoint=False):
        r, c = spec.world_to_cell(x + t * math.cos(a), y + t * math.sin(a), check=False)
        ok = spec.in_bounds(r, c)
        r, c = r[ok], c[ok]
        hit = np.nonzero(truth[r, c])[0]
        end = hit[0] if hit.size else len(r)
        grid[r[:end], c[:end]] = 0.05
        seen[r[:end], c[:end]] = True
        if hit.size:
            grid[r[end], c[end]] = 0.95
            seen[r[end], c[end]] = True


def unicycle(pose, v, w, dt, substeps=4):
    """Integrate a unicycle in place over ``dt`` seconds; yield each sub-step's pose."""
    for _ in range(substeps):
        pose[0] += v * math.cos(pose[2]) * dt / substeps
        pose[1] += v * math.sin(pose[2]) * dt / substeps
        pose[2] += w * dt / substeps
        yield pose
