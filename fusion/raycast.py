"""Exact 2-D grid traversal of segments, first-hit ray casting, and point-cloud scan cells.

The walk is the Amanatides–Woo voxel traversal in two dimensions: from
the cell of a segment's origin it steps, one cell edge at a time, into the
neighbour whose edge the segment crosses first, until it reaches the cell of
the endpoint. Every cell whose interior the segment passes through is visited,
once, in order from the origin; unlike sampling the segment at a fixed step it
cannot skip a cell that the segment clips at a corner.

Conventions (those of :class:`~fusion.types.GridSpec`): cell ``(row, col)``
covers ``x ∈ [ox + col·res, ox + (col+1)·res)``, ``y ∈ [oy + row·res, oy + (row+1)·res)``,
rows along +y, flat index ``row·cols + col``. A point's cell is
:meth:`GridSpec.world_to_cell` of it (half-open cells).

Rules
-----
Endpoint rule
    The walk starts in the cell of the origin and ends in the cell of the
    endpoint, both taken with the half-open convention, so the walk of a
    segment that ends exactly on a cell edge ends in the cell on the far side
    of that edge when the segment points into it, and before the edge when it
    points away. The walk has exactly ``|Δrow| + |Δcol| + 1`` cells (before
    clipping to the grid): each step changes one index by one (4-connected),
    and the number of steps of each axis is fixed by the two end cells, so
    round-off in the crossing parameters can change the order of steps near a
    corner but never where the walk ends.
Tie rule (OctoMap's)
    Where the segment passes exactly through a cell corner (equal crossing
    parameters of an x and a y edge), the row (y) step is taken first: from
    ``(r, c)`` the walk goes to ``(r ± 1, c)`` and then to ``(r ± 1, c ± 1)``.
    This is what OctoMap's ``computeRayKeys`` does (its minimum search
    prefers y over x on equal ``tMax``), measured with pyoctomap for all four
    diagonal directions (``tests/fusion/test_raycast.py``). A segment along a
    cell edge (``y`` exactly ``oy + k·res``, moving in x) stays in row ``k``, the
    half-open cell that contains it, whichever way it runs; likewise for x.
    Ties are decided on the computed crossing parameters: they are exact for
    representable geometry (e.g. coordinates that are multiples of a
    power-of-two resolution, diagonals with ``|Δx| = |Δy|``) and otherwise a
    matter of the last bit.
Clipping
    Only cells on the grid are returned. A segment that starts or ends off
    the grid is first clipped to the grid's box widened by one cell on each
    side; the crossing parameters are then measured from the clipped start,
    so the part of the walk on the grid is that of the unclipped segment.

Scan cells (:func:`scan_cells`, :func:`ray_evidence`, ``insert_rays`` of the
grids) follow OctoMap's ``insertPointCloud`` (``computeUpdate``): the endpoint's
cell of each ray is occupied; the cells before it on the walk (the origin's cell
included, the endpoint's cell excluded) are free; a ray longer than
``max_range`` is cut at ``max_range`` and frees the cells before the cut
point's cell (that cell itself and the endpoint get nothing); a cell that is
the endpoint of any ray in the call is occupied and freed by none (occupied
wins), and each cell is updated once per call however many rays cross it.

Every numba kernel of this file calls only kernels of this file (see
:mod:`fusion.numba_cache`); the loops over rays run inside numba, with no
Python loop per ray.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .numba_cache import cached_njit
from .types import CellEvidence, GridSpec

__all__ = [
    "P_HIT",
    "P_MISS",
    "RayHits",
    "cast_rays",
    "ray_cells",
    "ray_evidence",
    "scan_cells",
    "visible_cells",
]

#: Default P(occupied | the ray ends in the cell), OctoMap's ``probHit``.
P_HIT = 0.7
#: Default P(occupied | the ray passes through the cell), OctoMap's ``probMiss``.
P_MISS = 0.4

# What the walk does with each cell on the grid it visits.
_COUNT = 0  # count only (first pass of count-then-fill)
_WRITE = 1  # write the flat index into out[pos + n]
_MASK = 2  # set mark[q] = 1 (a union mask)
_UNIQUE = 3  # append q to out[pos + n] unless mark[q] is set, then set it

_INF = math.inf


@cached_njit
def _cell_of(v, o, res, n):
    """Cell index of coordinate ``v`` on an axis of ``n`` cells, kept in [−1, n].

    The clipped points the walk starts and ends at lie in the widened box
    (within round-off), so the clamp only absorbs that round-off and keeps a
    far-off coordinate from overflowing the integer.
    """
    f = (v - o) / res
    if f < -1.0:
        return -1
    if f >= n:
        return n
    return math.floor(f)  # an int64 in numba


@cached_njit
def _clip(x0, y0, dx, dy, xlo, xhi, ylo, yhi):
    """Liang-Barsky: the parameters ``[t0, t1] ⊂ [0, 1]`` of ``P0 + t·d`` in the closed box.

    Returns ``t0 > t1`` when the segment misses the box.
    """
    t0 = 0.0
    t1 = 1.0
    if dx == 0.0:
        if x0 < xlo or x0 > xhi:
            return 1.0, 0.0
    else:
        ta = (xlo - x0) / dx
        tb = (xhi - x0) / dx
        if ta > tb:
            ta, tb = tb, ta
        t0 = max(t0, ta)
        t1 = min(t1, tb)
    if dy == 0.0:
        if y0 < ylo or y0 > yhi:
            return 1.0, 0.0
    else:
        ta = (ylo - y0) / dy
        tb = (yhi - y0) / dy
        if ta > tb:
            ta, tb = tb, ta
        t0 = max(t0, ta)
        t1 = min(t1, tb)
    return t0, t1


@cached_njit
def _crossing(c, step, s, d, o, res, t0):
    """Parameter at which the segment leaves cell ``c`` of one axis in direction ``step``.

    Measured from the walk's start coordinate ``s`` (reached at ``t0``), so a
    far-off origin does not cost the grid its precision.
    """
    if d == 0.0:
        return _INF
    b = c + 1 if step > 0 else c
    return t0 + (o + b * res - s) / d


@cached_njit
def _walk(x0, y0, x1, y1, ox, oy, res, rows, cols, drop_last, occ, mode, out, pos, mark):
    """Walk the segment ``(x0, y0) → (x1, y1)``; act on its cells on the grid per ``mode``.

    ``drop_last`` leaves out the endpoint's cell (the free part of a scan
    ray). With a non-empty flat bool ``occ`` the walk stops after the first
    occupied cell on the grid. Returns ``(n, hit, t_hit)``: the cells acted
    on, the flat index of the occupied cell that stopped it (−1 if none) and
    the parameter ``t ∈ [0, 1]`` at which the segment enters that cell.
    """
    dx = x1 - x0
    dy = y1 - y0
    t0, t1 = _clip(x0, y0, dx, dy, ox - res, ox + (cols + 1) * res,
                   oy - res, oy + (rows + 1) * res)
    if t0 > t1:
        return 0, -1, 0.0
    if t0 > 0.0:
        sx = x0 + t0 * dx
        sy = y0 + t0 * dy
    else:
        sx = x0
        sy = y0
    if t1 < 1.0:
        ex = x0 + t1 * dx
        ey = y0 + t1 * dy
    else:
        ex = x1
        ey = y1
    c = _cell_of(sx, ox, res, cols)
    r = _cell_of(sy, oy, res, rows)
    ce = _cell_of(ex, ox, res, cols)
    re = _cell_of(ey, oy, res, rows)
    # Step signs from the end cells, not from d: the step counts then always
    # lead exactly to the endpoint's cell.
    stx = 1 if ce > c else -1
    sty = 1 if re > r else -1
    nx = abs(ce - c)
    ny = abs(re - r)
    tx = _crossing(c, stx, sx, dx, ox, res, t0) if nx > 0 else _INF
    ty = _crossing(r, sty, sy, dy, oy, res, t0) if ny > 0 else _INF
    total = nx + ny
    last = total - 1 if drop_last else total
    check = occ.shape[0] > 0
    t_in = t0
    n = 0
    k = 0
    while k <= last:
        if 0 <= r < rows and 0 <= c < cols:
            q = r * cols + c
            if mode == _WRITE:
                out[pos + n] = q
                n += 1
            elif mode == _UNIQUE:
                if mark[q] == 0:
                    mark[q] = 1
                    out[pos + n] = q
                    n += 1
            elif mode == _MASK:
                mark[q] = 1
                n += 1
            else:
                n += 1
            if check and occ[q]:
                return n, q, t_in
        if k == total:
            break
        # Tie (tx == ty, an exact corner): the row step first, as OctoMap.
        if ny > 0 and (nx == 0 or ty <= tx):
            t_in = ty
            r += sty
            ny -= 1
            ty = _crossing(r, sty, sy, dy, oy, res, t0) if ny > 0 else _INF
        else:
            t_in = tx
            c += stx
            nx -= 1
            tx = _crossing(c, stx, sx, dx, ox, res, t0) if nx > 0 else _INF
        k += 1
    return n, -1, 0.0


@cached_njit
def _ray_cells_kernel(x0, y0, x1, y1, ox, oy, res, rows, cols):
    """Count-then-fill over all rays: ``(index, offsets)`` of every ray's walk on the grid."""
    m = x1.shape[0]
    no_occ = np.zeros(0, np.bool_)
    no_mark = np.zeros(0, np.uint8)
    offsets = np.zeros(m + 1, np.int64)
    empty = np.zeros(0, np.int64)
    for i in range(m):
        n, _, _ = _walk(x0[i], y0[i], x1[i], y1[i], ox, oy, res, rows, cols, False, no_occ,
                        _COUNT, empty, 0, no_mark)
        offsets[i + 1] = offsets[i] + n
    out = np.empty(offsets[m], np.int64)
    for i in range(m):
        _walk(x0[i], y0[i], x1[i], y1[i], ox, oy, res, rows, cols, False, no_occ, _WRITE, out,
              offsets[i], no_mark)
    return out, offsets


@cached_njit
def _bound(x0, y0, x1, y1, ox, oy, res, rows, cols):
    """Upper bound on the grid cells of one walk, from its end cells alone (no walking)."""
    dx = x1 - x0
    dy = y1 - y0
    t0, t1 = _clip(x0, y0, dx, dy, ox - res, ox + (cols + 1) * res,
                   oy - res, oy + (rows + 1) * res)
    if t0 > t1:
        return 0
    sx = x0 + t0 * dx if t0 > 0.0 else x0
    sy = y0 + t0 * dy if t0 > 0.0 else y0
    ex = x0 + t1 * dx if t1 < 1.0 else x1
    ey = y0 + t1 * dy if t1 < 1.0 else y1
    return (abs(_cell_of(ex, ox, res, cols) - _cell_of(sx, ox, res, cols))
            + abs(_cell_of(ey, oy, res, rows) - _cell_of(sy, oy, res, rows)) + 1)


@cached_njit
def _scan_kernel(x0, y0, x1, y1, hit, ox, oy, res, rows, cols, mark):
    """OctoMap's ``computeUpdate`` on the grid: ``(occupied, free)`` flat indices, disjoint.

    ``hit[i]`` says whether ray i's endpoint counts as a hit (False for a
    ray cut at max range). Occupied cells are marked first, so no ray frees
    them (occupied wins); the zeroed flat byte mask ``mark`` keeps each cell
    once.
    """
    m = x1.shape[0]
    occ = np.empty(m, np.int64)
    n_occ = 0
    for i in range(m):
        if hit[i]:
            c = _cell_of(x1[i], ox, res, cols)
            r = _cell_of(y1[i], oy, res, rows)
            if 0 <= r < rows and 0 <= c < cols:
                q = r * cols + c
                if mark[q] == 0:
                    mark[q] = 1
                    occ[n_occ] = q
                    n_occ += 1
    cap = 0
    for i in range(m):
        cap += _bound(x0[i], y0[i], x1[i], y1[i], ox, oy, res, rows, cols)
    cap = min(cap, rows * cols)
    free = np.empty(cap, np.int64)
    no_occ = np.zeros(0, np.bool_)
    n_free = 0
    for i in range(m):
        n, _, _ = _walk(x0[i], y0[i], x1[i], y1[i], ox, oy, res, rows, cols, True, no_occ,
                        _UNIQUE, free, n_free, mark)
        n_free += n
    return occ[:n_occ].copy(), free[:n_free].copy()


@cached_njit
def _cast_kernel(x0, y0, x1, y1, occ, ox, oy, res, rows, cols, want_cells):
    """First occupied cell of each ray: ``(t_hit, hit_cell, index, offsets)``.

    ``t_hit`` is 1 where nothing is hit. With ``want_cells`` the cells each
    ray traversed, up to and including its hit, come as ``index[offsets[i]:
    offsets[i+1]]`` (count pass, then fill pass).
    """
    m = x1.shape[0]
    no_mark = np.zeros(0, np.uint8)
    empty = np.zeros(0, np.int64)
    t_hit = np.ones(m, np.float64)
    cell = np.full(m, -1, np.int64)
    offsets = np.zeros(m + 1, np.int64)
    for i in range(m):
        n, q, t = _walk(x0[i], y0[i], x1[i], y1[i], ox, oy, res, rows, cols, False, occ,
                        _COUNT, empty, 0, no_mark)
        offsets[i + 1] = offsets[i] + n
        if q >= 0:
            cell[i] = q
            t_hit[i] = t
    if not want_cells:
        return t_hit, cell, empty, offsets
    out = np.empty(offsets[m], np.int64)
    for i in range(m):
        _walk(x0[i], y0[i], x1[i], y1[i], ox, oy, res, rows, cols, False, occ, _WRITE, out,
              offsets[i], no_mark)
    return t_hit, cell, out, offsets


@cached_njit
def _visible_kernel(x0, y0, x1, y1, occ, ox, oy, res, rows, cols, mark):
    """Set ``mark`` (flat uint8) on the cells each ray traverses up to and including its hit."""
    empty = np.zeros(0, np.int64)
    for i in range(x1.shape[0]):
        _walk(x0[i], y0[i], x1[i], y1[i], ox, oy, res, rows, cols, False, occ, _MASK, empty, 0,
              mark)


# --------------------------------------------------------------------------- input checks


def _check_spec(spec) -> GridSpec:
    if not isinstance(spec, GridSpec):
        raise ValueError(f"spec must be a GridSpec, got {type(spec).__name__}")
    return spec


def _xy(a, name: str) -> np.ndarray:
    """``(N, 2)`` or ``(N, 3)`` finite points as contiguous float64 ``(N, 2)`` (x, y)."""
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (N, 2) or (N, 3) array of numbers") from exc
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (N, 2) or (N, 3) (x, y[, z]), got {arr.shape}")
    xy = np.ascontiguousarray(arr[:, :2])
    if not np.all(np.isfinite(xy)):
        k = int(np.flatnonzero(~np.all(np.isfinite(xy), axis=1))[0])
        raise ValueError(f"{name} row {k} is not finite: {arr[k].tolist()}")
    return xy


def _origins(a, n: int, name: str = "origins") -> np.ndarray:
    """Origins as ``(n, 2)``: one point ``(2,)``/``(3,)`` for all rays, or one per ray."""
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a point or an (N, 2)/(N, 3) array of numbers") from exc
    if arr.ndim == 1:
        if arr.shape[0] not in (2, 3):
            raise ValueError(f"{name} as one point must have 2 or 3 coordinates, got "
                             f"{arr.shape[0]}")
        if not np.all(np.isfinite(arr[:2])):
            raise ValueError(f"{name} is not finite: {arr.tolist()}")
        return np.ascontiguousarray(np.broadcast_to(arr[:2], (n, 2)))
    xy = _xy(arr, name)
    if xy.shape[0] != n:
        raise ValueError(f"{name} has {xy.shape[0]} rows but there are {n} rays (give one "
                         "origin per ray or a single origin for all)")
    return xy


def _real_positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}") from exc
    if isinstance(value, (bool, np.bool_)) or not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _ranges(max_range, n: int) -> np.ndarray:
    """``max_range`` as ``(n,)`` finite positive float64 (a scalar for all rays, or one each)."""
    try:
        arr = None if isinstance(max_range, (bool, str)) else np.asarray(max_range, np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] != n):
        raise ValueError(f"max_range must be a number or an ({n},) array, got {max_range!r}")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError(f"max_range must be finite and > 0, got {max_range!r}")
    return np.ascontiguousarray(np.broadcast_to(arr, (n,)))


def _directions(angles_or_directions) -> np.ndarray:
    """``(N,)`` angles (radians) or ``(N, 2)`` vectors as ``(N, 2)`` unit vectors."""
    try:
        arr = np.asarray(angles_or_directions, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError("angles_or_directions must be (N,) angles or (N, 2) vectors") from exc
    if arr.ndim == 1:
        if not np.all(np.isfinite(arr)):
            raise ValueError("angles_or_directions has a NaN or infinite angle")
        return np.column_stack([np.cos(arr), np.sin(arr)])
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"angles_or_directions must be (N,) angles or (N, 2) vectors, got "
                         f"shape {arr.shape}")
    norm = np.hypot(arr[:, 0], arr[:, 1])
    bad = ~(np.isfinite(norm) & (norm > 0))
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"direction {k} ({arr[k].tolist()}) is zero or not finite")
    return np.ascontiguousarray(arr / norm[:, None])


def _occupied(occupied, spec: GridSpec) -> np.ndarray:
    arr = np.asarray(occupied)
    if arr.shape != spec.shape:
        raise ValueError(f"occupied must have the grid's shape {spec.shape}, got {arr.shape}")
    if arr.dtype != np.bool_:
        raise ValueError(f"occupied must be a bool array, got {arr.dtype}")
    return np.ascontiguousarray(arr).reshape(-1)


def _geometry(spec: GridSpec) -> tuple[float, float, float, int, int]:
    return (spec.origin[0], spec.origin[1], spec.resolution, spec.shape[0], spec.shape[1])


# --------------------------------------------------------------------------- public API


def ray_cells(spec: GridSpec, origins, endpoints) -> tuple[np.ndarray, np.ndarray]:
    """Every grid cell each segment ``origin → endpoint`` passes through, in order.

    The exact walk of the module docstring (Amanatides & Woo; OctoMap's tie
    rule: row step first at an exact corner), clipped to the grid, endpoint
    cell included.

    Parameters
    ----------
    spec : GridSpec
        The grid.
    origins : (2,), (3,), (N, 2) or (N, 3) array_like
        Start of each segment (x, y; a z column is ignored), or one start
        for all.
    endpoints : (N, 2) or (N, 3) array_like
        End of each segment.

    Returns
    -------
    index : (M,) int64
        Flat cell indices (``row·cols + col``), ray after ray, each ray's
        cells from its origin's cell to its endpoint's cell. A cell appears
        once per ray that crosses it.
    offsets : (N + 1,) int64
        Ray i's cells are ``index[offsets[i]:offsets[i + 1]]`` (none for a
        segment that misses the grid).

    Raises
    ------
    ValueError
        A spec that is not a GridSpec, arrays of the wrong shape, or a
        coordinate that is NaN or infinite.
    """
    spec = _check_spec(spec)
    p1 = _xy(endpoints, "endpoints")
    p0 = _origins(origins, p1.shape[0])
    return _ray_cells_kernel(p0[:, 0].copy(), p0[:, 1].copy(), p1[:, 0].copy(),
                             p1[:, 1].copy(), *_geometry(spec))


def _truncate(p0: np.ndarray, p1: np.ndarray, max_range) -> tuple[np.ndarray, np.ndarray]:
    """Endpoints cut at ``max_range`` and whether each ray's endpoint is a hit."""
    n = p1.shape[0]
    if max_range is None:
        return p1, np.ones(n, np.bool_)
    rng = _ranges(max_range, n)
    d = p1 - p0
    length = np.hypot(d[:, 0], d[:, 1])
    # OctoMap: a ray of length <= max_range is a measurement, a longer one is cut.
    hit = length <= rng
    if np.all(hit):
        return p1, hit
    cut = ~hit
    end = p1.copy()
    end[cut] = p0[cut] + d[cut] * (rng[cut] / length[cut])[:, None]
    return end, hit


def scan_cells(spec: GridSpec, origins, endpoints, *,
               max_range=None) -> tuple[np.ndarray, np.ndarray]:
    """Return the cells one point-cloud insertion updates, as OctoMap's ``insertPointCloud``.

    Parameters
    ----------
    spec : GridSpec
        The grid.
    origins : (2,), (3,), (N, 2) or (N, 3) array_like
        Sensor origin of each ray, or one for all (x, y; z is ignored).
    endpoints : (N, 2) or (N, 3) array_like
        Measured points.
    max_range : float or (N,) array_like, optional
        A ray whose planar length exceeds it is cut there: it frees the cells
        before the cut point's cell and marks nothing occupied. A ray of
        length exactly ``max_range`` is still a hit. None: no limit.

    Returns
    -------
    occupied, free : int64 arrays
        Disjoint flat indices, each cell once: the endpoints' cells (on the
        grid) and the other cells the walks cross before their endpoint's
        cell. A cell that is some ray's endpoint is occupied even where other
        rays pass through it (OctoMap's "prefer occupied cells over free
        ones").

    Raises
    ------
    ValueError
        Bad shapes, non-finite coordinates, or a ``max_range`` that is not
        finite and > 0.
    """
    spec = _check_spec(spec)
    p1 = _xy(endpoints, "endpoints")
    p0 = _origins(origins, p1.shape[0])
    end, hit = _truncate(p0, p1, max_range)
    # numpy's zeros comes from calloc: a large mask's pages are zeroed by the
    # OS when first touched, so a scan costs the pages its rays reach, not the
    # grid (numba's own np.zeros would clear all of it on every call).
    mark = np.zeros(spec.shape[0] * spec.shape[1], np.uint8)
    return _scan_kernel(p0[:, 0].copy(), p0[:, 1].copy(), end[:, 0].copy(), end[:, 1].copy(),
                        hit, *_geometry(spec), mark)


def ray_evidence(spec: GridSpec, origins, endpoints, *, max_range=None, p_hit: float = P_HIT,
                 p_miss: float = P_MISS) -> CellEvidence:
    """:func:`scan_cells` as :class:`~fusion.types.CellEvidence` for the grids.

    Occupied cells get ``Φ_o = 2·p_hit − 1``, free cells ``Φ_e = 1 − 2·p_miss``:
    through the grids' mapping P_s = ½ + ½(Φ_o − Φ_e) a Bayes update adds
    exactly logit(p_hit) or logit(p_miss) (OctoMap's update), and one DS update
    of a vacuous cell has BetP = p_hit or p_miss.

    Parameters
    ----------
    spec, origins, endpoints, max_range
        As :func:`scan_cells`.
    p_hit, p_miss : float
        0.5 < p_hit < 1 and 0 < p_miss < 0.5 (OctoMap's defaults 0.7, 0.4).

    Returns
    -------
    CellEvidence
        Occupied cells first, then free ones; each cell once.

    Raises
    ------
    ValueError
        As :func:`scan_cells`, or probabilities out of range.
    """
    ph = _probability(p_hit, "p_hit")
    pm = _probability(p_miss, "p_miss")
    if not pm < 0.5 < ph:
        raise ValueError(f"need p_miss < 0.5 < p_hit (a hit must raise P(occupied), a miss "
                         f"lower it), got p_hit={p_hit!r}, p_miss={p_miss!r}")
    occ, free = scan_cells(spec, origins, endpoints, max_range=max_range)
    index = np.concatenate([occ, free])
    phi_o = np.zeros(index.shape[0], np.float32)
    phi_e = np.zeros(index.shape[0], np.float32)
    phi_o[:occ.shape[0]] = 2.0 * ph - 1.0
    phi_e[occ.shape[0]:] = 1.0 - 2.0 * pm
    return CellEvidence(index, phi_o, phi_e)


def _probability(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a probability in (0, 1), got {value!r}") from exc
    if isinstance(value, (bool, np.bool_)) or not 0.0 < v < 1.0:
        raise ValueError(f"{name} must be a probability in (0, 1), got {value!r}")
    return v


class RayHits(NamedTuple):
    """What :func:`cast_rays` returns, one entry per ray.

    Attributes
    ----------
    distance : (N,) float64
        Distance from the origin to where the ray enters its first occupied
        cell (0 if the origin's own cell is occupied); ``max_range`` where
        nothing is hit.
    endpoint : (N, 2) float64
        ``origin + distance · direction``.
    hit : (N,) bool
        Whether an occupied cell was met within ``max_range``.
    cell : (N,) int64
        Flat index of that cell, −1 where nothing is hit. (The entry point
        lies on the cell's edge, so ``world_to_cell(endpoint)`` can name the
        neighbour; this is the cell that stopped the ray.)
    index, offsets : int64 arrays or None
        With ``return_cells=True``: ray i traversed ``index[offsets[i]:
        offsets[i + 1]]``, in order, its hit cell last.
    """

    distance: np.ndarray
    endpoint: np.ndarray
    hit: np.ndarray
    cell: np.ndarray
    index: np.ndarray | None = None
    offsets: np.ndarray | None = None


def _cast_inputs(occupied, spec, origins, angles_or_directions, max_range):
    spec = _check_spec(spec)
    occ = _occupied(occupied, spec)
    u = _directions(angles_or_directions)
    n = u.shape[0]
    p0 = _origins(origins, n)
    rng = _ranges(max_range, n)
    p1 = p0 + u * rng[:, None]
    return spec, occ, u, p0, p1, rng


def cast_rays(occupied, spec: GridSpec, origins, angles_or_directions, max_range, *,
              return_cells: bool = False) -> RayHits:
    """First-hit ray casting on a boolean occupancy grid (a perfect range sensor).

    Each ray walks the exact traversal from its origin for ``max_range``
    metres and stops at the first cell with ``occupied`` True. Cells off the
    grid count as free.

    Parameters
    ----------
    occupied : (H, W) bool
        The obstacle map, ``spec.shape``.
    spec : GridSpec
        Its geometry.
    origins : (2,), (3,), (N, 2) or (N, 3) array_like
        Ray origins, or one origin for all rays (x, y).
    angles_or_directions : (N,) or (N, 2) array_like
        Headings in radians (counter-clockwise from +x), or direction
        vectors (normalised here; a zero vector is an error).
    max_range : float or (N,) array_like
        Range of each ray, metres, finite and > 0.
    return_cells : bool, default False
        Also return the cells each ray traversed (up to and including its
        hit): ``RayHits.index`` and ``RayHits.offsets``.

    Returns
    -------
    RayHits

    Raises
    ------
    ValueError
        ``occupied`` not a bool array of the grid's shape, bad shapes,
        non-finite values, a zero direction or a bad ``max_range``.
    """
    spec, occ, u, p0, p1, rng = _cast_inputs(occupied, spec, origins, angles_or_directions,
                                              max_range)
    t, cell, index, offsets = _cast_kernel(p0[:, 0].copy(), p0[:, 1].copy(), p1[:, 0].copy(),
                                           p1[:, 1].copy(), occ, *_geometry(spec),
                                           bool(return_cells))
    hit = cell >= 0
    # t lies in [0, 1]; the clip only guards against round-off of a crossing.
    distance = np.where(hit, np.clip(t, 0.0, 1.0) * rng, rng)
    endpoint = p0 + u * distance[:, None]
    if not return_cells:
        return RayHits(distance, endpoint, hit, cell)
    return RayHits(distance, endpoint, hit, cell, index, offsets)


def visible_cells(occupied, spec: GridSpec, origins, angles_or_directions,
                  max_range) -> np.ndarray:
    """``(H, W)`` bool: the cells some ray traverses, up to and including its first occupied cell.

    What a perfect sensor casting these rays could have seen: the free cells
    in front of each hit and the hit cell itself, or every cell out to
    ``max_range`` for a ray that hits nothing. Same arguments and rules as
    :func:`cast_rays` (the mask is the union of its ``return_cells`` walks),
    computed without materialising the walks.
    """
    spec, occ, _, p0, p1, _ = _cast_inputs(occupied, spec, origins, angles_or_directions,
                                           max_range)
    mark = np.zeros(spec.shape[0] * spec.shape[1], np.uint8)
    _visible_kernel(p0[:, 0].copy(), p0[:, 1].copy(), p1[:, 0].copy(), p1[:, 1].copy(), occ,
                    *_geometry(spec), mark)
    return mark.view(np.bool_).reshape(spec.shape)
