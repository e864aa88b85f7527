"""How SIFT's keypoint cap trades map quality for time (behind ``StereoConfig.n_features``).

Drives the fast preset's survey (320×240 stereo every 0.8 s, noise on) in the
built-in office and in generated offices, keeping every stereo frame; then
replays the *same* scans and frames into a fresh ``fusion.Mapper`` once per
cap (``cv2.SIFT_create(nfeatures=...)``: the strongest keypoints by DoG
response are kept, the rest are never described) and scores the SIFT-only
and the fused maps against the ground truth over their observed cells.

Each row: the cap, the median wall time of ``fusion.detect_landmarks`` per
frame, landmarks per frame, and for the SIFT map and both fused maps the
Brier score, AUC, occupied IoU and coverage (share of the free space seen).
The time is measured in this run on this machine; everything else depends
only on the frames, so it is the same on any machine.

Run ``python -m sonarsift.benchmarks.study_sift_features`` (minutes, with the default
office plus 3 generated offices; ``--scenes 0`` for the office only).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

CAPS = (200, 300, 400, 500, 800, 0)


def _record(scene: str, layout_seed: int | None):
    from ..experiment.survey import PRESETS, make_survey_world, run_survey

    pre = PRESETS["fast"]
    world = make_survey_world(scene, seed=0, layout_seed=layout_seed, preset=pre)
    try:
        res = run_survey(world, pre, keep_frames=True, progress=False)
        return res, world.config, pre
    finally:
        world.close()


def run(n_generated: int = 3, caps=CAPS) -> list[dict]:
    """One row per (scene, cap); see the module docstring."""
    from .. import fusion

    rows = []
    scenes = [("office", None)] + [("random", k) for k in range(n_generated)]
    for scene, layout in scenes:
        res, _, pre = _record(scene, layout)
        rec = res.recording
        name = scene if layout is None else f"random/{layout}"
        for cap in caps:
            mapper = fusion.Mapper(res.spec, sonar_model=fusion.SonarModel(no_echo=pre.no_echo),
                                   stereo_config=fusion.StereoConfig(n_features=cap))
            for scan in rec.scans:
                mapper.add_scan(scan)
            times, n_lm = [], 0
            for frame in rec.frames:
                t0 = time.perf_counter()
                lm = fusion.landmarks_from_frame(frame, mapper.stereo_config)
                times.append(time.perf_counter() - t0)
                mapper.add_landmarks(lm)
                n_lm += len(lm)
            maps = mapper.maps()
            row = dict(scene=name, cap=cap, ms=1e3 * float(np.median(times)),
                       landmarks=n_lm / max(len(rec.frames), 1))
            for key, sensors in (("bayes_sift", "sift"), ("bayes_fused", "fused"),
                                 ("ds_fused", "fused")):
                m = fusion.map_metrics(maps[key], res.truth, mapper.observed(sensors))
                for metric in ("brier", "auc", "iou_occupied", "coverage"):
                    row[f"{key}.{metric}"] = float(m[metric])
            rows.append(row)
    return rows


def _print(rows: list[dict]) -> None:
    cols = [("bayes_sift", "SIFT"), ("bayes_fused", "Bayes fused"), ("ds_fused", "DS fused")]
    head = f"{'scene':<10} {'cap':>4} {'ms':>6} {'lm/fr':>6}"
    for _, label in cols:
        head += f" | {label + ' Brier/AUC/IoU/cov':<30}"
    print(head)
    for r in rows:
        line = f"{r['scene']:<10} {r['cap'] or 'all':>4} {r['ms']:6.1f} {r['landmarks']:6.0f}"
        for key, _ in cols:
            line += (f" | {r[key + '.brier']:.3f} {r[key + '.auc']:.3f} "
                     f"{r[key + '.iou_occupied']:.3f} {r[key + '.coverage']:.3f}     ")
        print(line)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=3, help="generated offices besides the office")
    _print(run(ap.parse_args().scenes))
