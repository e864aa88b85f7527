"""Grid search on the free cells: A* (the reference planner) and the wavefront navigation function.

Both use the free cells of :class:`planner.PotentialField` (obstacles by
threshold, inflated by the robot radius plus the small step margin), so they
plan on exactly the space the potential-field planner may use. Moves are
8-connected with costs ``res`` and ``res·√2``; diagonal moves between two free
cells are allowed even past an obstacle corner, because the free-cell margin
already guarantees every such step keeps the robot's clearance.

The wavefront is a numba kernel (:func:`fusion.sonar.cached_njit`: compiled
on first use, cached on disk where the install allows it).
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..fusion.sonar import cached_njit
from ..fusion.types import GridSpec
from .field import FieldConfig, PotentialField, check_point

__all__ = ["astar", "astar_length", "barrier_cost", "crossing_distance", "crossing_path",
           "grid_graph", "navigation_function"]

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


def grid_graph(free: np.ndarray, resolution: float = 1.0, cost=None) -> csr_matrix:
    """8-connected graph over the ``True`` cells of ``free`` (flat C-order node ids).

    Edge weights are ``resolution`` (side) and ``resolution·√2`` (diagonal),
    each times the mean of its two cells' ``cost`` factors when ``cost``
    (an array of ``free``'s shape) is given; the matrix is symmetric, for
    ``scipy.sparse.csgraph``.
    """
    free = np.asarray(free, dtype=bool)
    h, w = free.shape
    ids = np.arange(h * w).reshape(h, w)
    rows, cols, wts = [], [], []
    for dr, dc, step in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, _SQRT2), (1, -1, _SQRT2)):
        r0, r1 = 0, h - dr
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = free[r0:r1, c0:c1] & free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        u = ids[r0:r1, c0:c1][a]
        v = ids[r0 + dr : r1 + dr, c0 + dc : c1 + dc][a]
        wt = np.full(u.size, step * resolution)
        if cost is not None:
            wt = wt * 0.5 * (cost.flat[u] + cost.flat[v])
        rows += [u, v]
        cols += [v, u]
        wts += [wt, wt]
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    d = np.concatenate(wts) if wts else np.zeros(0)
    return coo_matrix((d, (r, c)), shape=(h * w, h * w)).tocsr()


def barrier_cost(fld: PotentialField, crossing_cost: float) -> np.ndarray:
    """Cost factors for :func:`crossing_distance`: 1 on the field's free cells, more on the rest.

    A cell that is not free costs ``1 + crossing_cost·ℓ⁺`` per metre, ℓ⁺ the
    positive log-odds of its map value: the inflation's margin and the
    unknown (ℓ ≤ 0) cost what free space does, a blurred doorway (ℓ about
    1) some twenty times that, a wall at the map's clamp more again.
    """
    p = np.clip(np.asarray(fld.map, dtype=np.float64), 1e-6, 1.0 - 1e-6)
    evidence = np.maximum(np.log(p / (1.0 - p)), 0.0)
    return 1.0 + np.where(fld.free, 0.0, float(crossing_cost) * evidence)


def _checked_cost(cost, spec: GridSpec) -> np.ndarray:
    """``cost`` as float64 if it has the grid's shape and is finite and >= 1, else ValueError."""
    cost = np.asarray(cost, dtype=np.float64)
    if cost.shape != tuple(spec.shape):
        raise ValueError(f"cost has shape {cost.shape}, spec.shape is {spec.shape}")
    if not (np.all(np.isfinite(cost)) and np.all(cost >= 1.0)):
        raise ValueError("cost must be finite and >= 1 everywhere")
    return cost


def crossing_distance(cost: np.ndarray, spec: GridSpec, goal_cell, *,
                      return_sources: bool = False):
    """Geodesic distance (m) to ``goal_cell`` where each cell's ``cost`` multiplies its steps.

    Every cell is passable: a move between 8-neighbours u and v costs its
    length (``res`` or ``res·√2``) times the mean of ``cost[u]`` and
    ``cost[v]``. With cost 1 on free cells and more on mapped obstacles, this
    is the distance to the goal when a map's obstacles may be wrong, each at
    a price: the cheapest way through a map that shuts the goal off crosses
    where its evidence is weakest (``GoalNavigator``'s frontier fallback).
    Equal to :func:`navigation_function` on the cells of cost 1 where no
    shorter route through costlier cells exists (tested).

    Parameters
    ----------
    cost : (H, W) array_like
        Cost factor of each cell, finite and ≥ 1.
    spec : fusion.GridSpec
        Its grid; ``spec.shape`` must equal ``cost.shape``.
    goal_cell : (row, col) or (n, 2) array of (row, col)
        The source, or several (the distance to the nearest of them), inside
        the grid.
    return_sources : bool, default False
        Also return, for every cell, the index (into ``goal_cell``'s rows) of
        the source its distance is measured to (-1 where none).

    Returns
    -------
    (H, W) float64, and with ``return_sources`` an (H, W) int array
    """
    cost = _checked_cost(cost, spec)
    h, w = cost.shape
    cells = np.asarray(goal_cell)
    one = cells.shape == (2,)
    if not (one or (cells.ndim == 2 and cells.shape[1] == 2 and cells.shape[0] > 0)):
        raise ValueError(f"goal_cell must be (row, col) or an (n, 2) array of cells, "
                         f"got {goal_cell!r}")
    cells = cells.reshape(-1, 2)
    gr, gc = cells[:, 0].astype(np.int64), cells[:, 1].astype(np.int64)
    if not np.all((0 <= gr) & (gr < h) & (0 <= gc) & (gc < w)):
        raise ValueError(f"goal_cell {goal_cell} is outside the {h}x{w} grid")
    graph = grid_graph(np.ones((h, w), bool), spec.resolution, cost=cost)
    ids = gr * w + gc
    if one:
        dist = dijkstra(graph, indices=int(ids[0]))
        src = np.zeros(h * w, np.int64)
    else:
        dist, _, nodes = dijkstra(graph, indices=ids, min_only=True, return_predecessors=True)
        # min_only names each cell's source by its node id; map it back to a row.
        src = _source_rows(nodes, ids)
    dist = dist.reshape(h, w)
    if not return_sources:
        return dist
    src = np.where(np.isfinite(dist.reshape(-1)), src, -1)
    return dist, src.reshape(h, w)


def crossing_path(cost: np.ndarray, spec: GridSpec, start_cell, goal_cells) -> np.ndarray | None:
    """Return the cheapest way from ``start_cell`` to the nearest of ``goal_cells`` at ``cost``.

    The path whose length :func:`crossing_distance` measures: every cell
    passable, a move between 8-neighbours costing its length times the mean
    of its two cells' cost factors.

    Parameters
    ----------
    cost : (H, W) array_like
        Cost factor of each cell, finite and ≥ 1.
    spec : fusion.GridSpec
    start_cell : (row, col)
    goal_cells : (n, 2) array of (row, col)

    Returns
    -------
    (N, 2) int array of (row, col), from ``start_cell`` to a goal cell
    (N = 1 when the start is one), or None when no goal can be reached.
    """
    cost = _checked_cost(cost, spec)
    h, w = cost.shape
    goals = np.asarray(goal_cells).reshape(-1, 2).astype(np.int64)
    r0, c0 = (int(v) for v in start_cell)
    cells = np.vstack([goals, [[r0, c0]]])
    if goals.shape[0] == 0 or not np.all((0 <= cells[:, 0]) & (cells[:, 0] < h)
                                         & (0 <= cells[:, 1]) & (cells[:, 1] < w)):
        raise ValueError(f"start_cell and goal_cells must be non-empty cells of the {h}x{w} grid")
    graph = grid_graph(np.ones((h, w), bool), spec.resolution, cost=cost)
    dist, pred = dijkstra(graph, indices=r0 * w + c0, return_predecessors=True)
    ids = goals[:, 0] * w + goals[:, 1]
    k = int(ids[np.argmin(dist[ids])])
    if not np.isfinite(dist[k]):
        return None
    way = [k]
    while way[-1] != r0 * w + c0:
        way.append(int(pred[way[-1]]))
    way = np.array(way[::-1])
    return np.stack([way // w, way % w], axis=1)


def _source_rows(nodes: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Row of ``ids`` holding each node id in ``nodes``, -1 for none (scipy's -9999)."""
    order = np.argsort(ids, kind="stable")
    pos = np.searchsorted(ids[order], nodes)
    pos = np.clip(pos, 0, len(ids) - 1)
    hit = ids[order][pos] == nodes
    return np.where(hit, order[pos], -1)


@cached_njit
def _wavefront(free, src, side, diag):
    """Dijkstra from flat cell ``src`` over the 8-connected ``free`` cells, (H*W,) distances.

    Only two edge costs exist, so instead of a heap there is one FIFO queue
    per cost: cells are settled in nondecreasing distance, hence the keys
    pushed into each queue (settled distance + that queue's cost) arrive
    sorted, and the next cell to settle is the smaller of the two heads.
    Stale entries (a cell improved after it was queued) are skipped on pop.
    """
    h, w = free.shape
    n = h * w
    dist = np.full(n, np.inf)
    if not free.flat[src]:
        return dist
    # Each cell is queued at most once per improving neighbour: <= 4 per queue.
    cap = 4 * n + 1
    sk = np.empty(cap)
    sv = np.empty(cap, np.int64)
    dk = np.empty(cap)
    dv = np.empty(cap, np.int64)
    s_head = s_tail = d_head = d_tail = 0
    dist[src] = 0.0
    sk[0] = 0.0
    sv[0] = src
    s_tail = 1
    while s_head < s_tail or d_head < d_tail:
        if d_head == d_tail or (s_head < s_tail and sk[s_head] <= dk[d_head]):
            key = sk[s_head]
            u = sv[s_head]
            s_head += 1
        else:
            key = dk[d_head]
            u = dv[d_head]
            d_head += 1
        if key > dist[u]:
            continue  # stale: u was reached more cheaply after this entry was queued
        ur = u // w
        uc = u - ur * w
        for dr in range(-1, 2):
            vr = ur + dr
            if vr < 0 or vr >= h:
                continue
            for dc in range(-1, 2):
                vc = uc + dc
                if (dr == 0 and dc == 0) or vc < 0 or vc >= w or not free[vr, vc]:
                    continue
                v = vr * w + vc
                if dr == 0 or dc == 0:
                    nd = key + side
                    if nd < dist[v]:
                        dist[v] = nd
                        sk[s_tail] = nd
                        sv[s_tail] = v
                        s_tail += 1
                else:
                    nd = key + diag
                    if nd < dist[v]:
                        dist[v] = nd
                        dk[d_tail] = nd
                        dv[d_tail] = v
                        d_tail += 1
    return dist


def navigation_function(free: np.ndarray, spec: GridSpec, goal_cell: tuple[int, int]) -> np.ndarray:
    """Wavefront navigation function: 8-connected geodesic distance (m) to ``goal_cell``.

    ``inf`` on cells that cannot reach the goal (all cells if the goal cell is
    not free). Every reachable cell other than the goal has a strictly lower
    neighbour, so descending it has no local minima.

    The distances are those of ``scipy.sparse.csgraph.dijkstra`` on
    :func:`grid_graph` bit for bit (tested): both relax ``d(u) + w`` in
    float64 with the same weights ``res`` and ``√2·res``, and the values a
    correct Dijkstra settles are then unique, whatever order ties are broken in.

    Parameters
    ----------
    free : (H, W) bool array_like
        Cells the robot may occupy (``PotentialField.free``).
    spec : fusion.GridSpec
        Its grid; ``spec.shape`` must equal ``free.shape``.
    goal_cell : (row, col)
        The source of the wavefront, inside the grid.

    Returns
    -------
    (H, W) float64
        Geodesic distance in metres.
    """
    free = np.ascontiguousarray(free, dtype=np.bool_)
    h, w = spec.shape
    if free.shape != (h, w):
        raise ValueError(f"free has shape {free.shape}, spec.shape is {spec.shape}")
    gr, gc = (int(v) for v in goal_cell)
    if not (0 <= gr < h and 0 <= gc < w):
        raise ValueError(f"goal_cell {goal_cell!r} is outside the {h}x{w} grid")
    res = float(spec.resolution)
    # Same float64 weights as grid_graph's (cost * resolution).
    return _wavefront(free, gr * w + gc, 1.0 * res, _SQRT2 * res).reshape(h, w)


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
    start = check_point(start, "start")
    goal = check_point(goal, "goal")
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
