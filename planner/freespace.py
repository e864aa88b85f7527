"""Free space for a round robot on an occupancy grid: one module, one convention.

Clearance follows the planner's convention (:mod:`planner.field`): an
occupied cell is a disc of diameter one cell around its centre, so a cell
centre's clearance is ``res · EDT − res/2``, where EDT counts cells to the
nearest occupied cell centre. A cell is free for a robot of radius ``r`` when
its clearance is at least ``r``. Reachability is 8-connected, like the
planner's wavefront and A*.

Everything that asks "where may the robot stand, and which of those places
can it reach" (task drawing, goal choice, the autopilot's frontier target,
coverage waypoints, start clearing) goes through these functions.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from scipy import ndimage

from ..fusion.types import GridSpec

__all__ = [
    "clear_discs",
    "clearance_grid",
    "free_for_robot",
    "nearest_reachable",
    "reachable_component",
]

_EIGHT = np.ones((3, 3), bool)


def clearance_grid(occupied: np.ndarray, spec: GridSpec) -> np.ndarray:
    """Clearance (m) of every cell centre: ``res · EDT − res/2``, 0 on occupied cells.

    With no occupied cell at all every clearance is ``inf``.
    """
    occ = np.asarray(occupied, dtype=bool)
    if occ.shape != spec.shape:
        raise ValueError(f"occupied has shape {occ.shape} but its spec has shape {spec.shape}")
    if not occ.any():
        return np.full(occ.shape, np.inf)
    res = spec.resolution
    return np.maximum(res * ndimage.distance_transform_edt(~occ) - 0.5 * res, 0.0)


def free_for_robot(occupied: np.ndarray, spec: GridSpec, radius: float) -> np.ndarray:
    """Cells where a robot of ``radius`` metres (≥ 0) stands clear: clearance ≥ radius."""
    if not (math.isfinite(radius) and radius >= 0):
        raise ValueError(f"radius must be finite and >= 0, got {radius!r}")
    occ = np.asarray(occupied, dtype=bool)
    return (clearance_grid(occ, spec) >= radius) & ~occ


def _cell(spec: GridSpec, xy) -> tuple[int, int]:
    r, c = spec.world_to_cell(float(xy[0]), float(xy[1]), check=False)
    return int(r), int(c)


def reachable_component(free: np.ndarray, spec: GridSpec, xy, *,
                        snap: bool = True) -> np.ndarray:
    """Return the 8-connected component of ``free`` holding the cell under ``xy``.

    Parameters
    ----------
    free : (H, W) bool
    spec : GridSpec
    xy : (x, y)
    snap : bool, default True
        When the cell under ``xy`` is not free (or off the grid), use the
        component of the free cell nearest to it instead; False returns an
        all-False mask then.

    Raises
    ------
    ValueError
        If ``snap`` and no cell is free at all.
    """
    free = np.asarray(free, dtype=bool)
    labels, _ = ndimage.label(free, structure=_EIGHT)
    r, c = _cell(spec, xy)
    if spec.in_bounds(r, c) and labels[r, c] > 0:
        return labels == labels[r, c]
    if not snap:
        return np.zeros_like(free)
    rows, cols = np.nonzero(free)
    if rows.size == 0:
        raise ValueError("no cell is free for the robot")
    k = int(np.argmin((rows - r) ** 2 + (cols - c) ** 2))
    return labels == labels[rows[k], cols[k]]


def nearest_reachable(free: np.ndarray, spec: GridSpec, start, target, *,
                      min_distance: float = 0.0) -> tuple[float, float] | None:
    """Centre of the free cell reachable from ``start`` nearest (straight line) to ``target``.

    None when the start's cell is not free, or when that cell lies within
    ``min_distance`` of ``start`` (the robot is already there).
    """
    comp = reachable_component(free, spec, start, snap=False)
    if not comp.any():
        return None
    rows, cols = np.nonzero(comp)
    xs, ys = spec.cell_to_world(rows, cols)
    i = int(np.argmin(np.hypot(xs - target[0], ys - target[1])))
    if math.hypot(xs[i] - start[0], ys[i] - start[1]) < min_distance:
        return None
    return float(xs[i]), float(ys[i])


def clear_discs(grid: np.ndarray, spec: GridSpec, centres: Iterable, radius: float,
                value: float) -> np.ndarray:
    """Return ``grid`` with the cells within ``radius`` of each centre lowered to ``value``.

    A cell is lowered when its centre lies within ``radius`` of a centre; its
    value becomes at most ``value`` (e.g. the robot's own footprint, where it
    stands). The input is not modified.
    """
    out = np.array(grid, dtype=np.float32, copy=True)
    if out.shape != spec.shape:
        raise ValueError(f"grid has shape {out.shape} but its spec has shape {spec.shape}")
    xs, ys = spec.cell_centres()
    v = np.float32(value)
    for x, y in centres:
        disk = (xs - x) ** 2 + (ys - y) ** 2 <= radius**2
        np.minimum(out, v, out=out, where=disk)
    return out
