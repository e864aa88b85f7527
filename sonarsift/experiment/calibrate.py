"""``sonarsift calibrate``: measure the sonar and SIFT inverse models on generated scenes.

One task = one generated scene (a family of ``sim.SCENE_FAMILIES`` and a
layout seed) surveyed once with the preset's survey (exploration on scenes
without a route). It runs in two stages, for both sensors from the same
surveys:

1. **Frequencies.** Every scan of every survey is binned against its
   scene's ground truth (:func:`fusion.calibration.accumulate_sonar`); the
   per-bin counts of all surveys add up to one table of P(occupied | range,
   bearing, offset). Likewise every stereo frame's landmarks
   (:func:`fusion.stereo_calibration.accumulate_sift`): one table of
   P(occupied | range, Mahalanobis distance, support) for the cells of the
   landmarks' footprints and one of P(occupied | range, distance before the
   landmark) for the cells on their lines of sight.
2. **Reliability of one reading / one frame.** The surveys' scans are
   replayed into a Bayes and a Dempster-Shafer grid with the sonar table's
   evidence scaled by each α of :data:`DISCOUNTS`, and the α whose maps have
   the lowest Brier score over the cells a perfect sonar could have seen
   (mean over surveys and both methods) is kept
   (:attr:`~fusion.calibration.SonarCalibration.discount`). The landmarks
   are replayed the same way with the SIFT table's evidence scaled by each α
   of :data:`SIFT_DISCOUNTS`, each SIFT grid is fused with the sonar grid of
   the sonar's fitted α by the presets' rules (log-odds sum, Dempster), and
   the SIFT α whose fused maps have the lowest Brier score over the cells
   both a perfect sonar and a perfect camera could have seen
   (:func:`~sonarsift.experiment.visible.visible_masks`) is kept. The SIFT
   map is a map's second source, not a map on its own: a factor fitted on
   the SIFT-only map counts its correlated frames as independent when they
   meet the sonar's evidence, and the fused map comes out worse than the
   sonar alone.

The two tables are written as JSON; the ones that ship with the package
(``fusion/data/sonar_calibration.json``, ``fusion/data/sift_calibration.json``)
are this command's output with its defaults. The calibration scenes never
overlap the benchmark's: ``bench`` draws layout seeds ``0 … scenes−1``,
calibration from :data:`CALIBRATION_SEED0` up.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Sequence

import numpy as np

__all__ = ["CALIBRATION_SEED0", "DISCOUNTS", "SIFT_DISCOUNTS", "calibrate", "calibration_task",
           "discount_task"]

#: First layout seed of the calibration scenes, far above any benchmark's scene count.
CALIBRATION_SEED0 = 100_000
#: The reliabilities α tried in stage 2 (log-spaced: the fit is on a log scale).
DISCOUNTS = (1.0, 0.3, 0.1, 0.05, 0.03, 0.02, 0.01)
#: The reliabilities α of one stereo frame tried in stage 2 (log-spaced).
SIFT_DISCOUNTS = (1.0, 0.7, 0.5, 0.3, 0.2, 0.1, 0.05, 0.02)
#: Name of the SIFT table next to the sonar one when no path is given.
SIFT_TABLE_NAME = "sift_calibration.json"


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


def _landmark_arrays(frames) -> dict:
    """One survey's landmarks packed into a few arrays (cheap to send between processes)."""
    n = np.array([len(lm) for lm in frames], np.int64)
    return {"points": np.concatenate([lm.points for lm in frames]) if frames else
            np.zeros((0, 3)),
            "cov": np.concatenate([lm.cov for lm in frames]) if frames else np.zeros((0, 3, 3)),
            "camera": np.array([lm.camera for lm in frames]).reshape(-1, 3),
            "time": np.array([lm.time for lm in frames], np.float64), "n": n}


def _landmarks_from(d: dict) -> list:
    from ..fusion import Landmarks

    ends = np.cumsum(d["n"])
    starts = ends - d["n"]
    return [Landmarks(d["points"][a:b], d["cov"][a:b], d["camera"][k], float(d["time"][k]))
            for k, (a, b) in enumerate(zip(starts, ends, strict=True))]


def calibration_task(task: dict) -> dict:
    """Survey one scene; return its per-bin counts, its scans, landmarks and truth (in a worker)."""
    from .. import fusion
    from ..fusion.calibration import SonarBins, accumulate_sonar
    from ..fusion.stereo_calibration import SiftBins, accumulate_sift
    from .pool import init_worker
    from .survey import get_preset, make_survey_world, run_survey
    from .visible import visible_masks

    init_worker()
    pre = get_preset(task["preset"])
    t0 = time.perf_counter()
    world = make_survey_world(task["family"], seed=int(task["seed"]),
                              layout_seed=int(task["seed"]), preset=pre)
    with world:
        survey = run_survey(world, pre, progress=False)
        # The perfect sonar's cells (fusion.visibility.sonar_visible) and the
        # perfect camera's, which need the world's intrinsics.
        masks = visible_masks(survey, world)
    scans = survey.recording.scans
    bins = SonarBins()
    counts, occupied = accumulate_sonar(scans, survey.truth, survey.spec, bins)
    visible = masks["sonar"]
    spec = survey.spec
    frames = survey.recording.landmarks
    sift = accumulate_sift(frames, survey.truth, spec, SiftBins())
    stereo = survey.mapper.stereo_config or fusion.StereoConfig()
    return {"task": task, "counts": counts.tolist(), "occupied": occupied.tolist(),
            "scans": _scan_arrays(scans), "truth": np.asarray(survey.truth, bool).tolist(),
            "visible": visible.tolist(),
            "spec": {"origin": list(spec.origin), "resolution": spec.resolution,
                     "shape": list(spec.shape)},
            "n_scans": len(scans), "sift_totals": [a.tolist() for a in sift],
            "landmarks": _landmark_arrays(frames), "camera_visible": masks["sift"],
            "n_frames": len(frames), "n_landmarks": int(sum(len(lm) for lm in frames)),
            "stereo_config": dataclasses.asdict(stereo), "wall_s": time.perf_counter() - t0}


def _sift_grids(task: dict, spec) -> dict:
    """One survey's Bayes and DS SIFT grids for each α of ``task["sift_alphas"]``.

    Each frame is binned once (:func:`fusion.stereo_calibration.landmark_bins`)
    and looked up in every α's tables (:func:`~fusion.stereo_calibration.evidence_from_bins`):
    the evidence :func:`fusion.landmark_evidence` gives with
    ``SiftModel(inverse="calibrated")``, without binning each frame once per α.
    """
    from .. import fusion
    from ..fusion.stereo_calibration import SiftCalibration, evidence_from_bins, landmark_bins

    table = SiftCalibration.from_dict(task["sift_table"])
    m_max = float(task["m_max"])
    binned = [landmark_bins(lm, spec, table.bins) for lm in _landmarks_from(task["landmarks"])]
    out = {}
    for alpha in task["sift_alphas"]:
        flat = [np.ascontiguousarray(a, np.float32).reshape(-1) for a in
                dataclasses.replace(table, discount=alpha).evidence(m_max)]
        bayes, ds = fusion.BayesGrid(spec), fusion.DSGrid(spec)
        for b in binned:
            ev = evidence_from_bins(b, *flat)
            bayes.update_cells(ev)
            ds.update_cells(ev)
        out[str(alpha)] = (bayes, ds)
    return out


def _fused_briers(sonar: tuple, sift: tuple, truth, cells) -> list[float]:
    """Brier of the default fusion rules' maps (log-odds sum, Dempster) over ``cells``."""
    from .. import fusion

    (b_sonar, d_sonar), (b_sift, d_sift) = sonar, sift
    lo = fusion.logodds_fuse(b_sonar.log_odds, b_sift.log_odds,
                             bounds=(b_sonar.lo_min, b_sonar.lo_max))
    bayes = 1.0 / (1.0 + np.exp(-lo))
    ds = fusion.pignistic(fusion.ds_combine(d_sonar.masses, d_sift.masses)[0])
    return [float(fusion.map_metrics(p, truth, cells, free_space=~truth)["brier"])
            for p in (bayes, ds)]


def discount_task(task: dict) -> dict:
    """Brier of one survey's Bayes and DS sonar (and SIFT) maps for each α (runs in a worker)."""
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
    sonar = {}
    out = {}
    for alpha in task["alphas"]:
        model = fusion.SonarModel(inverse="calibrated",
                                  calibration=dataclasses.replace(table, discount=alpha))
        bayes, ds = fusion.BayesGrid(spec), fusion.DSGrid(spec)
        for scan in scans:
            fusion.sonar.apply_scan(scan, model, spec, bayes=bayes, ds=ds)
        sonar[str(alpha)] = (bayes, ds)
        out[str(alpha)] = [
            float(fusion.map_metrics(p, truth, visible, free_space=~truth)["brier"])
            for p in (bayes.prob(), ds.pignistic())]
    result = {"task": task["name"], "brier": out}
    if "sift_table" in task:
        camera = np.asarray(task["camera_visible"], bool)
        sift = _sift_grids(task, spec)
        result["sift_brier"] = {
            a: [float(fusion.map_metrics(p, truth, camera, free_space=~truth)["brier"])
                for p in (b.prob(), d.pignistic())] for a, (b, d) in sift.items()}
        # The fused maps over the cells both sensors could have seen, for every
        # pair of factors: the SIFT factor is chosen on the maps it is fused into.
        both = visible & camera
        result["fused_brier"] = {
            sa: {fa: _fused_briers(sonar[sa], sift[fa], truth, both) for fa in sift}
            for sa in sonar}
    return result


def calibrate(out: str, *, families: Sequence[str] | None = None, seeds: int = 3,
              preset: str = "fast", workers: int | None = None, progress: bool = True,
              strength: float = 20.0, out_sift: str | None = None) -> dict:
    """Survey ``seeds`` scenes of each family, fit the sonar and SIFT tables, write them.

    Parameters
    ----------
    out : str
        The sonar table's JSON file to write.
    out_sift : str, optional
        The SIFT table's JSON file to write; default :data:`SIFT_TABLE_NAME`
        in the folder of ``out``. Must differ from ``out``.
    families : sequence of str, optional
        Scene families (default: every one of ``sim.SCENE_FAMILIES``).
    seeds : int
        Scenes per family; layout seeds ``CALIBRATION_SEED0 …``.
    preset : str
        Survey preset (resolution, noise, stereo rate).
    workers : int, optional
        Parallel worker processes (default: the CPU count).
    strength : float
        Pseudo-samples of the shrinkage prior of both tables
        (:class:`SonarCalibration`, :class:`SiftCalibration`).

    Returns
    -------
    dict
        ``path``, ``tasks``, ``samples``, ``prior``, ``discount``, ``brier``
        (mean Brier per α tried) and ``wall_s`` of the sonar table; ``sift``:
        ``path``, ``samples``, ``prior``, ``discount``, ``brier``,
        ``n_frames`` and ``n_landmarks`` of the SIFT table.
    """
    from .. import sim
    from ..fusion.calibration import SonarBins, SonarCalibration
    from ..fusion.stereo_calibration import SiftBins, SiftCalibration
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
    out_sift = (os.path.join(os.path.dirname(out), SIFT_TABLE_NAME) if out_sift is None
                else os.fspath(out_sift))
    if os.path.isdir(out_sift):
        raise ValueError(f"SIFT calibration path {out_sift!r} is a folder; give a file name "
                         "such as sift.json")
    if os.path.abspath(out_sift) == os.path.abspath(out):
        raise ValueError(f"the sonar and the SIFT table would both be written to {out!r}; "
                         "give --out-sift another file")
    check_writable(os.path.dirname(os.path.abspath(out_sift)))
    workers = workers or os.cpu_count() or 1
    tasks = [{"family": f, "seed": CALIBRATION_SEED0 + k, "preset": preset}
             for f in fams for k in range(seeds)]
    bins = SonarBins()
    counts = np.zeros(bins.shape)
    occupied = np.zeros(bins.shape)
    sift_bins = SiftBins()
    sift_totals = [np.zeros(sh) for sh in (sift_bins.hit_shape, sift_bins.hit_shape,
                                           sift_bins.ray_shape, sift_bins.ray_shape)]
    surveys: list[dict] = []
    t0 = time.perf_counter()

    def on_survey(result: dict) -> None:
        counts[...] += np.asarray(result["counts"])
        occupied[...] += np.asarray(result["occupied"])
        for total, part in zip(sift_totals, result["sift_totals"], strict=True):
            total += np.asarray(part)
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
    stereo = surveys[0]["stereo_config"]
    sift_provenance = {"command": "sonarsift calibrate", "preset": preset, "families": fams,
                       "layout_seeds": [CALIBRATION_SEED0, CALIBRATION_SEED0 + seeds - 1],
                       "n_frames": sum(r["n_frames"] for r in surveys),
                       "n_landmarks": sum(r["n_landmarks"] for r in surveys),
                       "stereo_config": stereo}
    sift_table = SiftCalibration(sift_bins, *sift_totals, resolution=res, strength=strength,
                                 provenance=sift_provenance)
    fits: dict[str, list] = {}
    sift_fits: dict[str, list] = {}
    fused_fits: dict[str, dict[str, list]] = {}

    def on_fit(result: dict) -> None:
        for alpha, b in result["brier"].items():
            fits.setdefault(alpha, []).extend(b)
        for alpha, b in result["sift_brier"].items():
            sift_fits.setdefault(alpha, []).extend(b)
        for sa, row in result["fused_brier"].items():
            for fa, b in row.items():
                fused_fits.setdefault(sa, {}).setdefault(fa, []).extend(b)

    fit_tasks = [{"name": f"{r['task']['family']}:{r['task']['seed']}", "spec": r["spec"],
                  "truth": r["truth"], "visible": r["visible"], "scans": r["scans"],
                  "table": table.to_dict(), "alphas": list(DISCOUNTS),
                  "sift_table": sift_table.to_dict(), "sift_alphas": list(SIFT_DISCOUNTS),
                  "landmarks": r["landmarks"], "camera_visible": r["camera_visible"],
                  "m_max": r["stereo_config"]["m_max"]} for r in surveys]
    run_local(discount_task, fit_tasks, workers, on_fit, progress, desc="calibrate: reliability")
    brier = {a: float(np.mean(v)) for a, v in fits.items()}
    best = min(brier, key=lambda a: (brier[a], -float(a)))
    provenance["discount_fit"] = {"criterion": "mean Brier over visible cells, Bayes and DS "
                                               "sonar maps", "brier": brier}
    sift_brier = {a: float(np.mean(v)) for a, v in sift_fits.items()}
    fused_brier = {a: float(np.mean(v)) for a, v in fused_fits[best].items()}
    sift_best = min(fused_brier, key=lambda a: (fused_brier[a], -float(a)))
    sift_provenance["discount_fit"] = {
        "criterion": "mean Brier over the cells both a perfect sonar and a perfect camera "
                     "could have seen, Bayes (log-odds sum) and DS (Dempster) fused maps, "
                     f"with the sonar at its fitted factor {float(best)}",
        "brier": fused_brier, "sift_only_brier": sift_brier}

    table = dataclasses.replace(table, discount=float(best), provenance=provenance)
    table.save(out)
    sift_table = dataclasses.replace(sift_table, discount=float(sift_best),
                                     provenance=sift_provenance)
    sift_table.save(out_sift)
    summary = {"path": out, "tasks": len(tasks), "samples": int(counts.sum()),
               "prior": table.prior, "n_scans": provenance["n_scans"],
               "discount": table.discount, "brier": brier,
               "sift": {"path": out_sift,
                        "samples": int(sift_totals[0].sum() + sift_totals[2].sum()),
                        "prior": sift_table.prior, "discount": sift_table.discount,
                        "brier": fused_brier, "sift_only_brier": sift_brier,
                        "n_frames": sift_provenance["n_frames"],
                        "n_landmarks": sift_provenance["n_landmarks"]},
               "wall_s": time.perf_counter() - t0}
    return json.loads(json.dumps(summary, default=lambda v: None if not math.isfinite(v) else v))
