"""Speed of the potential-field planner: field + plan across a 400×400 map at 5 cm.

The reference is written in the style of PythonRobotics'
``potential_field_planning.py`` (the common teaching code): the potential of
every cell is evaluated in Python loops, each cell looping over the obstacle
points for its nearest one, then the robot descends cell by cell over the
8-neighbourhood. It computes the same U (eqs. 13–15, same ρ convention and
inflation), which is checked against ours before timing is reported. The
obstacles are six 4×4-cell pillars (96 obstacle points), so the reference can
run for real on the full map: its cost grows with the number of obstacle
points (a fused office map has thousands), ours does not.

Run: ``python -m benchmarks.bench_planner [--quick]``.
"""

from __future__ import annotations

import math
import statistics
import sys
import time

import numpy as np

from fusion import GridSpec
from planner import FieldConfig, PlannerConfig, PotentialField, plan

# Pillars of _SIDE × _SIDE cells (20 cm at 5 cm): 6 × 16 = 96 obstacle points.
_SIDE = 4
_PILLARS = ((0.2, 0.3), (0.45, 0.55), (0.7, 0.6), (0.35, 0.75), (0.6, 0.3), (0.8, 0.85))


def _scene(n: int, res: float):
    spec = GridSpec((0.0, 0.0), res, (n, n))
    m = np.zeros(spec.shape)
    for fr, fc in _PILLARS:
        r, c = int(fr * n), int(fc * n)
        m[r : r + _SIDE, c : c + _SIDE] = 1.0
    size = n * res
    return m, spec, (0.05 * size, 0.05 * size), (0.95 * size, 0.93 * size)


def reference_plan(m, spec, start, goal, cfg: FieldConfig, max_steps: int = 100_000):
    """PythonRobotics-style planner: per-cell Python loops over obstacle points."""
    res = spec.resolution
    ox0, oy0 = spec.origin
    obs_r, obs_c = np.nonzero(m >= cfg.obstacle_threshold)
    ox = [ox0 + (c + 0.5) * res for c in obs_c]
    oy = [oy0 + (r + 0.5) * res for r in obs_r]
    h, w = spec.shape
    pmap = [[0.0] * w for _ in range(h)]
    for ir in range(h):
        y = oy0 + (ir + 0.5) * res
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
            pmap[ir][ic] = ug + uo
    motion = [(1, 0), (0, 1), (-1, 0), (0, -1), (-1, -1), (-1, 1), (1, -1), (1, 1)]
    ir = int((start[1] - oy0) / res)
    ic = int((start[0] - ox0) / res)
    gr = int((goal[1] - oy0) / res)
    gc = int((goal[0] - ox0) / res)
    path = [(ic, ir)]
    for _ in range(max_steps):
        if (ir, ic) == (gr, gc):
            break
        best, br, bc = float("inf"), -1, -1
        for dr, dc in motion:
            r, c = ir + dr, ic + dc
            if 0 <= r < h and 0 <= c < w and pmap[r][c] < best:
                best, br, bc = pmap[r][c], r, c
        ir, ic = br, bc
        path.append((ic, ir))
    return np.array(pmap), path


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def run(quick: bool = False) -> list[dict]:
    """Time field + plan against the reference; see the module docstring."""
    n, res = (120, 1 / 6) if quick else (400, 0.05)
    m, spec, start, goal = _scene(n, res)
    cfg = PlannerConfig()

    def ours():
        return plan(m, spec, start, goal, cfg)

    result = ours()  # warm-up, and the plan we report on
    if not result.reached:
        raise RuntimeError(f"benchmark plan did not reach the goal: {result.status}")
    t_ours = _median_time(ours, 5 if quick else 15)
    field = PotentialField(m, spec, cfg.field, goal=goal)
    t_field = _median_time(lambda: PotentialField(m, spec, cfg.field, goal=goal).U, 5)

    t0 = time.perf_counter()
    ref_u, ref_path = reference_plan(m, spec, start, goal, cfg.field)
    t_ref = time.perf_counter() - t0
    # Same job: the reference's potential equals ours on the free cells.
    ok = field.free
    if not np.allclose(ref_u[ok], field.U[ok], rtol=1e-9, atol=1e-9):
        raise RuntimeError("reference potential differs from PotentialField.U")
    label = f"{n}x{n} @ {res * 100:.0f} cm, {int(m.sum())} obstacle cells"
    return [
        {
            "what": f"field + plan, {label}",
            "value": t_ours * 1e3,
            "unit": "ms",
            "reference": t_ref * 1e3,
            "ratio": t_ref / t_ours,
            "target": "<= 50 ms; ratio >= 100",
        },
        {
            "what": f"field build only (EDT, U), {label}",
            "value": t_field * 1e3,
            "unit": "ms",
            "reference": None,
            "ratio": None,
            "target": "",
        },
        {
            "what": f"plan path length ({len(result.path)} points, {result.escapes} escapes)",
            "value": float(np.hypot(*np.diff(result.path, axis=0).T).sum()),
            "unit": "m",
            "reference": float(len(ref_path)),
            "ratio": None,
            "target": "reference column: its path's cell count",
        },
    ]


def _table(rows: list[dict]) -> str:
    head = f"{'what':58s} {'value':>10s} {'unit':4s} {'reference':>11s} {'ratio':>8s}  target"
    lines = [head, "-" * len(head)]
    for r in rows:
        ref = "" if r["reference"] is None else f"{r['reference']:.1f}"
        ratio = "" if r["ratio"] is None else f"{r['ratio']:.0f}x"
        val = f"{r['value']:10.2f}"
        lines.append(f"{r['what']:58s} {val} {r['unit']:4s} {ref:>11s} {ratio:>8s}  {r['target']}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(_table(run(quick="--quick" in sys.argv[1:])))
