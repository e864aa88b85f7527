"""How no-echo readings shape the sonar-only map: the study behind docs/benchmarks.md.

Drives the built-in office's survey route twice (world noise off, then on),
maps the sonar scans into a Bayes grid at 5 cm with the two no-echo rules of
``fusion.SonarModel`` ("free": clearing to R_max at reduced weight;
"skip", the default: ignore the reading) and scores each map against the
ground truth over its observed cells.

Run: ``python -m sonarsift.benchmarks.study_no_echo``.
"""

from __future__ import annotations

import numpy as np


def _survey(noise: bool, resolution: float):
    from .. import planner, sim

    cfg = sim.WorldConfig(
        range_sigma_rel=0.01 if noise else 0.0,
        dropout_prob=0.01 if noise else 0.0,
        specular_prob=0.02 if noise else 0.0,
    )
    with sim.make_world("office", seed=0, config=cfg) as world:
        truth, spec = world.ground_truth(resolution)
        follower = planner.PathFollower(world.survey_route())
        scans = []
        for _ in range(2000):
            world.step(*follower.command(world.pose()), 0.2)
            scans.append(world.sonar())
            if follower.reached:
                break
    return truth, spec, scans


def run(resolution: float = 0.05) -> list[dict]:
    """Rows of (noise, rule, Brier, AUC, balanced accuracy, TPR, TNR, share of readings lost)."""
    from .. import fusion

    rows = []
    for noise in (False, True):
        truth, spec, scans = _survey(noise, resolution)
        lost = float(np.mean([s.no_echo.mean() for s in scans]))
        for rule in ("free", "skip"):
            model = fusion.SonarModel(no_echo=rule)
            grid = fusion.BayesGrid(spec)
            for scan in scans:
                grid.update_scan(scan, model)
            p, obs = grid.prob(), grid.observed
            m = fusion.map_metrics(p, truth, obs)
            rows.append(dict(
                noise=noise, no_echo=rule, lost=lost, brier=m["brier"], auc=m["auc"],
                balanced_accuracy=m["balanced_accuracy"],
                tpr=float((p[truth & obs] > 0.5).mean()),
                tnr=float((p[~truth & obs] < 0.5).mean()),
            ))
    return rows


if __name__ == "__main__":
    print(f"{'noise':>5} {'lost':>6} {'no_echo':>7} {'brier':>6} {'auc':>6} {'bal.acc':>7} "
          f"{'TPR':>5} {'TNR':>5}")
    for r in run():
        print(f"{r['noise']!s:>5} {r['lost']:6.3f} {r['no_echo']:>7} {r['brier']:6.3f} "
              f"{r['auc']:6.3f} {r['balanced_accuracy']:7.3f} {r['tpr']:5.2f} {r['tnr']:5.2f}")
