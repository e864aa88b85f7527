"""The artificial potential field of eqs. (13)–(16), corrected as in ``docs/model.md``.

A map (any of the fusion's layers: Bayes P(o), DS pignistic BetP, or a single
mass layer) becomes obstacles by a threshold; the distance ρ to the nearest
obstacle comes from a Euclidean distance transform; the attractive and
repulsive potentials and their analytic gradients live on the cell centres.

Distance convention (shared by the planner, the A* reference and
:func:`planner.path_metrics`): an obstacle cell is a disc of diameter one cell
around its centre, so the clearance of a point ``p`` is
``min_o |p − o| − res/2`` over obstacle cell centres ``o``; at a cell centre
that is ``res·EDT − res/2``. The field's ρ is that clearance minus the robot
radius (the inflation), so ρ ≤ 0 means the robot's disc touches an obstacle.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.ndimage import binary_erosion, distance_transform_edt
from scipy.spatial import cKDTree

from ..fusion.types import GridSpec

__all__ = ["FieldConfig", "PotentialField", "as_map", "check_point", "sweep_margin"]

_UNKNOWN_MODES = ("free", "obstacle", "cost")
# Floor on ρ (in cells) when evaluating the repulsive *force* inside the
# inflated zone, where eq. (15) is singular: keeps the force finite and
# pointing away from the obstacle so interpolation near the zone stays sane.
_RHO_FLOOR_CELLS = 0.25
_HALF_DIAG = math.sqrt(0.5)
# Segments sampled at more points than this are checked with numpy, not a loop.
_VECTOR_SAMPLES = 16


def sweep_margin(radius_plus_half: float, seg: float) -> float:
    """Extra clearance two points need so the straight segment between them keeps clearance.

    If both ends of a segment of length ``seg`` are at least ``D + δ`` from every
    obstacle centre, every point of it is at least ``sqrt((D+δ)² − seg²/4)``
    from them; ``δ = sqrt(D² + seg²/4) − D`` makes that ``D``.
    """
    d = radius_plus_half
    return float(np.sqrt(d * d + 0.25 * seg * seg) - d)


@dataclass(frozen=True)
class FieldConfig:
    """Settings of the potential field.

    Parameters
    ----------
    xi : float, default 1.0
        ξ of eq. (14), attractive gain (> 0), 1/m².
    eta : float, default 1.0
        η of eq. (15), repulsive gain (> 0), m².
    rho0 : float, default 0.75
        ρ0, influence radius of eq. (15), metres, measured from the inflated
        obstacle boundary (from the boundary, not the centre; docs/model.md).
    robot_radius : float, default 0.25
        Inflation radius, metres (≥ 0).
    obstacle_threshold : float, default 0.65
        Cells with map value ≥ this are obstacles.
    unknown : {"free", "obstacle", "cost"}, default "free"
        How unknown cells count: "free" gives the paper's paths, "obstacle"
        is conservative, "cost" adds ``unknown_cost`` to U on unknown cells.
    unknown_band : float, default 0.02
        A cell is unknown when ``|map − ½| ≤ unknown_band`` (and it is not an
        obstacle): unobserved cells of the Bayes and pignistic maps are ½.
    unknown_cost : float, default 1.0
        Extra potential on unknown cells in "cost" mode (≥ 0).
    """

    xi: float = 1.0
    eta: float = 1.0
    rho0: float = 0.75
    robot_radius: float = 0.25
    obstacle_threshold: float = 0.65
    unknown: str = "free"
    unknown_band: float = 0.02
    unknown_cost: float = 1.0

    def __post_init__(self) -> None:
        for name in ("xi", "eta", "rho0"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"FieldConfig.{name} must be finite and > 0, got {v!r}")
        if not (np.isfinite(self.robot_radius) and self.robot_radius >= 0):
            raise ValueError(f"FieldConfig.robot_radius must be >= 0, got {self.robot_radius!r}")
        if not np.isfinite(self.obstacle_threshold):
            raise ValueError("FieldConfig.obstacle_threshold must be finite")
        if self.unknown not in _UNKNOWN_MODES:
            raise ValueError(
                f"FieldConfig.unknown must be one of {_UNKNOWN_MODES}, got {self.unknown!r}"
            )
        if not (0 <= self.unknown_band < 0.5):
            raise ValueError(
                f"FieldConfig.unknown_band must be in [0, 0.5), got {self.unknown_band}"
            )
        if not (np.isfinite(self.unknown_cost) and self.unknown_cost >= 0):
            raise ValueError(f"FieldConfig.unknown_cost must be >= 0, got {self.unknown_cost!r}")


def check_point(p, name: str) -> np.ndarray:
    """Return ``p`` as a float64 ``(x, y)`` array; ``ValueError`` naming ``name`` otherwise."""
    arr = np.asarray(p, dtype=np.float64).reshape(-1)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite (x, y) pair, got {p!r}")
    return arr


def as_map(map_, spec: GridSpec, name: str = "map") -> np.ndarray:
    """Check a map against its spec and return it as float64 (bool maps give 0/1)."""
    if not isinstance(spec, GridSpec):
        raise ValueError(f"spec must be a fusion.GridSpec, got {type(spec).__name__}")
    arr = np.asarray(map_)
    if arr.dtype == bool:
        arr = arr.astype(np.float64)
    else:
        arr = np.asarray(arr, dtype=np.float64)
    if arr.shape != spec.shape:
        raise ValueError(f"{name} has shape {arr.shape} but its spec has shape {spec.shape}")
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN ({int(np.isnan(arr).sum())} cells)")
    return arr


class PotentialField:
    """Potential field over a grid map, eqs. (13)–(16) corrected (docs/model.md).

    Parameters
    ----------
    map : (H, W) array_like
        Occupancy-like map: P(o), BetP, or a mass layer; bool maps count True as
        obstacle. NaN is rejected.
    spec : fusion.GridSpec
        The map's geometry.
    config : FieldConfig, optional
        Field settings (defaults if None).
    goal : (x, y), optional
        Goal of the attractive potential; without one U_att is 0.
    passable : (H, W) bool, optional
        Cells a grid path may use whatever the map says around them (the
        cells a robot's centre has driven over: it fitted there). Added to
        ``free`` only; the continuous checks (``segment_admissible``, the
        descent) still go by the inflated map, so nothing shortcuts across them.

    Attributes
    ----------
    obstacles : (H, W) bool
        Cells that count as obstacles (threshold, plus unknown in "obstacle" mode).
    unknown : (H, W) bool
        Cells within ``unknown_band`` of ½ that are not obstacles.
    distance : (H, W) float64
        ρ at cell centres, metres: ``res·EDT − res/2 − robot_radius`` (clearance
        from the obstacle boundary minus the inflation); ``inf`` without obstacles.
    free : (H, W) bool
        Cells a grid path may use: ρ above a small margin (``grid_margin``) that
        keeps every straight 8-neighbour step at clearance ≥ robot radius.

    Notes
    -----
    ∇ρ at a cell centre is the unit vector from the nearest obstacle cell centre
    (``distance_transform_edt(..., return_indices=True)``) to the centre: the
    exact gradient of the point-set distance wherever the nearest obstacle is
    unique, without the smearing ``np.gradient`` gives across the medial axis.
    """

    def __init__(self, map, spec: GridSpec, config: FieldConfig | None = None, *, goal=None,
                 passable=None):
        cfg = FieldConfig() if config is None else config
        if not isinstance(cfg, FieldConfig):
            raise ValueError(f"config must be a FieldConfig, got {type(cfg).__name__}")
        m = as_map(map, spec)
        self.spec = spec
        self.config = cfg
        self.map = m
        res = spec.resolution
        obst = m >= cfg.obstacle_threshold
        unknown = (~obst) & (np.abs(m - 0.5) <= cfg.unknown_band)
        if cfg.unknown == "obstacle":
            obst = obst | unknown
        self.obstacles = obst
        self.unknown = unknown
        rows, cols = np.indices(spec.shape)
        self._cx = spec.origin[0] + (cols + 0.5) * res
        self._cy = spec.origin[1] + (rows + 0.5) * res
        if obst.any():
            edt, (ir, ic) = distance_transform_edt(~obst, return_indices=True)
            self._near_x = spec.origin[0] + (ic + 0.5) * res
            self._near_y = spec.origin[1] + (ir + 0.5) * res
            self.distance = res * edt - 0.5 * res - cfg.robot_radius
        else:
            self._near_x = self._near_y = None
            self.distance = np.full(spec.shape, np.inf)
        d_half = cfg.robot_radius + 0.5 * res
        # Grid steps are at most one diagonal (res·√2) long.
        self.grid_margin = sweep_margin(d_half, res * np.sqrt(2.0))
        # Continuous steps are checked at samples this far apart.
        self.sample_spacing = 0.25 * res
        self.point_margin = sweep_margin(d_half, self.sample_spacing)
        self.free = self.distance > self.grid_margin
        if passable is not None:
            passable = np.asarray(passable, dtype=bool)
            if passable.shape != spec.shape:
                raise ValueError(f"passable has shape {passable.shape} but its spec has "
                                 f"shape {spec.shape}")
            self.free = self.free | passable
        # Every point of a "safe" cell is admissible: ρ is 1-Lipschitz and no
        # point of a cell is farther than res/√2 from its centre.
        self._safe = self.distance - res / np.sqrt(2.0) > self.point_margin
        self._maybe = self.distance + res / np.sqrt(2.0) > self.point_margin
        self.goal = None if goal is None else check_point(goal, "goal")
        self._extent = spec.extent

    # ------------------------------------------------------------------ goal
    def with_goal(self, goal) -> PotentialField:
        """Return the same field (obstacles, ρ shared, not recomputed) with another goal."""
        new = copy.copy(self)
        new.goal = check_point(goal, "goal")
        for key in ("U_att", "U", "_grad_att", "gradient_grid", "local_minima"):
            new.__dict__.pop(key, None)
        # The goal-free parts stay cached (copied references).
        return new

    # ------------------------------------------------------------ potentials
    @cached_property
    def U_att(self) -> np.ndarray:
        """Eq. (14): ``½ ξ ‖x − goal‖²`` at cell centres (zeros without a goal)."""
        if self.goal is None:
            return np.zeros(self.spec.shape)
        dx = self._cx - self.goal[0]
        dy = self._cy - self.goal[1]
        return 0.5 * self.config.xi * (dx * dx + dy * dy)

    @cached_property
    def U_rep(self) -> np.ndarray:
        """Eq. (15), corrected: ``½ η (1/ρ − 1/ρ0)²`` for 0 < ρ ≤ ρ0, 0 beyond ρ0.

        ρ is measured from the inflated obstacle boundary (ρ0 from the
        boundary, not the centre; docs/model.md). Departure: ``inf`` where ρ ≤ 0, which
        the paper leaves undefined (the robot's disc would touch an obstacle).
        """
        return self._urep_of_rho(self.distance)

    def _urep_of_rho(self, rho: np.ndarray) -> np.ndarray:
        cfg = self.config
        rho = np.asarray(rho, dtype=np.float64)
        out = np.zeros(rho.shape)
        near = rho <= cfg.rho0
        pos = near & (rho > 0)
        out[pos] = 0.5 * cfg.eta * (1.0 / rho[pos] - 1.0 / cfg.rho0) ** 2
        out[near & ~pos] = np.inf
        return out

    @cached_property
    def U_cost(self) -> np.ndarray:
        """Extra potential on unknown cells ("cost" mode), zeros otherwise."""
        if self.config.unknown != "cost":
            return np.zeros(self.spec.shape)
        return np.where(self.unknown, self.config.unknown_cost, 0.0)

    @cached_property
    def U(self) -> np.ndarray:
        """Eq. (13): ``U = U_att + U_rep``, ``inf`` on cells not ``free``.

        Departure: plus :attr:`U_cost` on unknown cells in "cost" mode (the
        paper has no unknown cells).
        """
        u = self.U_att + self.U_rep + self.U_cost
        return np.where(self.free, u, np.inf)

    def surface(self, cap: float | None = None) -> np.ndarray:
        """U with forbidden cells (``inf``) replaced by ``cap`` for 3-D plots.

        ``cap`` defaults to the largest finite U.
        """
        u = self.U
        fin = np.isfinite(u)
        if cap is None:
            cap = float(u[fin].max()) if fin.any() else 0.0
        return np.where(fin, np.minimum(u, cap), cap)

    # ------------------------------------------------------------- gradients
    @cached_property
    def grad_rho(self) -> tuple[np.ndarray, np.ndarray]:
        """∇ρ at cell centres: unit vector away from the nearest obstacle (0 on obstacles)."""
        if self._near_x is None:
            z = np.zeros(self.spec.shape)
            return z, z.copy()
        dx = self._cx - self._near_x
        dy = self._cy - self._near_y
        n = np.hypot(dx, dy)
        with np.errstate(invalid="ignore", divide="ignore"):
            gx = np.where(n > 0, dx / np.where(n > 0, n, 1.0), 0.0)
            gy = np.where(n > 0, dy / np.where(n > 0, n, 1.0), 0.0)
        return gx, gy

    @cached_property
    def _grad_rep(self) -> tuple[np.ndarray, np.ndarray]:
        # ∇U_rep = −η (1/ρ − 1/ρ0) ρ⁻² ∇ρ for ρ ≤ ρ0 (docs/model.md), ρ floored in
        # the forbidden zone so the force stays finite there. Evaluated only on
        # the cells within ρ0 (it is 0 beyond), which is most of the cost saved.
        cfg = self.config
        gx = np.zeros(self.spec.shape)
        gy = np.zeros(self.spec.shape)
        if self._near_x is None:
            return gx, gy
        near = np.nonzero(self.distance <= cfg.rho0)
        rho = np.maximum(self.distance[near], _RHO_FLOOR_CELLS * self.spec.resolution)
        dx = self._cx[near] - self._near_x[near]
        dy = self._cy[near] - self._near_y[near]
        n = np.hypot(dx, dy)
        # ∇ρ = (p − o)/|p − o|; 0 on obstacle cells themselves (n = 0).
        coef = -cfg.eta * (1.0 / rho - 1.0 / cfg.rho0) / rho**2
        coef = np.divide(coef, n, out=np.zeros_like(n), where=n > 0)
        gx[near] = coef * dx
        gy[near] = coef * dy
        return gx, gy

    @cached_property
    def _grad_cost(self) -> tuple[np.ndarray, np.ndarray]:
        # The unknown cost is a step function: its gradient is taken by central
        # differences so the descent feels a push out of unknown regions.
        if self.config.unknown != "cost" or not self.unknown.any():
            z = np.zeros(self.spec.shape)
            return z, z.copy()
        gy, gx = np.gradient(self.U_cost, self.spec.resolution)
        return gx, gy

    @cached_property
    def _grad_att(self) -> tuple[np.ndarray, np.ndarray]:
        if self.goal is None:
            z = np.zeros(self.spec.shape)
            return z, z.copy()
        xi = self.config.xi
        return xi * (self._cx - self.goal[0]), xi * (self._cy - self.goal[1])

    @cached_property
    def gradient_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """∇U at cell centres, ``(dU/dx, dU/dy)`` arrays (H, W): analytic, eq. (16)."""
        ax, ay = self._grad_att
        rx, ry = self._grad_rep
        cx, cy = self._grad_cost
        return ax + rx + cx, ay + ry + cy

    def gradient(self) -> tuple[np.ndarray, np.ndarray]:
        """∇U at cell centres, ``(dU/dx, dU/dy)``; the force is its negative (eq. 16)."""
        return self.gradient_grid

    @cached_property
    def _fx_static(self) -> np.ndarray:
        return -(self._grad_rep[0] + self._grad_cost[0])

    @cached_property
    def _fy_static(self) -> np.ndarray:
        return -(self._grad_rep[1] + self._grad_cost[1])

    def force(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (16), corrected: ``F = −∇U = F_att + F_rep`` at world points.

        F_att = −ξ (x − goal) is evaluated exactly. Departures: F_rep (and the
        unknown cost force) is bilinearly interpolated between cell centres
        (clamped at the grid's outer half cell), and inside the forbidden zone
        (ρ ≤ 0, where eq. (15) is singular) ρ is floored at ¼ cell so the
        force stays finite and points away from the obstacle.

        Parameters
        ----------
        x, y : array_like
            World coordinates, metres (broadcast together).

        Returns
        -------
        (fx, fy) : arrays of float64
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        fx = self._bilinear(self._fx_static, x, y)
        fy = self._bilinear(self._fy_static, x, y)
        if self.goal is not None:
            fx = fx - self.config.xi * (x - self.goal[0])
            fy = fy - self.config.xi * (y - self.goal[1])
        return fx, fy

    def _bilinear(self, arr: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        spec = self.spec
        h, w = spec.shape
        u = (x - spec.origin[0]) / spec.resolution - 0.5
        v = (y - spec.origin[1]) / spec.resolution - 0.5
        u = np.clip(u, 0.0, w - 1.0)
        v = np.clip(v, 0.0, h - 1.0)
        c0 = np.minimum(np.floor(u).astype(np.int64), max(w - 2, 0))
        r0 = np.minimum(np.floor(v).astype(np.int64), max(h - 2, 0))
        c1 = np.minimum(c0 + 1, w - 1)
        r1 = np.minimum(r0 + 1, h - 1)
        tu = u - c0
        tv = v - r0
        return (
            arr[r0, c0] * (1 - tu) * (1 - tv)
            + arr[r0, c1] * tu * (1 - tv)
            + arr[r1, c0] * (1 - tu) * tv
            + arr[r1, c1] * tu * tv
        )

    # ------------------------------------------------------------ clearance
    @cached_property
    def _tree(self) -> cKDTree | None:
        # Obstacle cells bordering non-obstacle ones: the only candidates for
        # the nearest obstacle of a point outside every obstacle cell.
        if self._near_x is None:
            return None
        obst = self.obstacles
        border = obst & ~binary_erosion(obst, structure=np.ones((3, 3), bool), border_value=1)
        br, bc = np.nonzero(border)
        bx, by = self.spec.cell_to_world(br, bc)
        return cKDTree(np.column_stack([bx, by]))

    def rho_at(self, x, y) -> np.ndarray:
        """ρ of eq. (15) at arbitrary world points, metres (same convention as :attr:`distance`).

        Exact nearest obstacle cell centre from a k-d tree over the obstacle
        cells that border free space; off-grid points get ``-inf``.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        x, y = np.broadcast_arrays(x, y)
        spec = self.spec
        res = spec.resolution
        r, c = spec.world_to_cell(x, y, check=False)
        inside = spec.in_bounds(r, c)
        out = np.full(x.shape, -np.inf)
        if self._tree is None:
            out[inside] = np.inf
            return out
        h, w = spec.shape
        d, _ = self._tree.query(np.column_stack([x.ravel(), y.ravel()]))
        rho = d.reshape(x.shape) - 0.5 * res - self.config.robot_radius
        # A point inside an obstacle cell touches it, whatever the disc model says.
        rho = np.where(
            self.obstacles[np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)],
            -0.5 * res - self.config.robot_radius,
            rho,
        )
        out[inside] = rho[inside]
        return out

    def potential(self, x, y) -> np.ndarray:
        """U of eqs. (13)–(15) at arbitrary world points: exact U_att, U_rep from :meth:`rho_at`.

        Plus the unknown cost of the point's cell ("cost" mode); ``inf`` off the grid.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        rho = self.rho_at(x, y)
        u = self._urep_of_rho(rho)
        if self.goal is not None:
            u = u + 0.5 * self.config.xi * ((x - self.goal[0]) ** 2 + (y - self.goal[1]) ** 2)
        r, c = self.spec.world_to_cell(x, y, check=False)
        inside = self.spec.in_bounds(r, c)
        h, w = self.spec.shape
        cost = self.U_cost[np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)]
        return np.where(inside, u + cost, np.inf)

    def admissible(self, x: float, y: float) -> bool:
        """Whether the robot may stand at ``(x, y)``: on the grid and ρ > ``point_margin``."""
        spec = self.spec
        res = spec.resolution
        c = math.floor((x - spec.origin[0]) / res)
        r = math.floor((y - spec.origin[1]) / res)
        h, w = spec.shape
        if not (0 <= r < h and 0 <= c < w):
            return False
        if self._safe.item(r, c):
            return True
        if not self._maybe.item(r, c):
            return False
        return bool(self.rho_at(x, y) > self.point_margin)

    def segment_admissible(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """Whether the straight segment keeps clearance ≥ robot radius (sampled, see module doc)."""
        spec = self.spec
        res = spec.resolution
        length = math.hypot(x1 - x0, y1 - y0)
        c = math.floor((x0 - spec.origin[0]) / res)
        r = math.floor((y0 - spec.origin[1]) / res)
        h, w = spec.shape
        if 0 <= r < h and 0 <= c < w and self._on_grid(x1, y1):
            # ρ is 1-Lipschitz: the whole segment is within res/√2 + length of
            # the start cell's centre, so one look-up settles most steps.
            if self.distance.item(r, c) - _HALF_DIAG * res - length > self.point_margin:
                return True
        n = max(1, math.ceil(length / self.sample_spacing))
        if n > _VECTOR_SAMPLES:
            return self._samples_admissible(x0, y0, x1, y1, n)
        for k in range(1, n + 1):
            t = k / n
            if not self.admissible(x0 + t * (x1 - x0), y0 + t * (y1 - y0)):
                return False
        return True

    def segment_safe(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """Conservative :meth:`segment_admissible`: all samples in wholly admissible cells.

        Never true where :meth:`segment_admissible` is false; it may be false
        within about a cell of the inflated obstacles, where the exact test
        would pass. Vectorised, for the long segments of path shortcuts.
        """
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / self.sample_spacing))
        t = np.arange(0, n + 1) / n
        r, c = self.spec.world_to_cell(x0 + t * (x1 - x0), y0 + t * (y1 - y0), check=False)
        if not self.spec.in_bounds(r, c).all():
            return False
        return bool(self._safe[r, c].all())

    def _samples_admissible(self, x0: float, y0: float, x1: float, y1: float, n: int) -> bool:
        # Vectorised twin of the scalar loop for long segments (path shortcuts):
        # the same samples and the same rule as :meth:`admissible`.
        t = np.arange(1, n + 1) / n
        x = x0 + t * (x1 - x0)
        y = y0 + t * (y1 - y0)
        spec = self.spec
        r, c = spec.world_to_cell(x, y, check=False)
        if not spec.in_bounds(r, c).all():
            return False
        safe = self._safe[r, c]
        if safe.all():
            return True
        if not self._maybe[r, c].all():
            return False
        unsure = ~safe
        if self.obstacles[r[unsure], c[unsure]].any():
            return False
        # rho_at without its off-grid and inside-obstacle cases (settled above).
        d, _ = self._tree.query(np.column_stack([x[unsure], y[unsure]]))
        rho = d - 0.5 * spec.resolution - self.config.robot_radius
        return bool((rho > self.point_margin).all())

    def _on_grid(self, x: float, y: float) -> bool:
        xmin, xmax, ymin, ymax = self._extent
        return xmin <= x < xmax and ymin <= y < ymax

    @cached_property
    def local_minima(self) -> np.ndarray:
        """Free cells with no lower 8-neighbour in U (the goal's cell included if it is one)."""
        u = self.U
        h, w = u.shape
        pad = np.pad(u, 1, constant_values=np.inf)
        lower = np.zeros(u.shape, dtype=bool)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == 0 and dc == 0:
                    continue
                lower |= pad[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] < u
        return self.free & ~lower
