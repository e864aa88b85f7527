"""Grid search on the free cells: A* (the reference planner) and the wavefront navigation function.

Both use the free cells of :class:`planner.PotentialField` (obstacles by
threshold, inflated by the robot radius plus the small step margin), so they
plan on exactly the space the potential-field planner may use. Moves are
8-connected with costs ``res`` and ``res·√2``; diagonal moves between two free
cells are allowed even past an obstacle corner, because the free-cell margin
already guarantees every such step keeps the robot's clearance.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from fusion.types import GridSpec

from .field import FieldConfig, PotentialField, _check_point

__all__ = ["astar", "astar_length", "grid_graph", "navigation_function"]

_SQRT2 = math.sqrt(2.0)
_MOVES = (
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (1, 1, _SQRT2),
    (1, -1, _SQRT2),
    (-1, 1, _SQRT2),
    (-1, -1, _SQRT2),
)


def _as_field(map_or_obstacles, spec: GridSpec, config: FieldConfig | None) -> PotentialField:
    if isinstance(map_or_obstacles, PotentialField):
        return map_or_obstacles
    return PotentialField(map_or_obstacles, spec, config)


def grid_graph(free: np.ndarray, resolution: float = 1.0) -> csr_matrix:
    """8-connected graph over the ``True`` cells of ``free`` (flat C-order node ids).

    Edge weights are ``resolution`` (side) and ``resolution·√2`` (diagonal); the
    matrix is symmetric, for ``scipy.sparse.csgraph``.
    """
    free = np.asarray(free, dtype=bool)
    h, w = free.shape
    ids = np.arange(h * w).reshape(h, w)
    rows, cols, wts = [], [], []
    for dr, dc, cost in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, _SQRT2), (1, -1, _SQRT2)):
        r0, r1 = 0, h - dr
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = free[r0:r1, c0:c1] & free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        u = ids[r0:r1, c0:c1][a]
        v = ids[r0 + dr : r1 + dr, c0 + dc : c1 + dc][a]
        rows += [u, v]
        cols += [v, u]
        wts += [np.full(u.size, cost * resolution)] * 2
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    d = np.concatenate(wts) if wts else np.zeros(0)
    return coo_matrix((d, (r, c)), shape=(h * w, h * w)).tocsr()


def navigation_function(free: np.ndarray, spec: GridSpec, goal_cell: tuple[int, int]) -> np.ndarray:
    """Wavefront navigation function: 8-connected geodesic distance (m) to ``goal_cell``.

    ``inf`` on cells that cannot reach the goal. Every reachable cell other than
    the goal has a strictly lower neighbour, so descending it has no local minima.
    """
    h, w = spec.shape
    g = grid_graph(free, spec.resolution)
    src = int(goal_cell[0]) * w + int(goal_cell[1])
    dist = dijkstra(g, directed=False, indices=src)
    dist = dist.reshape(h, w)
    dist[~np.asarray(free, bool)] = np.inf
    return dist


def _astar_cells(free: np.ndarray, s: tuple[int, int], g: tuple[int, int]) -> list[int] | None:
    h, w = free.shape
    n = h * w
    freef = free.ravel().tolist()
    start = s[0] * w + s[1]
    goal = g[0] * w + g[1]
    gr, gc = g
    best = [math.inf] * n
    came = [-1] * n
    closed = bytearray(n)
    best[start] = 0.0
    d0r, d0c = abs(s[0] - gr), abs(s[1] - gc)
    h0 = d0r + d0c + (_SQRT2 - 2.0) * min(d0r, d0c)
    heap = [(h0, 0.0, start)]
    push, pop = heapq.heappush, heapq.heappop
    k = _SQRT2 - 2.0
    while heap:
        _, gu, u = pop(heap)
        if closed[u]:
            continue
        if u == goal:
            break
        closed[u] = 1
        ur, uc = divmod(u, w)
        for dr, dc, cost in _MOVES:
            vr = ur + dr
            vc = uc + dc
            if vr < 0 or vr >= h or vc < 0 or vc >= w:
                continue
            v = vr * w + vc
            if closed[v] or not freef[v]:
                continue
            ng = gu + cost
            if ng < best[v]:
                best[v] = ng
                came[v] = u
                ar = abs(vr - gr)
                ac = abs(vc - gc)
                # Octile distance: admissible and consistent on an 8-connected grid.
                hv = ar + ac + k * (ar if ar < ac else ac)
                push(heap, (ng + hv, ng, v))
    else:
        return None
    if not closed[goal] and best[goal] == math.inf:
        return None
    cells = [goal]
    while cells[-1] != start:
        cells.append(came[cells[-1]])
    cells.reverse()
    return cells


def astar(
    map_or_obstacles, spec: GridSpec, start, goal, *, config: FieldConfig | None = None
) -> np.ndarray | None:
    """Shortest 8-connected grid path (A*, octile heuristic) on the inflated free space.

    Parameters
    ----------
    map_or_obstacles : (H, W) array_like or PotentialField
        A map (thresholded as :class:`FieldConfig` says; bool True = obstacle) or
        a field already built (its ``free`` cells are used).
    spec : fusion.GridSpec
    start, goal : (x, y)
        World points, metres.
    config : FieldConfig, optional
        Threshold, unknown handling and robot radius (the inflation).

    Returns
    -------
    (N, 2) float64 or None
        World path: the exact start, the centres of the cells in between, the
        exact goal (an endpoint is not repeated where it is its cell's centre).
        None if start or goal is off the grid or not free, or no route exists.
    """
    field = _as_field(map_or_obstacles, spec, config)
    start = _check_point(start, "start")
    goal = _check_point(goal, "goal")
    if not (spec.contains(*start) and spec.contains(*goal)):
        return None
    s = tuple(int(v) for v in spec.world_to_cell(*start))
    g = tuple(int(v) for v in spec.world_to_cell(*goal))
    if not (field.free[s] and field.free[g]):
        return None
    cells = _astar_cells(field.free, s, g)
    if cells is None:
        return None
    r, c = np.divmod(np.asarray(cells, dtype=np.int64), spec.shape[1])
    xs, ys = spec.cell_to_world(r, c)
    pts = np.column_stack([xs, ys])
    if not np.allclose(pts[0], start, rtol=0, atol=1e-12):
        pts = np.vstack([start, pts])
    if not np.allclose(pts[-1], goal, rtol=0, atol=1e-12):
        pts = np.vstack([pts, goal])
    return pts


def path_length(path: np.ndarray) -> float:
    """Polyline length of an (N, 2) path, metres."""
    p = np.asarray(path, dtype=np.float64)
    if p.shape[0] < 2:
        return 0.0
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def astar_length(
    map_or_obstacles, spec: GridSpec, start, goal, *, config: FieldConfig | None = None
) -> float:
    """Length (m) of :func:`astar`'s path, ``inf`` where there is none."""
    p = astar(map_or_obstacles, spec, start, goal, config=config)
    return math.inf if p is None else path_length(p)
