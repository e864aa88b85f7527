"""Path quality against the ground truth: length, A* ratio, clearance, turning, swept collision.

Clearance uses the same convention as the field (module ``planner.field``):
an occupied ground-truth cell is a disc of diameter one cell around its
centre, so the clearance of a point is the distance to the nearest occupied
cell centre minus half a cell (0 for a point inside an occupied cell or off
the grid). It is computed with a k-d tree over the occupied cells that border
free space: an implementation independent of the planner's distance transform.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import binary_erosion
from scipy.spatial import cKDTree

from ..fusion.types import GridSpec
from .field import FieldConfig, as_map
from .grid import astar_length, path_length

__all__ = ["clearance", "densify", "path_metrics"]


def densify(path: np.ndarray, max_spacing: float) -> np.ndarray:
    """Points along the polyline no farther apart than ``max_spacing`` (vertices kept)."""
    p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] < 2:
        return p.copy()
    seg = np.diff(p, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(*seg.T) / max_spacing).astype(np.int64))
    parts = [p[:1]]
    for a, d, k in zip(p[:-1], seg, n, strict=True):
        t = np.arange(1, k + 1)[:, None] / k
        parts.append(a + t * d)
    return np.vstack(parts)


def clearance(points: np.ndarray, truth: np.ndarray, spec: GridSpec) -> np.ndarray:
    """Clearance (m) of world points against a boolean occupancy grid (see module doc)."""
    occ = np.asarray(truth, dtype=bool)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    r, c = spec.world_to_cell(pts[:, 0], pts[:, 1], check=False)
    inside = spec.in_bounds(r, c)
    out = np.zeros(pts.shape[0])
    if not occ.any():
        out[inside] = np.inf
        return out
    # Only occupied cells next to a non-occupied one can be nearest to a free point.
    border = occ & ~binary_erosion(occ, structure=np.ones((3, 3), bool), border_value=1)
    br, bc = np.nonzero(border)
    bx, by = spec.cell_to_world(br, bc)
    tree = cKDTree(np.column_stack([bx, by]))
    d, _ = tree.query(pts)
    clr = d - 0.5 * spec.resolution
    h, w = spec.shape
    in_occ = occ[np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)]
    ok = inside & ~in_occ
    out[ok] = np.maximum(clr[ok], 0.0)
    return out


def path_metrics(path, truth, spec: GridSpec, *, robot_radius: float = 0.25) -> dict:
    """Quality of a path against the ground-truth occupancy.

    Parameters
    ----------
    path : (N, 2) array_like
        World path, metres.
    truth : (H, W) bool array_like
        Ground-truth occupancy (True = occupied) on ``spec``.
    spec : fusion.GridSpec
    robot_radius : float, default 0.25
        Robot radius, metres: the inflation of the reference A* and the swept test.

    Returns
    -------
    dict
        ``length_m`` polyline length; ``length_ratio`` length over the A*
        length on the ground truth between the path's endpoints (8-connected,
        so a smooth path can score slightly below 1; NaN where A* finds no
        route); ``min_clearance_m`` / ``mean_clearance_m`` over the path densified
        at ≤ half a cell; ``turning_rad`` sum of |heading change| between
        consecutive non-zero segments; ``collides`` whether any densified point
        has clearance below ``robot_radius``.
    """
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1:
        raise ValueError(f"path must have shape (N, 2) with N >= 1, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("path contains NaN or infinite values")
    occ = as_map(truth, spec, "truth") >= 0.5
    if not (np.isfinite(robot_radius) and robot_radius >= 0):
        raise ValueError(f"robot_radius must be >= 0, got {robot_radius!r}")
    length = path_length(p)
    ref = astar_length(occ, spec, p[0], p[-1], config=FieldConfig(robot_radius=robot_radius))
    if not math.isfinite(ref):
        ratio = math.nan
    elif ref == 0.0:
        ratio = 1.0 if length == 0.0 else math.inf
    else:
        ratio = length / ref
    dense = densify(p, 0.5 * spec.resolution)
    clr = clearance(dense, occ, spec)
    seg = np.diff(p, axis=0)
    seg = seg[np.hypot(*seg.T) > 1e-12] if seg.size else seg
    if seg.shape[0] >= 2:
        head = np.arctan2(seg[:, 1], seg[:, 0])
        turn = float(np.abs(np.angle(np.exp(1j * np.diff(head)))).sum())
    else:
        turn = 0.0
    return {
        "length_m": length,
        "length_ratio": float(ratio),
        "min_clearance_m": float(clr.min()),
        "mean_clearance_m": float(clr.mean()),
        "turning_rad": turn,
        "collides": bool((clr < robot_radius).any()),
    }
