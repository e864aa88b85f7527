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

A rule stated on the distance ``d`` between the robot's centre and occupied
cell *centres* (``d > r``, what ``sim.layout.check_layout`` and
``sim.RobotGeometry.passage_width`` assume) is, in this convention,
``free_for_robot(occ, spec, max(r - res/2, 0), strict=True)``.
:func:`draw_start` and :func:`draw_goal` draw tasks (a start and a goal the
robot can reach from it) from a ``numpy.random.Generator``.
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
    "components_touching",
    "draw_goal",
    "draw_start",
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


def free_for_robot(occupied: np.ndarray, spec: GridSpec, radius: float, *,
                   strict: bool = False) -> np.ndarray:
    """Cells where a robot of ``radius`` metres (≥ 0) stands clear: clearance ≥ radius.

    ``strict=True`` asks for clearance > radius: a robot exactly touching an
    occupied cell's disc is not clear. Occupied cells are never free.
    """
    if not (math.isfinite(radius) and radius >= 0):
        raise ValueError(f"radius must be finite and >= 0, got {radius!r}")
    occ = np.asarray(occupied, dtype=bool)
    clear = clearance_grid(occ, spec)
    return ((clear > radius) if strict else (clear >= radius)) & ~occ


def _cell(spec: GridSpec, xy) -> tuple[int, int]:
    r, c = spec.world_to_cell(float(xy[0]), float(xy[1]), check=False)
    return int(r), int(c)


def components_touching(mask: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Return the cells of ``mask``'s 8-connected components that hold a ``seeds`` cell.

    Seeds outside ``mask`` are ignored. One labelling pass, so it suits a
    per-step call (a propagation from the seeds gives the same cells, slower).
    """
    mask = np.asarray(mask, dtype=bool)
    seeds = np.asarray(seeds, dtype=bool)
    if mask.shape != seeds.shape:
        raise ValueError(f"mask {mask.shape} and seeds {seeds.shape} differ in shape")
    labels, n = ndimage.label(mask, structure=_EIGHT)
    keep = np.zeros(n + 1, bool)
    keep[labels[seeds & mask]] = True
    keep[0] = False
    return keep[labels]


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


def _pool(free: np.ndarray, pool, spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    free = np.asarray(free, dtype=bool)
    if free.shape != spec.shape:
        raise ValueError(f"free has shape {free.shape} but its spec has shape {spec.shape}")
    if pool is None:
        return free, free
    pool = np.asarray(pool, dtype=bool)
    if pool.shape != spec.shape:
        raise ValueError(f"pool has shape {pool.shape} but its spec has shape {spec.shape}")
    return free, pool & free


def _distance(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return value


def draw_start(free: np.ndarray, spec: GridSpec, rng: np.random.Generator, *,
               pool: np.ndarray | None = None, goal=None) -> tuple[float, float]:
    """Draw a start uniformly among the cells of ``pool`` from which a goal can be reached.

    Parameters
    ----------
    free : (H, W) bool
        Where the robot may stand; its 8-connected components say what is
        reachable from where.
    spec : GridSpec
    rng : numpy.random.Generator
        One ``rng.integers`` draw.
    pool : (H, W) bool, optional
        Cells a start may be drawn from (e.g. ``free`` with a margin);
        default ``free``. Only cells of ``free`` count.
    goal : (x, y), optional
        A goal fixed already: the start is drawn in the component of its
        cell. Without one, only components holding at least two pool cells
        count, so that a goal other than the start can be drawn.

    Returns
    -------
    (x, y)
        The centre of the drawn cell, metres.

    Raises
    ------
    ValueError
        If no cell qualifies (the goal's cell is not free, or no component
        holds two pool cells), or the masks do not have ``spec``'s shape.
    """
    free, pool = _pool(free, pool, spec)
    if goal is not None:
        cand = pool & reachable_component(free, spec, goal, snap=False)
        where = f"reachable from the goal ({float(goal[0]):.2f}, {float(goal[1]):.2f})"
    else:
        labels, _ = ndimage.label(free, structure=_EIGHT)
        sizes = np.bincount(labels[pool], minlength=labels.max() + 1)
        cand = pool & (sizes[labels] > 1)
        where = "with room for a goal"
    cells = np.flatnonzero(cand)
    if cells.size == 0:
        raise ValueError(f"no free space wide enough for the robot {where}")
    r, c = np.unravel_index(cells[rng.integers(cells.size)], spec.shape)
    x, y = spec.cell_to_world(r, c)
    return float(x), float(y)


def draw_goal(free: np.ndarray, spec: GridSpec, start, rng: np.random.Generator, *,
              pool: np.ndarray | None = None, min_distance: float = 0.0,
              fallback_distance: float = 0.0, far_quantile: float = 0.0) -> tuple[float, float]:
    """Draw a goal reachable from ``start``: a cell of ``pool`` in the start's component.

    The candidates are the cells of ``pool`` in the 8-connected component of
    ``free`` that holds ``start`` (the nearest free cell's component when the
    start's own cell is not free, as :func:`reachable_component` snaps). Those
    whose straight-line distance from ``start`` is at least the
    ``far_quantile`` quantile of the candidates' distances are kept; the goal
    is drawn uniformly among the kept cells at least ``min_distance`` from
    ``start`` or, when there is none, among those farther than
    ``fallback_distance``.

    Parameters
    ----------
    free : (H, W) bool
    spec : GridSpec
    start : (x, y)
    rng : numpy.random.Generator
        One ``rng.integers`` draw.
    pool : (H, W) bool, optional
        Cells a goal may be drawn from; default ``free``.
    min_distance, fallback_distance : float, default 0
        Metres, ≥ 0.
    far_quantile : float, default 0
        In [0, 1): 0 keeps every candidate, 0.75 the farthest quarter.

    Returns
    -------
    (x, y)
        The centre of the drawn cell, metres.

    Raises
    ------
    ValueError
        If no candidate qualifies, no cell is free at all, or an argument is
        out of range.
    """
    min_distance = _distance("min_distance", min_distance)
    fallback_distance = _distance("fallback_distance", fallback_distance)
    far_quantile = float(far_quantile)
    if not 0.0 <= far_quantile < 1.0:
        raise ValueError(f"far_quantile must lie in [0, 1), got {far_quantile!r}")
    free, pool = _pool(free, pool, spec)
    sx, sy = float(start[0]), float(start[1])
    rows, cols = np.nonzero(pool & reachable_component(free, spec, (sx, sy)))
    xs, ys = spec.cell_to_world(rows, cols)
    d = np.hypot(xs - sx, ys - sy)
    keep = np.ones(d.shape, bool)
    if far_quantile > 0.0 and d.size:
        keep = d >= np.quantile(d, far_quantile)
    far = keep & (d >= min_distance)
    pick = far if far.any() else keep & (d > fallback_distance)
    idx = np.flatnonzero(pick)
    if idx.size == 0:
        raise ValueError(f"no goal cell reachable from start ({sx:.2f}, {sy:.2f})")
    i = idx[rng.integers(idx.size)]
    return float(xs[i]), float(ys[i])
