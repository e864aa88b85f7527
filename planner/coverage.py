"""Survey waypoints through the free space reachable from a start, for scenes without a route."""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from ..fusion.types import GridSpec
from .field import check_point, sweep_margin
from .freespace import clearance_grid, reachable_component
from .grid import grid_graph

__all__ = ["coverage_waypoints"]

# Sources per Dijkstra call: bounds the (sources × cells) distance matrix.
_CHUNK = 32


def coverage_waypoints(
    free, spec: GridSpec, start, *, spacing: float = 1.0, robot_radius: float = 0.25
) -> np.ndarray:
    """Spread survey waypoints over the free space reachable from ``start``.

    The free cells are eroded by the robot radius (the planner's inflation),
    restricted to the 8-connected component of the start's cell, and cut into
    square blocks of ``spacing``; each block that holds reachable cells gives
    one waypoint, the reachable cell nearest the block's centre. Waypoints are
    ordered greedily: from the start, always on to the unvisited waypoint with
    the shortest 8-connected geodesic distance.

    Parameters
    ----------
    free : (H, W) bool array_like
        True where the cell is free.
    spec : fusion.GridSpec
    start : (x, y)
        World start, metres; must lie in a free cell at least ``robot_radius``
        from obstacles.
    spacing : float, default 1.0
        Block size, metres (≥ one cell).
    robot_radius : float, default 0.25

    Returns
    -------
    (N, 2) float64
        Waypoints (cell centres) in visiting order, the start not included.
    """
    fr = np.asarray(free)
    if fr.dtype != bool:
        raise ValueError(f"free must be a bool grid, got dtype {fr.dtype}")
    if fr.shape != spec.shape:
        raise ValueError(f"free has shape {fr.shape} but its spec has shape {spec.shape}")
    start = check_point(start, "start")
    res = spec.resolution
    if not (np.isfinite(spacing) and spacing >= res):
        raise ValueError(f"spacing must be >= the resolution {res}, got {spacing!r}")
    if not (np.isfinite(robot_radius) and robot_radius >= 0):
        raise ValueError(f"robot_radius must be >= 0, got {robot_radius!r}")
    if not spec.contains(*start):
        raise ValueError(f"start {tuple(start)} is outside the map")
    # Same clearance convention and step margin as the planner's free cells.
    clr = clearance_grid(~fr, spec)
    ok = fr & (clr - robot_radius > sweep_margin(robot_radius + 0.5 * res, res * np.sqrt(2.0)))
    sr, sc = (int(v) for v in spec.world_to_cell(*start))
    reach = reachable_component(ok, spec, start, snap=False)
    if not reach.any():
        raise ValueError(f"start {tuple(start)} is within robot_radius of an obstacle")
    k = max(1, round(spacing / res))
    rows, cols = np.nonzero(reach)
    br, bc = rows // k, cols // k
    # Distance of each reachable cell to the centre of its block (in cells).
    dcen = np.hypot(rows + 0.5 - (br + 0.5) * k, cols + 0.5 - (bc + 0.5) * k)
    block = br * (spec.shape[1] // k + 1) + bc
    order = np.lexsort((dcen, block))
    first = np.ones(order.size, bool)
    first[1:] = block[order][1:] != block[order][:-1]
    pick = order[first]
    wr, wc = rows[pick], cols[pick]
    keep = ~((wr == sr) & (wc == sc))
    wr, wc = wr[keep], wc[keep]
    if wr.size == 0:
        return np.zeros((0, 2))
    w = spec.shape[1]
    g = grid_graph(reach, res)
    nodes = np.concatenate([[sr * w + sc], wr * w + wc])
    # Geodesic distances between the start and every waypoint, in chunks.
    dmat = np.empty((nodes.size, nodes.size))
    for i in range(0, nodes.size, _CHUNK):
        d = dijkstra(g, directed=False, indices=nodes[i : i + _CHUNK])
        dmat[i : i + _CHUNK] = d[:, nodes]
    visited = np.zeros(nodes.size, bool)
    visited[0] = True
    cur = 0
    route = []
    for _ in range(nodes.size - 1):
        d = np.where(visited, np.inf, dmat[cur])
        nxt = int(np.argmin(d))
        visited[nxt] = True
        route.append(nxt)
        cur = nxt
    idx = np.asarray(route) - 1
    xs, ys = spec.cell_to_world(wr[idx], wc[idx])
    return np.column_stack([xs, ys])
