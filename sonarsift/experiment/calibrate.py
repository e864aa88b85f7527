"""``sonarsift calibrate``: measure the sonar inverse model on surveys of generated scenes.

One task = one generated scene (a family of ``sim.SCENE_FAMILIES`` and a
layout seed) surveyed once with the preset's survey (exploration on scenes
without a route). It runs in two stages:

1. **Frequencies.** Every scan of every survey is binned against its
   scene's ground truth (:func:`fusion.calibration.accumulate_sonar`); the
   per-bin counts of all surveys add up to one table of P(occupied | range,
   bearing, offset).
2. **Reliability of one reading.** The surveys' scans are replayed into a
   Bayes and a Dempster-Shafer grid with the table's evidence scaled by each
   α of :data:`DISCOUNTS`, and the α whose maps have the lowest Brier score
   over the cells a perfect sonar could have seen (mean over surveys and
   both methods) is kept (:attr:`~fusion.calibration.SonarCalibration.discount`).

The table is written as JSON; the one that ships with the package
(``fusion/data/sonar_calibration.json``) is this command's output with its
defaults. The calibration scenes never overlap the benchmark's: ``bench``
draws layout seeds ``0 … scenes−1``, calibration from :data:`CALIBRATION_SEED0`
up.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence

import numpy as np

__all__ = ["CALIBRATION_SEED0", "DISCOUNTS", "calibrate", "calibration_task", "discount_task"]

#: First layout seed of the calibration scenes, far above any benchmark's scene count.
CALIBRATION_SEED0 = 100_000
#: The reliabilities α tried in stage 2 (log-spaced: the fit is on a log scale).
DISCOUNTS = (1.0, 0.3, 0.1, 0.05, 0.03, 0.02, 0.01)


def _scan_arrays(scans) -> dict:
    return {"ranges": np.stack([s.ranges for s in scans]).tolist(),
            "poses": np.stack([s.poses for s in scans]).tolist(),
            "no_echo": np.stack([s.no_echo for s in scans]).tolist(),
            "geometry": [scans[0].aperture, scans[0].min_range, scans[0].max_range]}


def _scans_from(d: dict) -> list:
    from ..fusion import SonarScan

    a, mu, rmax = d["geometry"]
    return [SonarScan(ranges=r, poses=p, aperture=a, min_range=mu, max_range=rmax, no_echo=n)
            for r, p, n in zip(d["ranges"], d["poses"], d["no_echo"], strict=True)]


def calibration_task(task: dict) -> dict:
    """Survey one scene; return its per-bin counts, its scans and its truth (runs in a worker)."""
    from ..fusion import visibility
    from ..fusion.calibration import SonarBins, accumulate_sonar
    from .pool import init_worker
    from .survey import get_preset, make_survey_world, run_survey

    init_worker()
    pre = get_preset(task["preset"])
    t0 = time.perf_counter()
    world = make_survey_world(task["family"], seed=int(task["seed"]),
                              layout_seed=int(task["seed"]), preset=pre)
    with world:
        survey = run_survey(world, pre, progress=False)
    scans = survey.recording.scans
    bins = SonarBins()
    counts, occupied = accumulate_sonar(scans, survey.truth, survey.spec, bins)
    visible = visibility.sonar_visible(survey.truth, survey.spec, scans)
    spec = survey.spec
    return {"task": task, "counts": counts.tolist(), "occupied": occupied.tolist(),
            "scans": _scan_arrays(scans), "truth": np.asarray(survey.truth, bool).tolist(),
            "visible": visible.tolist(),
            "spec": {"origin": list(spec.origin), "resolution": spec.resolution,
                     "shape": list(spec.shape)},
            "n_scans": len(scans), "wall_s": time.perf_counter() - t0}


def discount_task(task: dict) -> dict:
    """Brier of one survey's Bayes and DS sonar maps for each α (runs in a worker)."""
    from .. import fusion
    from ..fusion.calibration import SonarCalibration
    from .pool import init_worker

    init_worker()
    spec = fusion.GridSpec(origin=tuple(task["spec"]["origin"]),
                           resolution=task["spec"]["resolution"],
                           shape=tuple(task["spec"]["shape"]))
    truth = np.asarray(task["truth"], bool)
    visible = np.asarray(task["visible"], bool)
    scans = _scans_from(task["scans"])
    table = SonarCalibration.from_dict(task["table"])
    out = {}
    for alpha in task["alphas"]:
        import dataclasses

        model = fusion.SonarModel(inverse="calibrated",
                                  calibration=dataclasses.replace(table, discount=alpha))
        bayes, ds = fusion.BayesGrid(spec), fusion.DSGrid(spec)
        for scan in scans:
            fusion.sonar.apply_scan(scan, model, spec, bayes=bayes, ds=ds)
        out[str(alpha)] = [
            float(fusion.map_metrics(p, truth, visible, free_space=~truth)["brier"])
            for p in (bayes.prob(), ds.pignistic())]
    return {"task": task["name"], "brier": out}


def calibrate(out: str, *, families: Sequence[str] | None = None, seeds: int = 3,
              preset: str = "fast", workers: int | None = None, progress: bool = True,
              strength: float = 20.0) -> dict:
    """Survey ``seeds`` scenes of each family, fit the sonar table, write it to ``out``.

    Parameters
    ----------
    out : str
        The JSON file to write.
    families : sequence of str, optional
        Scene families (default: every one of ``sim.SCENE_FAMILIES``).
    seeds : int
        Scenes per family; layout seeds ``CALIBRATION_SEED0 …``.
    preset : str
        Survey preset (resolution, noise, stereo rate).
    workers : int, optional
        Parallel worker processes (default: the CPU count).
    strength : float
        Pseudo-samples of the shrinkage prior (:class:`SonarCalibration`).

    Returns
    -------
    dict
        ``path``, ``tasks``, ``samples``, ``prior``, ``discount``, ``brier``
        (mean Brier per α tried) and ``wall_s``.
    """
    from .. import sim
    from ..fusion.calibration import SonarBins, SonarCalibration
    from .pool import run_local
    from .report import check_writable
    from .survey import get_preset

    get_preset(preset)
    fams = list(sim.SCENE_FAMILIES if families is None else families)
    for f in fams:
        if f not in sim.SCENE_FAMILIES:
            raise ValueError(f"family must be one of {', '.join(sim.SCENE_FAMILIES)}, got {f!r}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"seeds must be a whole number >= 1, got {seeds!r}")
    out = os.fspath(out)
    if os.path.isdir(out):
        raise ValueError(f"calibration path {out!r} is a folder; give a file name such as "
                         "sonar.json")
    check_writable(os.path.dirname(os.path.abspath(out)))
    workers = workers or os.cpu_count() or 1
    tasks = [{"family": f, "seed": CALIBRATION_SEED0 + k, "preset": preset}
             for f in fams for k in range(seeds)]
    bins = SonarBins()
    counts = np.zeros(bins.shape)
    occupied = np.zeros(bins.shape)
    surveys: list[dict] = []
    t0 = time.perf_counter()

    def on_survey(result: dict) -> None:
        counts[...] += np.asarray(result["counts"])
        occupied[...] += np.asarray(result["occupied"])
        surveys.append(result)

    run_local(calibration_task, tasks, workers, on_survey, progress, desc="calibrate: surveys")
    surveys.sort(key=lambda r: (r["task"]["family"], r["task"]["seed"]))
    geometry = surveys[0]["scans"]["geometry"]
    res = surveys[0]["spec"]["resolution"]
    provenance = {"command": "sonarsift calibrate", "preset": preset, "families": fams,
                  "layout_seeds": [CALIBRATION_SEED0, CALIBRATION_SEED0 + seeds - 1],
                  "n_scans": sum(r["n_scans"] for r in surveys)}
    table = SonarCalibration(bins=bins, counts=counts, occupied=occupied, aperture=geometry[0],
                             min_range=geometry[1], max_range=geometry[2], resolution=res,
                             strength=strength, provenance=provenance)
    fits: dict[str, list] = {}

    def on_fit(result: dict) -> None:
        for alpha, b in result["brier"].items():
            fits.setdefault(alpha, []).extend(b)

    fit_tasks = [{"name": f"{r['task']['family']}:{r['task']['seed']}", "spec": r["spec"],
                  "truth": r["truth"], "visible": r["visible"], "scans": r["scans"],
                  "table": table.to_dict(), "alphas": list(DISCOUNTS)} for r in surveys]
    run_local(discount_task, fit_tasks, workers, on_fit, progress, desc="calibrate: reliability")
    brier = {a: float(np.mean(v)) for a, v in fits.items()}
    best = min(brier, key=lambda a: (brier[a], -float(a)))
    provenance["discount_fit"] = {"criterion": "mean Brier over visible cells, Bayes and DS "
                                               "sonar maps", "brier": brier}
    import dataclasses

    table = dataclasses.replace(table, discount=float(best), provenance=provenance)
    table.save(out)
    summary = {"path": out, "tasks": len(tasks), "samples": int(counts.sum()),
               "prior": table.prior, "n_scans": provenance["n_scans"],
               "discount": table.discount, "brier": brier,
               "wall_s": time.perf_counter() - t0}
    return json.loads(json.dumps(summary, default=lambda v: None if not math.isfinite(v) else v))
