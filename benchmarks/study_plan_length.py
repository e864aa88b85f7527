"""How long the planner's paths are against A*, on ground-truth maps, and what escapes cost.

For every scene (the office and generated scenes) and several seeded
start/goal pairs drawn in the reachable free space of the ground truth, runs
``planner.plan`` in three settings: the paper's pure descent
(``escape=False``), descent with escapes (``escape=True``), and escapes plus
line-of-sight smoothing (``smooth=True``). Prints, for each, the reach rate,
the median and 90th percentile of path length / A* length on the same
inflation, the smallest clearance on the ground truth, and how many plans
needed escapes.

Run ``python -m sonarsift.benchmarks.study_plan_length`` (``--scenes office
random:0 corridor:1 maze:0 ...``: a scene, or a family and its layout seed;
``--pairs 10``, ``--radius 0.25``).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np


def _scenes(names):
    from .. import sim

    for name in names:
        scene, _, seed = name.partition(":")
        with sim.make_world(scene, seed=int(seed or 0)) as world:
            truth, spec = world.ground_truth(resolution=0.05)
        yield name, np.asarray(truth, bool), spec


def run(scenes=("office", "random:0", "random:1", "random:2", "random:3"), pairs: int = 10,
        radius: float = 0.25, seed: int = 0) -> list[dict]:
    """One row per planner setting; see the module docstring."""
    from .. import planner

    base = planner.PlannerConfig(field=planner.FieldConfig(robot_radius=radius))
    settings = {
        "descent (paper)": dataclasses.replace(base, escape=False, smooth=False),
        "escapes": dataclasses.replace(base, smooth=False),
        "escapes + smooth (default)": dataclasses.replace(base, smooth=True),
    }
    rng = np.random.default_rng(seed)
    results = {k: [] for k in settings}
    for _, truth, spec in _scenes(scenes):
        fld = planner.PotentialField(truth, spec, base.field)
        free = fld.free
        rows, cols = np.nonzero(free)
        for _ in range(pairs):
            i, j = rng.choice(rows.size, size=2, replace=False)
            s = spec.cell_to_world(rows[i], cols[i])
            g = spec.cell_to_world(rows[j], cols[j])
            ref = planner.astar_length(truth, spec, s, g, config=base.field)
            if not np.isfinite(ref) or ref < 1.0:
                continue
            for name, cfg in settings.items():
                res = planner.plan(truth, spec, s, g, cfg)
                length = planner.path_length(res.path) if res.reached else np.nan
                clr = float(planner.clearance(res.path, truth, spec).min())
                results[name].append((res.reached, length / ref, clr, res.escapes))
    rows_out = []
    for name, rs in results.items():
        a = np.array(rs, dtype=float).reshape(-1, 4)
        ok = a[:, 0] > 0
        ratio = a[ok, 1]
        rows_out.append(dict(
            setting=name, tasks=len(a), reached=int(ok.sum()),
            median_ratio=float(np.median(ratio)) if ratio.size else float("nan"),
            p90_ratio=float(np.quantile(ratio, 0.9)) if ratio.size else float("nan"),
            min_clearance=float(a[ok, 2].min()) if ok.any() else float("nan"),
            with_escapes=int((a[:, 3] > 0).sum()),
        ))
    return rows_out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+",
                    default=["office", "random:0", "random:1", "random:2", "random:3"])
    ap.add_argument("--pairs", type=int, default=10)
    ap.add_argument("--radius", type=float, default=0.25)
    a = ap.parse_args()
    print(f"{'setting':<26} {'reached':>9} {'median L/A*':>12} {'p90 L/A*':>9} "
          f"{'min clr':>8} {'escapes':>8}")
    for r in run(a.scenes, a.pairs, a.radius):
        print(f"{r['setting']:<26} {r['reached']:>4}/{r['tasks']:<4} {r['median_ratio']:>12.3f} "
              f"{r['p90_ratio']:>9.3f} {r['min_clearance']:>8.3f} {r['with_escapes']:>8}")
