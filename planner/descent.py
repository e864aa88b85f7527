"""Depth-first planning (Latombe): steepest descent of the potential, with local-minimum handling.

The paper follows the steepest descent of U in short segments until it is
within tolerance of the goal (its Fig. 4). Here each segment is a fixed-length
step along the force ``F = −∇U`` of eq. (16), bilinearly interpolated between
cell centres (F_att exact). The descent can stall; it is detected by

* **no lower neighbour**: the robot stands in a free cell none of whose
  8-neighbours has a lower U (a discrete local minimum of U), or the force
  vanishes, or every step along it would break the clearance;
* **oscillation**: over the last ``oscillation_window`` steps the net
  displacement is below ``oscillation_tol`` of the distance walked;
* **stalled progress**: the lowest U seen has not dropped for ``stall_steps``
  steps (reported as a local minimum: the descent is circling a basin);
* the **step budget** ``max_steps`` bounds every run.

With ``escape=True`` (default) a stall triggers an escape: first up to
``max_random_escapes`` seeded random walks over the free cells (8-neighbour
moves, ``walk_length`` moves doubling with each walk), each followed by renewed
descent (Barraquand & Latombe's randomized path planner, with its
backtracking: a walk whose descent ends in a minimum no lower than the best so
far is cut from the path, which returns to that minimum), then a
navigation-function fallback: descent of the 8-connected wavefront distance to
the goal, which has no local minima and reaches the goal whenever a route
exists. ``escape=False`` is the paper's
plain steepest descent.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..fusion.types import GridSpec
from .field import FieldConfig, PotentialField, check_point
from .grid import navigation_function

__all__ = ["PlanResult", "PlanStatus", "PlannerConfig", "plan", "shortcut"]

_NB8 = ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))


class PlanStatus(enum.StrEnum):
    """How a plan ended."""

    REACHED = "reached"
    LOCAL_MINIMUM = "local_minimum"
    OSCILLATION = "oscillation"
    BUDGET_EXHAUSTED = "budget_exhausted"
    START_BLOCKED = "start_blocked"
    GOAL_BLOCKED = "goal_blocked"
    OUTSIDE_MAP = "outside_map"


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of :func:`plan`.

    Parameters
    ----------
    field : FieldConfig
        The potential field's settings.
    step : float or None, default None
        Length of one descent segment, metres; None means one grid cell.
    max_steps : int, default 20000
        Budget: descent steps plus random-walk and fallback moves.
    tolerance : float, default 0.1
        The plan has reached the goal within this distance, metres. A goal
        the robot may not stand on is planned to the nearest admissible point
        within it instead, as nav2's planners take their
        ``tolerance`` (the path then ends within it of the goal);
        ``goal_blocked`` only when there is none.
    escape : bool, default True
        Escape local minima (random walks, then the navigation function);
        False is the paper's plain steepest descent.
    seed : int, default 0
        Seed of the random walks.
    max_random_escapes : int, default 4
        Random walks tried before the navigation-function fallback.
    walk_length : int, default 40
        Moves (cells) of the first random walk; each further walk doubles it.
    navigation_fallback : bool, default True
        Use the wavefront navigation function once the random walks are spent.
    oscillation_window : int, default 20
        Steps over which oscillation is judged.
    oscillation_tol : float, default 0.1
        Oscillation when the net displacement over the window is below this
        fraction of the distance walked in it.
    stall_steps : int, default 300
        Stalled when the lowest U seen has not dropped for this many steps.
    smooth : bool, default True
        Post-process the path with :func:`shortcut` (loops cut, then greedy
        line-of-sight shortcuts checked against the inflated obstacles, so the
        clearance is kept). On by default: a descent that escaped local minima
        wanders (random walks, wavefront moves), and its raw length is no
        measure of the route it found (``python -m
        sonarsift.benchmarks.study_plan_length`` compares the settings against
        A*). False gives the descent itself, as in the paper.
    """

    field: FieldConfig = field(default_factory=FieldConfig)
    step: float | None = None
    max_steps: int = 20000
    tolerance: float = 0.1
    escape: bool = True
    seed: int = 0
    max_random_escapes: int = 4
    walk_length: int = 40
    navigation_fallback: bool = True
    oscillation_window: int = 20
    oscillation_tol: float = 0.1
    stall_steps: int = 300
    smooth: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.field, FieldConfig):
            raise ValueError(f"PlannerConfig.field must be a FieldConfig, got {self.field!r}")
        if self.step is not None and not (np.isfinite(self.step) and self.step > 0):
            raise ValueError(f"PlannerConfig.step must be > 0 or None, got {self.step!r}")
        if not (isinstance(self.max_steps, int | np.integer) and self.max_steps > 0):
            raise ValueError(
                f"PlannerConfig.max_steps must be a positive int, got {self.max_steps!r}"
            )
        if not (np.isfinite(self.tolerance) and self.tolerance > 0):
            raise ValueError(f"PlannerConfig.tolerance must be > 0, got {self.tolerance!r}")
        for name in ("max_random_escapes", "walk_length"):
            v = getattr(self, name)
            if not (isinstance(v, int | np.integer) and v >= 0):
                raise ValueError(f"PlannerConfig.{name} must be an int >= 0, got {v!r}")
        win = self.oscillation_window
        if not (isinstance(win, int | np.integer) and win >= 2):
            raise ValueError("PlannerConfig.oscillation_window must be an int >= 2")
        if not (0 <= self.oscillation_tol < 1):
            raise ValueError(
                f"PlannerConfig.oscillation_tol must be in [0, 1), got {self.oscillation_tol}"
            )
        if not (isinstance(self.stall_steps, int | np.integer) and self.stall_steps >= 1):
            raise ValueError("PlannerConfig.stall_steps must be an int >= 1")
        for name in ("escape", "navigation_fallback", "smooth"):
            v = getattr(self, name)
            if not isinstance(v, bool | np.bool_):
                raise ValueError(f"PlannerConfig.{name} must be a bool, got {v!r}")


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Outcome of :func:`plan`.

    Attributes
    ----------
    path : (N, 2) float64
        World path from the start (N ≥ 1); ends at the goal when reached.
    status : PlanStatus
    escapes : int
        Escapes used (random walks plus the navigation fallback).
    time_s : float
        Wall-clock planning time, seconds (field construction included).
    """

    path: np.ndarray
    status: PlanStatus
    escapes: int
    time_s: float

    @property
    def reached(self) -> bool:
        """Whether the plan reached the goal."""
        return self.status is PlanStatus.REACHED


class _Descent:
    """Mutable state of one planning run."""

    def __init__(self, fld: PotentialField, goal: np.ndarray, cfg: PlannerConfig):
        self.f = fld
        self.cfg = cfg
        self.spec = fld.spec
        self.goal = (float(goal[0]), float(goal[1]))
        self.step = fld.spec.resolution if cfg.step is None else float(cfg.step)
        self.xs: list[float] = []
        self.ys: list[float] = []
        self.steps = 0
        self.rng = np.random.default_rng(cfg.seed)
        self._nav: np.ndarray | None = None
        self._nav_cell: tuple[int, int] | None = None
        gr, gc = self.spec.world_to_cell(*self.goal)
        self.goal_cell = (int(gr), int(gc))
        # Scalar access to the arrays the inner loop reads.
        res = self.spec.resolution
        self.res = res
        self.ox, self.oy = self.spec.origin
        self.h, self.w = self.spec.shape
        self.fx = fld._fx_static
        self.fy = fld._fy_static
        self.xi = fld.config.xi
        self.free = fld.free
        self.dist = fld.distance
        self.cost = fld.U_cost
        self.gx0, self.gy0 = self.goal
        cfg_f = fld.config
        self.eta, self.rho0 = cfg_f.eta, cfg_f.rho0
        self.cx0 = self.ox + 0.5 * res
        self.cy0 = self.oy + 0.5 * res

    # -------------------------------------------------------------- helpers
    def cell(self, x: float, y: float) -> tuple[int, int]:
        return int((y - self.oy) // self.res), int((x - self.ox) // self.res)

    def force(self, x: float, y: float) -> tuple[float, float]:
        # Eq. (16), F = F_att + F_rep: scalar twin of PotentialField.force
        # (same bilinear F_rep, exact F_att; the loop is per step).
        u = min(max((x - self.ox) / self.res - 0.5, 0.0), self.w - 1.0)
        v = min(max((y - self.oy) / self.res - 0.5, 0.0), self.h - 1.0)
        c0 = min(int(u), max(self.w - 2, 0))
        r0 = min(int(v), max(self.h - 2, 0))
        c1 = min(c0 + 1, self.w - 1)
        r1 = min(r0 + 1, self.h - 1)
        tu = u - c0
        tv = v - r0
        a = (1 - tu) * (1 - tv)
        b = tu * (1 - tv)
        c = (1 - tu) * tv
        d = tu * tv
        fx, fy = self.fx.item, self.fy.item
        gx = fx(r0, c0) * a + fx(r0, c1) * b + fx(r1, c0) * c + fx(r1, c1) * d
        gy = fy(r0, c0) * a + fy(r0, c1) * b + fy(r1, c0) * c + fy(r1, c1) * d
        return (float(gx - self.xi * (x - self.goal[0])), float(gy - self.xi * (y - self.goal[1])))

    def u_cell(self, r: int, c: int) -> float:
        """U at a cell centre (eqs. 13–15), computed on demand: inf off-grid or not free."""
        if not (0 <= r < self.h and 0 <= c < self.w) or not self.free.item(r, c):
            return math.inf
        dx = self.cx0 + c * self.res - self.gx0
        dy = self.cy0 + r * self.res - self.gy0
        u = 0.5 * self.xi * (dx * dx + dy * dy) + self.cost.item(r, c)
        rho = self.dist.item(r, c)
        if rho <= self.rho0:
            u += 0.5 * self.eta * (1.0 / rho - 1.0 / self.rho0) ** 2
        return u

    def is_local_min(self, r: int, c: int) -> bool:
        """No 8-neighbour with a lower U (same rule as PotentialField.local_minima)."""
        u = self.u_cell(r, c)
        if u == math.inf:
            return False
        return all(self.u_cell(r + dr, c + dc) >= u for dr, dc in _NB8)

    def add(self, x: float, y: float) -> None:
        self.xs.append(x)
        self.ys.append(y)

    def nav(self) -> np.ndarray:
        if self._nav is None:
            self._nav = navigation_function(self.f.free, self.spec, self.nav_cell())
        return self._nav

    def nav_cell(self) -> tuple[int, int]:
        """Return the free cell the wavefront starts from: the goal's, else one in line of it.

        A goal near an obstacle may be admissible while its cell's centre is
        not free; a wavefront from that cell reaches nothing.
        """
        if self._nav_cell is None:
            r, c = self.goal_cell
            near = None if self.f.free[r, c] else self.to_grid(*self.goal)
            self._nav_cell = (r, c) if near is None else near
        return self._nav_cell

    def to_grid(self, x: float, y: float) -> tuple[int, int] | None:
        """Find a free cell whose centre the robot can step to from (x, y), or None."""
        r, c = self.cell(x, y)
        cands = [(r, c)] + [(r + dr, c + dc) for dr, dc in _NB8]
        best = None
        for rr, cc in cands:
            if 0 <= rr < self.h and 0 <= cc < self.w and self.f.free[rr, cc]:
                cx = self.ox + (cc + 0.5) * self.res
                cy = self.oy + (rr + 0.5) * self.res
                if self.f.segment_admissible(x, y, cx, cy):
                    if (rr, cc) == (r, c):
                        return rr, cc
                    if best is None:
                        best = (rr, cc)
        return best

    def move_to_cell(self, r: int, c: int) -> None:
        x = self.ox + (c + 0.5) * self.res
        y = self.oy + (r + 0.5) * self.res
        if (x, y) != (self.xs[-1], self.ys[-1]):
            self.add(x, y)
            self.steps += 1

    # ------------------------------------------------------------ escapes
    def random_walk(self, length: int) -> bool:
        """Barraquand–Latombe escape: a seeded random walk of ``length`` moves over free cells."""
        start = self.to_grid(self.xs[-1], self.ys[-1])
        if start is None:
            return False
        r, c = start
        self.move_to_cell(r, c)
        free = self.f.free
        # Loop-erased walk: a revisited cell cuts the loop since its last
        # visit off the path, so the walk adds displacement, not wiggles.
        seen = {(r, c): len(self.xs)}
        for _ in range(length):
            if self.steps >= self.cfg.max_steps:
                break
            nbs = [
                (r + dr, c + dc)
                for dr, dc in _NB8
                if 0 <= r + dr < self.h and 0 <= c + dc < self.w and free[r + dr, c + dc]
            ]
            if not nbs:
                break
            r, c = nbs[int(self.rng.integers(len(nbs)))]
            self.steps += 1
            at = seen.get((r, c))
            if at is not None:
                for cell in [k for k, v in seen.items() if v > at]:
                    del seen[cell]
                del self.xs[at:], self.ys[at:]
            else:
                seen[(r, c)] = len(self.xs) + 1
            if at is None:
                self.add(self.ox + (c + 0.5) * self.res, self.oy + (r + 0.5) * self.res)
        return True

    def navigate(self) -> bool:
        """Descend the wavefront navigation function to the goal cell; False if unreachable."""
        start = self.to_grid(self.xs[-1], self.ys[-1])
        if start is None:
            return False
        nav = self.nav()
        r, c = start
        if not np.isfinite(nav[r, c]):
            return False
        self.move_to_cell(r, c)
        target = self.nav_cell()
        while (r, c) != target and self.steps < self.cfg.max_steps:
            best, br, bc = nav[r, c], r, c
            for dr, dc in _NB8:
                rr, cc = r + dr, c + dc
                if 0 <= rr < self.h and 0 <= cc < self.w and nav[rr, cc] < best:
                    best, br, bc = nav[rr, cc], rr, cc
            r, c = br, bc
            self.move_to_cell(r, c)
        if (r, c) == target and (self.xs[-1], self.ys[-1]) != self.goal and \
                self.f.segment_admissible(self.xs[-1], self.ys[-1], *self.goal):
            self.add(*self.goal)  # the last stretch off the cell grid, in line of sight
            self.steps += 1
        return True

    # ------------------------------------------------------------ descent
    def descend(self) -> PlanStatus:
        """Steepest descent until reached, stuck or out of budget."""
        cfg = self.cfg
        f = self.f
        gx, gy = self.goal
        step = self.step
        tol = cfg.tolerance
        approach = max(step, self.res)
        win = cfg.oscillation_window
        k0 = len(self.xs) - 1  # index where this descent began
        best_u = math.inf
        best_at = self.steps
        cum = [0.0]  # distance walked in this descent, per step: the oscillation window
        while True:
            x, y = self.xs[-1], self.ys[-1]
            dist = math.hypot(gx - x, gy - y)
            if dist <= tol:
                return PlanStatus.REACHED
            if dist <= approach and f.segment_admissible(x, y, gx, gy):
                # Final approach: the goal itself is admissible and in reach.
                self.add(gx, gy)
                self.steps += 1
                return PlanStatus.REACHED
            if self.steps >= cfg.max_steps:
                return PlanStatus.BUDGET_EXHAUSTED
            r, c = self.cell(x, y)
            if (r, c) != self.goal_cell and self.is_local_min(r, c):
                return PlanStatus.LOCAL_MINIMUM
            fx, fy = self.force(x, y)
            n = math.hypot(fx, fy)
            if not n > 1e-12:
                return PlanStatus.LOCAL_MINIMUM
            s = step
            for _ in range(4):
                nx, ny = x + s * fx / n, y + s * fy / n
                if f.segment_admissible(x, y, nx, ny):
                    break
                s *= 0.5
            else:
                return PlanStatus.LOCAL_MINIMUM
            self.add(nx, ny)
            self.steps += 1
            cum.append(cum[-1] + s)
            k = len(self.xs) - 1
            if k - k0 >= win:
                walked = cum[-1] - cum[-1 - win]
                net = math.hypot(nx - self.xs[k - win], ny - self.ys[k - win])
                if net < cfg.oscillation_tol * walked:
                    return PlanStatus.OSCILLATION
            rr, cc = self.cell(nx, ny)
            u = self.u_cell(rr, cc)
            if u < best_u:
                best_u, best_at = u, self.steps
            elif self.steps - best_at >= cfg.stall_steps:
                return PlanStatus.LOCAL_MINIMUM


def plan(
    map,
    spec: GridSpec,
    start,
    goal,
    config: PlannerConfig | None = None,
    *,
    field: PotentialField | None = None,
) -> PlanResult:
    """Depth-first planning on a map: steepest descent of U (eqs. 13–16), escapes optional.

    Follows F = −∇U of eq. (16), corrected (docs/model.md), in steps of
    ``config.step`` (see the module doc). Departures from the paper: the
    steps follow the interpolated force (not the cell neighbourhood); stalls
    are detected and named; with ``config.escape`` (default) they are escaped
    by random walks and the wavefront fallback; ``config.smooth`` shortcuts
    the result (:func:`shortcut`).

    Parameters
    ----------
    map : (H, W) array_like
        Fused map (P(o), BetP or a mass layer); NaN is rejected.
    spec : fusion.GridSpec
    start, goal : (x, y)
        World points, metres (finite; off-grid gives ``outside_map``).
    config : PlannerConfig, optional
    field : PotentialField, optional
        A field already built on this map and spec with ``config.field`` (its
        goal is replaced), to save the distance transform when replanning.

    Returns
    -------
    PlanResult
        ``status`` is ``outside_map`` if start or goal is off the grid,
        ``start_blocked`` if it lies within the robot radius of an obstacle,
        ``goal_blocked`` if the goal does and no admissible point lies
        within ``tolerance`` of it, else how the descent ended.
    """
    t0 = time.perf_counter()
    cfg = PlannerConfig() if config is None else config
    if not isinstance(cfg, PlannerConfig):
        raise ValueError(f"config must be a PlannerConfig, got {type(cfg).__name__}")
    start = check_point(start, "start")
    goal = check_point(goal, "goal")

    def done(path, status, escapes=0):
        return PlanResult(
            np.asarray(path, dtype=np.float64).reshape(-1, 2),
            status,
            escapes,
            time.perf_counter() - t0,
        )

    if field is None:
        fld = PotentialField(map, spec, cfg.field, goal=goal)
    else:
        if field.spec != spec or field.config != cfg.field:
            raise ValueError("field was built with another spec or FieldConfig")
        fld = field.with_goal(goal)
    if not (spec.contains(*start) and spec.contains(*goal)):
        return done([start], PlanStatus.OUTSIDE_MAP)
    if not fld.admissible(*start):
        return done([start], PlanStatus.START_BLOCKED)
    if not fld.admissible(*goal):
        near = _admissible_near(fld, goal, cfg.tolerance)
        if near is None:
            return done([start], PlanStatus.GOAL_BLOCKED)
        # Plan to the admissible point instead; what is left of the tolerance
        # keeps the path's end within ``tolerance`` of the goal asked for.
        gap = math.hypot(near[0] - goal[0], near[1] - goal[1])
        goal = np.array(near)
        fld = fld.with_goal(goal)
        cfg = dataclasses.replace(cfg, tolerance=cfg.tolerance - gap)

    run = _Descent(fld, goal, cfg)
    run.add(float(start[0]), float(start[1]))
    escapes = walks = 0
    nav_used = False
    # Backtracking (RPP): the best local minimum found so far and where the
    # path reached it; a walk whose descent ends no lower is cut off the path.
    best_u, mark = math.inf, 1
    while True:
        status = run.descend()
        if status in (PlanStatus.REACHED, PlanStatus.BUDGET_EXHAUSTED) or not cfg.escape:
            break
        u_here = float(fld.potential(run.xs[-1], run.ys[-1]))
        if walks > 0 and not u_here < best_u:
            del run.xs[mark:], run.ys[mark:]
        else:
            best_u, mark = u_here, len(run.xs)
        if walks < cfg.max_random_escapes:
            # Walks double in length: a basin too wide for one walk may not be for the next.
            length = cfg.walk_length * 2**walks
            walks += 1
            escapes += 1
            if not run.random_walk(length):
                break
        elif cfg.navigation_fallback and not nav_used:
            nav_used = True
            if not run.navigate():
                break  # no route from here: report the stall
            escapes += 1
        else:
            break
        if run.steps >= cfg.max_steps:
            status = PlanStatus.BUDGET_EXHAUSTED
            break
    path = np.column_stack([run.xs, run.ys])
    if cfg.smooth:
        path = shortcut(path, fld)
    return done(path, status, escapes)


#: Points per tolerance radius at which :func:`_admissible_near` looks for an
#: admissible stand-in goal (admissibility is continuous, not per cell).
_NEAR_SAMPLES = 8


def _admissible_near(fld: PotentialField, goal, tolerance: float) -> tuple[float, float] | None:
    """Return the admissible point nearest ``goal``, nearer than ``tolerance``, or None.

    Looked for on a square lattice of spacing ``tolerance / 8`` about the goal.
    """
    step = tolerance / _NEAR_SAMPLES
    k = np.arange(-_NEAR_SAMPLES, _NEAR_SAMPLES + 1) * step
    dx, dy = np.meshgrid(k, k)
    d = np.hypot(dx, dy).ravel()
    order = np.argsort(d, kind="stable")
    for i in order:
        if d[i] >= tolerance:
            break
        x, y = float(goal[0] + dx.flat[i]), float(goal[1] + dy.flat[i])
        if fld.admissible(x, y):
            return x, y
    return None


def shortcut(path, field: PotentialField) -> np.ndarray:
    """Cut loops and shortcut a path by line of sight on the field's inflated free space.

    Not from the paper (its descent path is used as is): a post-process for
    paths that escaped local minima, whose random walks and wavefront moves
    leave loops and cell-to-cell zig-zags. Two passes, both keeping the
    endpoints and every segment's clearance ≥ the robot radius (each new
    segment is checked with :meth:`PotentialField.segment_admissible`, the
    same test as the descent's steps):

    1. loop erasure: from each kept vertex, jump to the last later vertex
       within one cell of it (a return to where the path already was);
    2. greedy shortcut: from each kept vertex, jump to a far later vertex
       whose straight segment stays admissible (galloping search).

    Parameters
    ----------
    path : (N, 2) array_like
        World path whose segments are admissible in ``field`` (as ``plan``
        returns them).
    field : PotentialField
        The field the path was planned on (its obstacles and inflation).

    Returns
    -------
    (N', 2) float64
        A sub-sequence of the vertices, N' ≤ N, never longer than ``path``.
    """
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1:
        raise ValueError(f"path must have shape (N, 2) with N >= 1, got {p.shape}")
    if not isinstance(field, PotentialField):
        raise ValueError(f"field must be a PotentialField, got {type(field).__name__}")
    if p.shape[0] < 3:
        return p.copy()
    ok = field.segment_admissible
    # Pass 2 first tries the conservative test (all samples in wholly
    # admissible cells, one numpy look-up), the exact one only where it fails.
    safe = field.segment_safe
    # 1. Loop erasure.
    tree = cKDTree(p)
    near = tree.query_ball_point(p, r=field.spec.resolution)
    keep = []
    i, n = 0, p.shape[0]
    while i < n - 1:
        keep.append(i)
        nxt = i + 1
        for j in sorted(near[i], reverse=True):
            if j <= i + 1:
                break
            if ok(p[i, 0], p[i, 1], p[j, 0], p[j, 1]):
                nxt = j
                break
        i = nxt
    keep.append(n - 1)
    q = p[keep]
    # 2. Greedy line-of-sight shortcut. From each anchor the farthest vertex
    # is searched by galloping then bisection (visibility is not monotone
    # along the path, so this finds a far visible vertex, not always the
    # farthest); every accepted segment is checked, and O(log N) checks per
    # anchor instead of N keep long paths cheap.
    def visible(a: int, b: int) -> bool:
        x0, y0, x1, y1 = q[a, 0], q[a, 1], q[b, 0], q[b, 1]
        return safe(x0, y0, x1, y1) or ok(x0, y0, x1, y1)

    out = [0]
    a, last = 0, len(q) - 1
    while a < last:
        lo, hi, k = a + 1, last + 1, 1  # lo visible (a path segment), hi not (or past the end)
        while lo < last:
            j = min(lo + k, last)
            if visible(a, j):
                lo, k = j, 2 * k
            else:
                hi = j
                break
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if visible(a, mid):
                lo = mid
            else:
                hi = mid
        out.append(lo)
        a = lo
    return q[out]
