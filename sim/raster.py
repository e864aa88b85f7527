"""The one rasterizer: occupancy of solids cut to a height band, by exact cell overlap.

A cell is occupied when it shares a positive area with the footprint of some solid cut to
the band ``lo <= z <= hi`` (the xy projection of solid ∩ band). An occupancy cell holds an
obstacle if any part of it does, so a 3 cm desk panel or a 5 cm table leg is never lost
between cell centres; a face lying exactly on a cell boundary does not mark the
neighbouring cell. Exact (separating-axis test for polygons, nearest-point test for discs)
for boxes at any rotation, upright cylinders and capsules, and spheres; a tilted cylinder
uses a circumscribed 48-gon prism (it errs on the occupied side), a tilted capsule 65
spheres along its axis; ellipsoids alone use the cell-centre rule (no closed-form overlap
test). Convex polygons (upright prisms) are rasterized directly.

Both the layout generator's checks (``sim.layout``) and ``sim.World.ground_truth`` use this
module, so a generated scene is checked on the very raster it is scored against. It needs
no MuJoCo: solids are plain numbers in MuJoCo's geom conventions (``size`` as in
``geom_size``, a world-from-solid rotation matrix), so the world converts its compiled geoms
and the layouts their boxes and cylinders.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from ..fusion.types import GridSpec

__all__ = [
    "BOX",
    "CAPSULE",
    "CYLINDER",
    "ELLIPSOID",
    "SOLID_KINDS",
    "SPHERE",
    "Solid",
    "box_polytope",
    "clearance",
    "convex_hull",
    "overlaps_disc",
    "overlaps_polygon",
    "polygon_mask",
    "prism_polytope",
    "rasterize",
    "slab_polygon",
    "solid_mask",
    "upright_box",
    "upright_cylinder",
]

BOX, CYLINDER, SPHERE, CAPSULE, ELLIPSOID = "box", "cylinder", "sphere", "capsule", "ellipsoid"
#: The solid kinds :func:`solid_mask` understands (MuJoCo's primitive geom types).
SOLID_KINDS = (BOX, CYLINDER, SPHERE, CAPSULE, ELLIPSOID)

#: Sampling of the capsule axis when rasterizing a tilted capsule (vertical ones are exact).
CAPSULE_SAMPLES = 65

#: Sides of the prism that stands in for a tilted cylinder's footprint.
CYLINDER_SIDES = 48

#: Overlaps thinner than this (metres) do not count: a face lying exactly on a
#: cell boundary does not mark the neighbouring cell.
TOUCH = 1e-9


class Solid(NamedTuple):
    """A primitive solid in MuJoCo's geom conventions.

    Attributes
    ----------
    kind : str
        One of :data:`SOLID_KINDS`.
    size : (3,) array
        As ``mujoco.MjModel.geom_size``: box half sizes; cylinder and capsule (radius,
        half-length); sphere (radius, ...); ellipsoid semi-axes.
    pos : (3,) array
        Centre in the world, metres.
    rot : (3, 3) array
        World-from-solid rotation (the solid's axis is its local z).
    name : str
        For messages.
    """

    kind: str
    size: np.ndarray
    pos: np.ndarray
    rot: np.ndarray
    name: str = ""

    @property
    def upright(self) -> bool:
        """Whether the solid's own z axis is the world's (turned about z only)."""
        return abs(float(np.asarray(self.rot)[2, 2])) > 1 - 1e-9

    @property
    def xy_radius(self) -> float:
        """Radius of a disc about the centre's xy that holds the solid's whole footprint."""
        s = np.asarray(self.size, dtype=np.float64)
        if self.upright and self.kind == BOX:
            return float(math.hypot(s[0], s[1]))
        if self.upright and self.kind in (CYLINDER, CAPSULE, SPHERE):
            return float(s[0])
        if self.kind == BOX:
            return float(np.linalg.norm(s[:3]))
        if self.kind == CYLINDER:
            return float(math.hypot(s[0], s[1]))
        if self.kind == CAPSULE:
            return float(s[0] + s[1])
        return float(np.max(s[:3]))


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def upright_box(cx: float, cy: float, hx: float, hy: float, z0: float, height: float,
                yaw: float = 0.0, name: str = "") -> Solid:
    """Return a box standing on ``z0``, ``height`` tall, half sizes ``hx, hy``, turned ``yaw``."""
    return Solid(BOX, np.array([hx, hy, height / 2]), np.array([cx, cy, z0 + height / 2]),
                 _yaw_matrix(yaw), name)


def upright_cylinder(cx: float, cy: float, radius: float, z0: float, height: float,
                     name: str = "") -> Solid:
    """Return an upright cylinder standing on ``z0``, ``height`` tall."""
    return Solid(CYLINDER, np.array([radius, height / 2, 0.0]),
                 np.array([cx, cy, z0 + height / 2]), np.eye(3), name)


# --------------------------------------------------------------------------- polygons


def convex_hull(points) -> np.ndarray:
    """Counter-clockwise convex hull of 2-D points (Andrew's monotone chain), (K, 2)."""
    pts = np.unique(np.round(np.asarray(points, dtype=np.float64), 12), axis=0)
    if len(pts) < 3:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def slab_polygon(verts: np.ndarray, edges: np.ndarray, lo: float, hi: float) -> np.ndarray | None:
    """Footprint (convex polygon) of a convex polytope clipped to the slab lo <= z <= hi.

    The vertices of polytope ∩ slab are the polytope's vertices inside the slab
    and the crossings of its edges with the two planes; their xy convex hull is
    the exact footprint. None if the polytope misses the slab.
    """
    z = verts[:, 2]
    pts = [verts[(z >= lo) & (z <= hi), :2]]
    a, b = verts[edges[:, 0]], verts[edges[:, 1]]
    for plane in (lo, hi):
        za, zb = a[:, 2] - plane, b[:, 2] - plane
        cut = za * zb < 0
        if np.any(cut):
            t = za[cut] / (za[cut] - zb[cut])
            pts.append(a[cut, :2] + t[:, None] * (b[cut, :2] - a[cut, :2]))
    pts = np.concatenate(pts)
    if len(pts) < 3:
        return None
    hull = convex_hull(pts)
    return hull if len(hull) >= 3 else None


def box_polytope(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8, 3) and edges (12, 2) of a box of half sizes ``half`` about the origin."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    edges = np.array(
        [(i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(signs[i] != signs[j]) == 1]
    )
    return signs * np.asarray(half, dtype=np.float64)[:3], edges


def prism_polytope(radius: float, half_len: float, sides: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and edges of the prism circumscribing a cylinder along z (it holds the cylinder)."""
    ang = np.arange(sides) * 2 * np.pi / sides
    r = radius / math.cos(math.pi / sides)
    ring = np.stack([r * np.cos(ang), r * np.sin(ang)], 1)
    verts = np.concatenate(
        [np.c_[ring, np.full(sides, -half_len)], np.c_[ring, np.full(sides, half_len)]]
    )
    k = np.arange(sides)
    edges = np.concatenate(
        [np.c_[k, (k + 1) % sides], np.c_[k + sides, (k + 1) % sides + sides], np.c_[k, k + sides]]
    )
    return verts, edges


def overlaps_polygon(poly: np.ndarray, x: np.ndarray, y: np.ndarray, h: float) -> np.ndarray:
    """Cells (centres x, y, half-size h) that overlap a convex CCW polygon: exact SAT test.

    Separating-axis theorem for two convex sets: the cell's two axes, then each
    polygon edge's normal (the cell is cut off by an edge when even its corner
    furthest inside lies outside).
    """
    out = (x - h < poly[:, 0].max() - TOUCH) & (x + h > poly[:, 0].min() + TOUCH)
    out &= (y - h < poly[:, 1].max() - TOUCH) & (y + h > poly[:, 1].min() + TOUCH)
    for i in range(len(poly)):
        ax, ay = poly[i]
        bx, by = poly[(i + 1) % len(poly)]
        ex, ey = bx - ax, by - ay
        reach = h * (abs(ex) + abs(ey))
        out &= ex * (y - ay) - ey * (x - ax) + reach > TOUCH * math.hypot(ex, ey)
    return out


def overlaps_disc(cx: float, cy: float, r2: float, x: np.ndarray, y: np.ndarray, h: float
                  ) -> np.ndarray:
    """Cells (centres x, y, half-size h) that overlap the disc of squared radius r2."""
    dx = np.maximum(np.abs(x - cx) - h, 0.0)
    dy = np.maximum(np.abs(y - cy) - h, 0.0)
    return dx * dx + dy * dy < r2 - TOUCH


# --------------------------------------------------------------------------- solids


def _check_band(band) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in band)
    except (TypeError, ValueError):
        raise ValueError(f"band must be (lo, hi) heights, got {band!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"band must be finite heights with lo <= hi, got {band!r}")
    return lo, hi


def solid_mask(solid: Solid, band: tuple[float, float], X: np.ndarray, Y: np.ndarray,
               half_cell: float) -> np.ndarray | None:
    """Cells (centres X, Y, half-size ``half_cell``) overlapping the solid's footprint in ``band``.

    The footprint is the xy projection of solid ∩ {lo <= z <= hi}; see the module docstring
    for which kinds are exact. None if the solid misses the band.

    Raises
    ------
    ValueError
        An unknown ``solid.kind`` or a bad band.
    """
    lo, hi = _check_band(band)
    kind = solid.kind
    size = np.asarray(solid.size, dtype=np.float64)
    pos = np.asarray(solid.pos, dtype=np.float64)
    rot = np.asarray(solid.rot, dtype=np.float64).reshape(3, 3)
    if kind == BOX:
        if abs(rot[2, 2]) > 1 - 1e-9:
            # Upright: the footprint is the rectangle itself wherever the box meets the band.
            if pos[2] + size[2] < lo or pos[2] - size[2] > hi:
                return None
            if abs(rot[0, 1]) < 1e-12 or abs(rot[0, 0]) < 1e-12:
                hx, hy = (size[0], size[1]) if abs(rot[0, 1]) < 1e-12 else (size[1], size[0])
                return ((X - half_cell < pos[0] + hx - TOUCH)
                        & (X + half_cell > pos[0] - hx + TOUCH)
                        & (Y - half_cell < pos[1] + hy - TOUCH)
                        & (Y + half_cell > pos[1] - hy + TOUCH))
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * size[:2]
            poly = corners @ rot[:2, :2].T + pos[:2]
            return overlaps_polygon(poly if _ccw(poly) else poly[::-1], X, Y, half_cell)
        v, e = box_polytope(size[:3])
        poly = slab_polygon(v @ rot.T + pos, e, lo, hi)
        return None if poly is None else overlaps_polygon(poly, X, Y, half_cell)
    if kind == CYLINDER:
        r, h = size[0], size[1]
        axis = rot[:, 2]
        if abs(axis[2]) > 1 - 1e-9:
            if pos[2] + h < lo or pos[2] - h > hi:
                return None
            return overlaps_disc(pos[0], pos[1], r * r, X, Y, half_cell)
        v, e = prism_polytope(r, h, CYLINDER_SIDES)
        poly = slab_polygon(v @ rot.T + pos, e, lo, hi)
        return None if poly is None else overlaps_polygon(poly, X, Y, half_cell)
    if kind == SPHERE:
        dz = max(lo - pos[2], 0.0, pos[2] - hi)
        if dz > size[0]:
            return None
        return overlaps_disc(pos[0], pos[1], size[0] ** 2 - dz**2, X, Y, half_cell)
    if kind == ELLIPSOID:
        # (p-c)^T A (p-c) <= 1, minimized over z in the band in closed form.
        A = rot @ np.diag(1.0 / size[:3] ** 2) @ rot.T
        dx, dy = X - pos[0], Y - pos[1]
        dz = np.clip(-(A[0, 2] * dx + A[1, 2] * dy) / A[2, 2], lo - pos[2], hi - pos[2])
        q = (
            A[0, 0] * dx * dx
            + A[1, 1] * dy * dy
            + A[2, 2] * dz * dz
            + 2 * (A[0, 1] * dx * dy + A[0, 2] * dx * dz + A[1, 2] * dy * dz)
        )
        out = q <= 1.0
        return out if out.any() else None
    if kind == CAPSULE:
        r, h = size[0], size[1]
        axis = rot[:, 2]
        if abs(axis[2]) > 1 - 1e-9:
            # Vertical: the segment point nearest the band gives the widest circle.
            dz = max(lo - (pos[2] + h), 0.0, pos[2] - h - hi)
            centres = [(pos[0], pos[1], dz)]
        else:
            centres = [
                (
                    pos[0] + t * axis[0],
                    pos[1] + t * axis[1],
                    max(lo - (pos[2] + t * axis[2]), 0.0, pos[2] + t * axis[2] - hi),
                )
                for t in np.linspace(-h, h, CAPSULE_SAMPLES)
            ]
        out = np.zeros(np.shape(X), bool)
        for cx, cy, dz in centres:
            if dz <= r:
                out |= overlaps_disc(cx, cy, r * r - dz * dz, X, Y, half_cell)
        return out if out.any() else None
    raise ValueError(f"solid {solid.name!r}: unknown kind {kind!r}, expected one of {SOLID_KINDS}")


def _ccw(poly: np.ndarray) -> bool:
    """Whether the polygon's vertices run counter-clockwise (positive shoelace area)."""
    x, y = poly[:, 0], poly[:, 1]
    return float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) > 0


def _window(spec: GridSpec, x: float, y: float, rad: float):
    """Row and column slices of the cells within ``rad`` of (x, y) (None if off the grid)."""
    r0, c0 = spec.world_to_cell(x - rad, y - rad, check=False)
    r1, c1 = spec.world_to_cell(x + rad, y + rad, check=False)
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1) + 1, spec.shape[0]), min(int(c1) + 1, spec.shape[1])
    if r0 >= r1 or c0 >= c1:
        return None
    return slice(r0, r1), slice(c0, c1)


def rasterize(solids: Iterable[Solid], spec: GridSpec, band: tuple[float, float]) -> np.ndarray:
    """Occupancy grid ``spec.shape`` of the solids' footprints in the height ``band``.

    Parameters
    ----------
    solids : iterable of Solid
    spec : fusion.GridSpec
        The grid (row = y, column = x; see ``GridSpec``).
    band : (lo, hi)
        Heights, metres, ``lo <= hi``.

    Returns
    -------
    numpy.ndarray
        (rows, cols) bool: True where a cell overlaps some footprint.
    """
    band = _check_band(band)
    occ = np.zeros(spec.shape, bool)
    res = spec.resolution
    for solid in solids:
        win = _window(spec, float(solid.pos[0]), float(solid.pos[1]),
                      solid.xy_radius + res)
        if win is None:
            continue
        rows, cols = np.mgrid[win[0], win[1]]
        X, Y = spec.cell_to_world(rows, cols)
        mask = solid_mask(solid, band, X, Y, res / 2)
        if mask is not None:
            occ[win] |= mask
    return occ


def polygon_mask(poly, spec: GridSpec) -> np.ndarray:
    """Cells of ``spec`` that overlap the convex polygon ``poly`` ((K, 2) vertices, any order)."""
    hull = convex_hull(poly)
    if len(hull) < 3:
        raise ValueError(f"polygon needs three or more non-collinear vertices, got {len(hull)}")
    occ = np.zeros(spec.shape, bool)
    cx, cy = hull.mean(0)
    win = _window(spec, cx, cy, float(np.hypot(*(hull - [cx, cy]).T).max()) + spec.resolution)
    if win is not None:
        rows, cols = np.mgrid[win[0], win[1]]
        X, Y = spec.cell_to_world(rows, cols)
        occ[win] = overlaps_polygon(hull, X, Y, spec.resolution / 2)
    return occ


def clearance(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """Distance from every cell centre to the nearest occupied cell's centre, metres (0 inside).

    On an exact-overlap raster the true distance from a free cell's centre to the obstacle
    is within half a cell of this along the axes (see ``RobotGeometry.passage_width``).
    """
    return ndimage.distance_transform_edt(~np.asarray(occupied, bool)) * float(resolution)
