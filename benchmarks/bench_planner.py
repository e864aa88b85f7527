"""Speed of the potential-field planner: field + plan across a 400×400 map at 5 cm.

The reference is written in the style of PythonRobotics'
``potential_field_planning.py`` (the common teaching code): the potential of
every cell is evaluated in Python loops, each cell looping over *all* obstacle
points for its nearest one, then the robot descends cell by cell over the
8-neighbourhood. It computes the same U (eqs. 13–15, same ρ convention and
inflation), checked against ours before any timing is reported.

The reference's cost grows with the number of obstacle points, ours hardly
does, so the ratio depends on the scene; three are reported so the figure is
not picked to flatter:

* ``pillars-24``: six 2×2-cell pillars (24 obstacle points), the sparsest;
* ``pillars-96``: six 4×4-cell pillars (96 points);
* ``office``: a 20 m × 20 m office (outer walls, a corridor with doors, rooms,
  desks; thousands of obstacle points; 1.5 m doors). The reference would take minutes
  here, so its per-cell loop is run on a sample of rows (all obstacle points,
  every cell of those rows) and scaled to the whole map: its cost per cell
  is one pass over the obstacle points, the same for every row. Its descent
  then runs on the whole potential (ours, equal to the reference's on the
  sampled rows). The table says so in the row's name.

The routes are ones the plain descent completes (no escapes), so both
planners do the same job. A last row times the office with a route across
walls that needs escapes (no reference: the teaching code has none).

Run: ``python -m sonarsift.benchmarks.bench_planner [--quick]``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..fusion import GridSpec
from ..planner import FieldConfig, PlannerConfig, PotentialField, plan
from ._timing import main, median_time

_PILLARS = ((0.2, 0.3), (0.45, 0.55), (0.7, 0.6), (0.35, 0.75), (0.6, 0.3), (0.8, 0.85))


def _pillars(n: int, res: float, side: int):
    spec = GridSpec((0.0, 0.0), res, (n, n))
    m = np.zeros(spec.shape)
    for fr, fc in _PILLARS:
        r, c = int(fr * n), int(fc * n)
        m[r : r + side, c : c + side] = 1.0
    size = n * res
    return m, spec, (0.05 * size, 0.05 * size), (0.95 * size, 0.93 * size)


def _office(n: int, res: float):
    """Build an office on an n×n grid (20 m wide at n = 400): walls 10 cm, doors 1.5 m.

    Doors are 1.5 m: through a 1 m door the default field (ρ0 = 0.75 m beyond
    a 0.25 m inflation) has a local minimum in front of it.
    """
    spec = GridSpec((0.0, 0.0), res, (n, n))
    size = n * res
    X, Y = spec.cell_centres()
    m = np.zeros(spec.shape)

    def fill(x0, y0, x1, y1, value=1.0):
        m[(X >= x0 * size) & (X < x1 * size) & (Y >= y0 * size) & (Y < y1 * size)] = value

    t = 0.1 / size  # wall thickness, as a fraction of the map
    door = 1.5 / size
    fill(0, 0, 1, t)
    fill(0, 1 - t, 1, 1)
    fill(0, 0, t, 1)
    fill(1 - t, 0, 1, 1)
    for yw in (0.42, 0.58):  # corridor walls, a door into every room
        fill(0, yw, 1, yw + t)
        for xd in (0.1, 0.35, 0.6, 0.85):
            fill(xd, yw - t, xd + door, yw + 2 * t, 0.0)
    for xw in (0.25, 0.5, 0.75):  # room walls
        fill(xw, 0, xw + t, 0.42)
        fill(xw, 0.58 + t, xw + t, 1)
    for x0, y0 in ((0.05, 0.05), (0.55, 0.1), (0.8, 0.25), (0.3, 0.7), (0.55, 0.85), (0.8, 0.7)):
        fill(x0, y0, x0 + 0.06, y0 + 0.03)  # desks, 1.2 m × 0.6 m
    # Straight through two facing doors; and room to room across the walls.
    xc = (0.1 + 0.5 * door) * size  # centre of the first doors
    straight = ((xc, 0.2 * size), (xc, 0.8 * size))
    across = ((0.15 * size, 0.3 * size), (0.9 * size, 0.9 * size))

    def centre(p):
        # At a cell centre: a goal on a cell boundary ties two cells' U and
        # the reference's 8-neighbour descent hops between them for ever.
        x, y = spec.cell_to_world(*spec.world_to_cell(*p))
        return float(x), float(y)

    straight = tuple(centre(p) for p in straight)
    across = tuple(centre(p) for p in across)
    return m, spec, straight, across


def reference_potential(m, spec, goal, cfg: FieldConfig, rows=None):
    """PythonRobotics-style potential: per-cell Python loops over all obstacle points."""
    res = spec.resolution
    ox0, oy0 = spec.origin
    obs_r, obs_c = np.nonzero(m >= cfg.obstacle_threshold)
    ox = [ox0 + (c + 0.5) * res for c in obs_c]
    oy = [oy0 + (r + 0.5) * res for r in obs_r]
    h, w = spec.shape
    rows = range(h) if rows is None else rows
    pmap = {}
    for ir in rows:
        y = oy0 + (ir + 0.5) * res
        line = [0.0] * w
        for ic in range(w):
            x = ox0 + (ic + 0.5) * res
            ug = 0.5 * cfg.xi * math.hypot(x - goal[0], y - goal[1]) ** 2
            dmin = float("inf")
            for i in range(len(ox)):
                d = math.hypot(x - ox[i], y - oy[i])
                if d < dmin:
                    dmin = d
            rho = dmin - 0.5 * res - cfg.robot_radius
            if rho <= 0:
                uo = float("inf")
            elif rho <= cfg.rho0:
                uo = 0.5 * cfg.eta * (1.0 / rho - 1.0 / cfg.rho0) ** 2
            else:
                uo = 0.0
            line[ic] = ug + uo
        pmap[ir] = line
    return pmap


def reference_descent(pmap, spec, start, goal, max_steps: int = 100_000):
    """PythonRobotics-style descent: to the lowest 8-neighbour until the goal cell."""
    res = spec.resolution
    ox0, oy0 = spec.origin
    h, w = spec.shape
    motion = [(1, 0), (0, 1), (-1, 0), (0, -1), (-1, -1), (-1, 1), (1, -1), (1, 1)]
    ir = int((start[1] - oy0) / res)
    ic = int((start[0] - ox0) / res)
    gr = int((goal[1] - oy0) / res)
    gc = int((goal[0] - ox0) / res)
    path = [(ic, ir)]
    for _ in range(max_steps):
        if (ir, ic) == (gr, gc):
            return path
        best, br, bc = float("inf"), -1, -1
        for dr, dc in motion:
            r, c = ir + dr, ic + dc
            if 0 <= r < h and 0 <= c < w and pmap[r][c] < best:
                best, br, bc = pmap[r][c], r, c
        ir, ic = br, bc
        path.append((ic, ir))
    raise RuntimeError("reference descent did not reach the goal")


def _check_same_u(pmap, field: PotentialField, what: str) -> None:
    rows = sorted(pmap)
    ref = np.array([pmap[r] for r in rows])
    ok = field.free[rows]
    if not np.allclose(ref[ok], field.U[rows][ok], rtol=1e-9, atol=1e-9):
        raise RuntimeError(f"{what}: reference potential differs from PotentialField.U")


def _ours(m, spec, start, goal, cfg, repeats):
    result = plan(m, spec, start, goal, cfg)  # warm-up, and the plan we report on
    if not result.reached:
        raise RuntimeError(f"benchmark plan did not reach the goal: {result.status}")
    return result, median_time(lambda: plan(m, spec, start, goal, cfg), repeats)


def run(quick: bool = False) -> list[dict]:
    """Time field + plan against the reference on three scenes; see the module docstring."""
    n, res = (120, 1 / 6) if quick else (400, 0.05)
    repeats = 5 if quick else 15
    cfg = PlannerConfig()
    plain = PlannerConfig(escape=False)
    target = "<= 50 ms; ratio >= 100"
    rows: list[dict] = []
    where = f"{n}x{n} @ {res * 100:.0f} cm"
    for name, side in (("pillars-24", 2), ("pillars-96", 4)):
        m, spec, start, goal = _pillars(n, res, side)
        npts = int((m >= cfg.field.obstacle_threshold).sum())
        _, t_ours = _ours(m, spec, start, goal, plain, repeats)
        t0 = time.perf_counter()
        pmap = reference_potential(m, spec, goal, cfg.field)
        reference_descent(pmap, spec, start, goal)
        t_ref = time.perf_counter() - t0
        _check_same_u(pmap, PotentialField(m, spec, cfg.field, goal=goal), name)
        rows.append({
            "what": f"field + plan, {name}, {where}, {npts} obstacle pts",
            "value": t_ours * 1e3, "unit": "ms", "reference": t_ref * 1e3,
            "ratio": t_ref / t_ours, "target": target,
        })

    m, spec, (start, goal), (a_start, a_goal) = _office(n, res)
    npts = int((m >= cfg.field.obstacle_threshold).sum())
    _, t_ours = _ours(m, spec, start, goal, plain, repeats)
    field = PotentialField(m, spec, cfg.field, goal=goal)
    k = 2 if quick else 4
    sample = np.linspace(0, n - 1, k).round().astype(int).tolist()
    t0 = time.perf_counter()
    pmap = reference_potential(m, spec, goal, cfg.field, rows=sample)
    t_rows = time.perf_counter() - t0
    _check_same_u(pmap, field, "office")
    full = field.U_att + field.U_rep  # the reference's U: finite up to ρ = 0
    grid = full.tolist()
    t0 = time.perf_counter()
    reference_descent(grid, spec, start, goal)
    t_desc = time.perf_counter() - t0
    t_ref = t_rows * n / k + t_desc
    rows.append({
        "what": f"field + plan, office, {where}, {npts} obstacle pts"
                f" (reference U loop timed on {k}/{n} rows, scaled x{n / k:.0f})",
        "value": t_ours * 1e3, "unit": "ms", "reference": t_ref * 1e3,
        "ratio": t_ref / t_ours, "target": target,
    })

    esc, t_esc = _ours(m, spec, a_start, a_goal, cfg, repeats)
    rows.append({
        "what": f"field + plan with escapes, office across walls ({esc.escapes} escapes)",
        "value": t_esc * 1e3, "unit": "ms", "reference": None, "ratio": None,
        "target": "<= 50 ms",
    })
    smooth = PlannerConfig(smooth=True)
    _, t_esc_s = _ours(m, spec, a_start, a_goal, smooth, repeats)
    rows.append({
        "what": "  same, PlannerConfig(smooth=True)",
        "value": t_esc_s * 1e3, "unit": "ms", "reference": None, "ratio": None,
        "target": "<= 50 ms",
    })
    t_field = median_time(lambda: PotentialField(m, spec, cfg.field, goal=goal).U, 5)
    rows.append({
        "what": "field build only (EDT, U), office", "value": t_field * 1e3, "unit": "ms",
        "reference": None, "ratio": None, "target": "",
    })
    return rows


if __name__ == "__main__":
    main(run)
