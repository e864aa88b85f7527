"""Study: map quality of every inverse model and fusion rule over scene families, visible cells.

One task = one scene (a family and a layout seed, or the office) surveyed once
with the default preset's survey; the survey's recording is then replayed
(``fusion.replay``, bit-identical to live mapping) with each pair of sonar
and SIFT inverse models (:data:`MODELS`), and each replay's maps are scored over the
cells a perfect sensor could have seen (``sonarsift.experiment.visible``) —
sonar maps over the sonar's, SIFT over the camera's, fused over the cells
**both** could see, so that fused and single-sensor maps are compared on the
same cells — under every fusion rule.

It prints, per model, the share of scenes on which each fused map beats sonar
alone and is no worse than the better single sensor (Brier and AUC), with an
exact sign test, and writes every score to ``--out`` (JSON).

Run: ``python -m sonarsift.benchmarks.study_maps --seeds 2 --workers 2 --out maps.json``
(layout seeds 0 … seeds−1 per family, the benchmark's scenes; the calibration
never saw them).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np

#: (sonar, SIFT) inverse models compared.
MODELS = (("paper", "paper"), ("calibrated", "paper"), ("calibrated", "calibrated"))
BAYES_RULES = ("t_o", "logodds")
DS_RULES = ("dempster",)


def study_task(task: dict) -> dict:
    """Survey one scene and score its maps under each model and rule (runs in a worker)."""
    from sonarsift import fusion
    from sonarsift.experiment.pool import init_worker
    from sonarsift.experiment.survey import (
        footprint_outline,
        get_preset,
        make_survey_world,
        run_survey,
    )
    from sonarsift.experiment.visible import visible_masks

    init_worker()
    pre = get_preset(task["preset"])
    t0 = time.perf_counter()
    scene = task["family"]
    world = make_survey_world(scene, seed=task["seed"], layout_seed=task["seed"], preset=pre)
    with world:
        if scene == "office":
            world.reset(start=tuple(float(v) for v in world.default_start))
        survey = run_survey(world, pre, progress=False)
        masks = visible_masks(survey, world)
        outline = footprint_outline(world)
    truth = np.asarray(survey.truth, bool)
    both = masks["sonar"] & masks["sift"]
    out: dict = {"task": task, "visible_cells": {k: int(v.sum()) for k, v in masks.items()},
                 "both_cells": int(both.sum()), "scores": {}}
    for sonar_name, sift_name in MODELS:
        sonar = fusion.SonarModel(no_echo=pre.no_echo, inverse=sonar_name)
        sift = fusion.SiftModel(inverse=sift_name)
        for bayes_rule in BAYES_RULES:
            for ds_rule in DS_RULES:
                cfg = fusion.FusionConfig(bayes=bayes_rule, ds=ds_rule, t_o=pre.t_o)
                mapper = fusion.replay(survey.recording, survey.spec, footprint=outline,
                                       sonar_model=sonar, sift_model=sift,
                                       stereo_config=survey.mapper.stereo_config, fusion=cfg)
                maps = mapper.maps()
                key = f"sonar {sonar_name}, sift {sift_name}/{bayes_rule}/{ds_rule}"
                entry = {}
                for method in ("bayes", "ds"):
                    for sensors in ("sonar", "sift", "fused"):
                        name = f"{method}_{sensors}"
                        per_set = {"own": masks[sensors], "both": both}
                        entry[name] = {
                            cells: {k: float(v) for k, v in fusion.map_metrics(
                                maps[name], truth, m, free_space=~truth).items()
                                if k in ("brier", "auc")}
                            for cells, m in per_set.items()}
                out["scores"][key] = entry
    out["wall_s"] = time.perf_counter() - t0
    return out


def _sign_p(wins: int, n: int) -> float:
    """Two-sided exact sign test p-value of ``wins`` out of ``n`` (ties dropped by the caller)."""
    if n == 0:
        return float("nan")
    k = min(wins, n - wins)
    p = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return min(1.0, 2 * p)


def summarize(results: list[dict]) -> list[str]:
    """Per model and rule: how often fused beats sonar alone and matches the better sensor."""
    lines = []
    keys = sorted({k for r in results for k in r["scores"]})
    for key in keys:
        for method in ("bayes", "ds"):
            rows = [r["scores"][key] for r in results if key in r["scores"]]
            s = np.array([[e[f"{method}_sonar"]["own"]["brier"], e[f"{method}_sonar"]["own"]["auc"]]
                          for e in rows])
            b = {x: np.array([[e[f"{method}_{x}"]["both"]["brier"],
                               e[f"{method}_{x}"]["both"]["auc"]] for e in rows])
                 for x in ("sonar", "sift", "fused")}
            n = len(rows)
            beats = int(np.sum((b["fused"][:, 0] < b["sonar"][:, 0])
                               & (b["fused"][:, 1] > b["sonar"][:, 1])))
            best_brier = np.minimum(b["sonar"][:, 0], b["sift"][:, 0])
            best_auc = np.maximum(b["sonar"][:, 1], b["sift"][:, 1])
            matches = int(np.sum((b["fused"][:, 0] <= best_brier) & (b["fused"][:, 1] >= best_auc)))
            lines.append(
                f"{key:44s} {method:5s} sonar alone (own visible cells): Brier "
                f"{np.mean(s[:, 0]):.3f} [{s[:, 0].min():.3f}-{s[:, 0].max():.3f}], AUC "
                f"{np.mean(s[:, 1]):.3f} [{s[:, 1].min():.3f}-{s[:, 1].max():.3f}] | fused "
                f"beats sonar (Brier and AUC, cells both see) on {beats}/{n} (sign test p "
                f"{_sign_p(beats, n):.3g}), no worse than the better sensor on {matches}/{n}")
    return lines


def main(argv=None) -> int:
    """Run the study; print the summary and write every score as JSON."""
    from sonarsift import sim
    from sonarsift.experiment.pool import run_local

    p = argparse.ArgumentParser(prog="python -m sonarsift.benchmarks.study_maps")
    p.add_argument("--seeds", type=int, default=2, help="scenes per family (layout seeds 0..)")
    p.add_argument("--families", default=",".join(sim.SCENE_FAMILIES),
                   help="families, comma-separated (the office is always included)")
    p.add_argument("--preset", default="fast")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="study_maps.json")
    a = p.parse_args(argv)
    tasks = [{"family": "office", "seed": 0, "preset": a.preset}]
    tasks += [{"family": f, "seed": k, "preset": a.preset}
              for f in a.families.split(",") for k in range(a.seeds)]
    results: list[dict] = []
    run_local(study_task, tasks, a.workers, results.append, True, desc="study_maps")
    results.sort(key=lambda r: (r["task"]["family"], r["task"]["seed"]))
    with open(a.out, "w") as fh:
        json.dump(results, fh)
    for line in summarize(results):
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
