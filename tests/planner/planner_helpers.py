"""Shared helpers of the planner tests (independent of the planner's own code)."""

import math

import numpy as np

from sonarsift.fusion import GridSpec, SonarScan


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


def blurred_door_world():
    """Two rooms; the door (y 3.2-4.2 m) blurred shut, the frontier 1.9 m past the wall.

    The wall at x = 4 m is mapped at P = 0.95, the door's cells at 0.7 (a
    blurred doorway's weaker evidence); the second room is known free up to
    x = 6 m and unknown beyond.
    """
    spec = GridSpec((0.0, 0.0), 0.1, (50, 80))
    grid = np.full(spec.shape, 0.05, np.float32)
    grid[[0, -1], :] = grid[:, [0, -1]] = 0.95
    grid[:, 40] = 0.95
    grid[32:42, 40] = 0.7
    unknown = np.zeros(spec.shape, bool)
    unknown[1:-1, 60:-1] = True
    grid[unknown] = 0.5
    return spec, grid, unknown


#: The ring's cone aperture in :func:`ring_scan` (rad): the built-in robot's 25°.
RING_APERTURE = math.radians(25.0)


def ring_scan(truth, spec, pose, *, beams=16, aperture=RING_APERTURE, reach=3.0, sub=9):
    """An ideal sonar ring on the chassis' edge: each cone's range is its nearest hit."""
    axes = pose[2] + np.arange(beams) * 2 * math.pi / beams
    poses = np.stack([pose[0] + 0.15 * np.cos(axes), pose[1] + 0.15 * np.sin(axes), axes], 1)
    a = np.repeat(axes, sub) + np.tile(np.linspace(-aperture / 2, aperture / 2, sub), beams)
    t = np.arange(0.0, reach, spec.resolution / 4)
    xs = np.repeat(poses[:, 0], sub)[:, None] + np.cos(a)[:, None] * t
    ys = np.repeat(poses[:, 1], sub)[:, None] + np.sin(a)[:, None] * t
    r, c = spec.world_to_cell(xs, ys, check=False)
    inside = spec.in_bounds(r, c)
    hit = truth[np.where(inside, r, 0), np.where(inside, c, 0)] & inside
    first = np.where(hit.any(axis=1), t[np.argmax(hit, axis=1)], np.inf)
    ranges = first.reshape(beams, sub).min(axis=1)
    no_echo = ~np.isfinite(ranges)
    return SonarScan(ranges=np.where(no_echo, reach, ranges), poses=poses, aperture=aperture,
                     min_range=0.02, max_range=reach, no_echo=no_echo)
