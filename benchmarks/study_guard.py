"""What the safety guard should read: the latest echoes only, or the map as well.

Runs the exploring survey (``sonarsift.experiment.run_survey``, fast preset,
the presets' models) on generated scenes of each family, layout seeds
0 … n−1, with one guard setting per variant:

* ``echoes``: ``GuardConfig()`` (the default: the echo arcs, remembered
  within ``memory`` of the chassis until a newer reading sees past them);
* ``latest``: ``GuardConfig(memory=None)``: the latest scan's echo arcs only;
* ``blind``: ``GuardConfig(map_zone=min_range + res/2)``: the map's occupied
  cells too, within the sonar ring's blind zone of the chassis;
* ``map1m``: ``GuardConfig(map_zone=1.0)``: the map's occupied cells within
  1 m as well.

Each row: variant, family, layout, coverage of the reachable free space,
collision, survey time, guard vetoes and blacklisted targets. The ground
truth only scores.

Run ``python -m sonarsift.benchmarks.study_guard`` (tens of minutes on 2 cores;
``--families maze rooms``, ``--layouts 1``, ``--variants echoes blind``).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor

VARIANTS = ("echoes", "latest", "blind", "map1m")
FAMILIES = ("corridor", "clutter", "maze", "rooms")


def _zone(variant: str, world, preset) -> float | None:
    if variant in ("echoes", "latest"):
        return None
    if variant == "blind":
        return float(world.config.sonar_min_range) + 0.5 * preset.resolution
    return 1.0


def _survey(job: tuple) -> dict:
    from .. import planner
    from ..experiment import pool
    from ..experiment.survey import (
        explore_radii,
        get_preset,
        make_survey_world,
        run_survey,
        survey_metrics,
    )

    pool.init_worker()
    variant, family, layout = job
    preset = get_preset("fast", survey="explore")
    world = make_survey_world(family, seed=0, layout_seed=layout, preset=preset)
    guard = planner.GuardConfig(map_zone=_zone(variant, world, preset),
                                **({"memory": None} if variant == "latest" else {}))
    survey = run_survey(world, preset, progress=False, guard_config=guard)
    m = survey_metrics(survey, explore_radii(world)[1])
    world.close()
    return dict(variant=variant, family=family, layout=layout, coverage=m["coverage"],
                collision=m["collision"], time_s=m["time_s"],
                vetoes=m.get("explore_guard", 0), blacklisted=m.get("explore_blacklisted", 0))


def run(variants=VARIANTS, families=FAMILIES, layouts: int = 2, workers: int = 2) -> list[dict]:
    """One row per (variant, family, layout); see the module docstring."""
    jobs = [(v, f, k) for v in variants for f in families for k in range(layouts)]
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver"),
                             max_tasks_per_child=1) as ex:
        return list(ex.map(_survey, jobs))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    ap.add_argument("--families", nargs="+", default=list(FAMILIES))
    ap.add_argument("--layouts", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    rows = run(a.variants, a.families, a.layouts, a.workers)
    print("| variant | family | layout | coverage | collision | time (s) | vetoes | blacklisted |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['variant']} | {r['family']} | {r['layout']} | {r['coverage']:.3f} | "
              f"{r['collision']} | {r['time_s']:.0f} | {r['vetoes']} | {r['blacklisted']} |")
    print()
    print("| variant | surveys | coverage ≥ 0.95 | collisions | vetoes (sum) |")
    print("|---|---|---|---|---|")
    for v in a.variants:
        rs = [r for r in rows if r["variant"] == v]
        print(f"| {v} | {len(rs)} | {sum(r['coverage'] >= 0.95 for r in rs)} | "
              f"{sum(r['collision'] for r in rs)} | {sum(r['vetoes'] for r in rs)} |")
