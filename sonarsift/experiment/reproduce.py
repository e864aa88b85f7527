"""``sonarsift reproduce``: the paper's experiment (Figs. 5–9) on one scene.

Survey drive -> per-sensor Bayes and DS grids -> fused maps -> potential-field
paths on the maps the paper plans on, each driven in MuJoCo -> figures,
``metrics.json``, ``report.md``, nav2 exports and the saved maps in ``out``.
"""

from __future__ import annotations

import os
import time

import numpy as np

from .rules import score_fusion_rules
from .survey import PLAN_MAPS, get_preset, judge_radius, plan_radii, plan_radius

__all__ = ["reproduce"]


def _potential(grid, spec, goal, seed: int, robot_radius: float):
    """Return U and U_att of the field the planner builds on ``grid`` (for the 3-D plots)."""
    from .. import planner
    from .survey import plan_config

    cfg = plan_config(seed, robot_radius)
    field = planner.PotentialField(grid, spec, cfg.field, goal=goal)
    return np.asarray(field.U, dtype=np.float64), np.asarray(field.U_att, dtype=np.float64)


def paper_claims(mapper, maps: dict, scores: dict, truth: np.ndarray) -> tuple[dict, dict]:
    """Check the paper's claim (fused beats sonar-only on Brier) on two sets of cells.

    Returns ``(claims, brier_on_sonar_cells)``.
    """
    from .. import fusion

    brier = {k: v["brier"] for k, v in scores.items()}
    claims = {
        "Bayes fused beats Bayes sonar-only on Brier": brier["bayes_fused"] < brier["bayes_sonar"],
        "DS fused beats DS sonar-only on Brier": brier["ds_fused"] < brier["ds_sonar"],
    }
    # The per-variant scores use each variant's own observed cells; the claim
    # is also checked on the cells the sonar observed, the same cells for both.
    sonar_obs = np.asarray(mapper.observed("sonar"), dtype=bool)
    common = {}
    for method in ("bayes", "ds"):
        for sensors in ("sonar", "fused"):
            key = f"{method}_{sensors}"
            common[key] = float(fusion.map_metrics(maps[key], truth, sonar_obs)["brier"])
    claims["Bayes fused beats Bayes sonar-only on Brier over the sonar's cells"] = (
        common["bayes_fused"] < common["bayes_sonar"])
    claims["DS fused beats DS sonar-only on Brier over the sonar's cells"] = (
        common["ds_fused"] < common["ds_sonar"])
    return claims, common


#: The paper's pipeline: its inverse models and its fusion rules.
PAPER_PIPELINE = {"sonar_inverse": "paper", "sift_inverse": "paper", "low_band": False,
                  "bayes_fusion": "t_o",
                  "ds_fusion": "dempster"}


def paper_model_scores(survey, pre, masks: dict, footprint) -> dict | None:
    """Map the same survey with the paper's pipeline and score both protocols.

    None when the run already used it. The recording is replayed
    (``fusion.replay``: bit-identical to live mapping) with the paper's sonar
    and SIFT models and its fusion rules (T_o for Bayes, at the run's T_o, and
    Dempster's rule), so the paper's own figures and claims stay reported
    beside the run's.
    """
    from .. import fusion

    if all(getattr(pre, k) == v for k, v in PAPER_PIPELINE.items()):
        return None
    mapper = survey.mapper
    rules = fusion.FusionConfig(bayes=PAPER_PIPELINE["bayes_fusion"],
                                ds=PAPER_PIPELINE["ds_fusion"], t_o=pre.t_o)
    paper = fusion.replay(survey.recording, survey.spec, footprint=footprint,
                          sonar_model=fusion.SonarModel(no_echo=pre.no_echo, inverse="paper"),
                          sift_model=fusion.SiftModel(inverse="paper"),
                          stereo_config=mapper.stereo_config, fusion=rules)
    truth = np.asarray(survey.truth, dtype=bool)
    maps = paper.maps()
    scores = fusion.score_mapper(paper, truth, maps=maps)
    claims, common = paper_claims(paper, maps, scores, truth)
    return {"sonar_model": "paper", "sift_model": "paper",
            "bayes_fusion": rules.bayes, "ds_fusion": rules.ds, "maps": scores,
            "maps_visible": fusion.score_mapper(paper, truth, maps=maps, cells=masks),
            "claims": claims, "brier_on_sonar_cells": common}


def reproduce(
    out: str,
    *,
    scene: str = "office",
    start: tuple[float, float, float] | None = None,
    goal: tuple[float, float] | None = None,
    seed: int = 0,
    preset: str = "fast",
    progress: bool = True,
    no_echo: str | None = None,
    survey: str | None = None,
    bayes_fusion: str | None = None,
    ds_fusion: str | None = None,
    reliability: tuple[float, float] | None = None,
    sonar_model: str | None = None,
    sift_model: str | None = None,
    low_band: bool | None = None,
) -> dict:
    """Run the experiment and write every output into ``out``.

    Parameters
    ----------
    out : str
        Output folder (created; existing files of a previous run are replaced
        atomically, other files are left alone).
    scene : str
        ``"office"``, ``"random"`` or an MJCF path.
    start : (x, y, θ), optional
        Start pose of the survey and of every planned path (scene default, else
        the world's default pose).
    goal : (x, y), optional
        Goal of the planned paths (scene default, else a seeded far reachable cell).
    seed : int
        Seed of the sensor noise, the goal choice and the planner's escapes
        (and the layout of ``scene="random"``).
    preset : {"fast", "full", "tiny"}
        See :data:`benchmarks.survey.PRESETS`.
    no_echo : {"skip", "free"}, optional
        The sonar model's no-echo rule (``fusion.SonarModel.no_echo``); the
        preset's by default.
    survey : {"auto", "route", "explore"}, optional
        How the survey drives; the preset's by default (``auto``: the scene's
        own route where it ships one, else exploration).
    bayes_fusion, ds_fusion, reliability : optional
        The fusion rules of the maps (``Preset.bayes_fusion``,
        ``Preset.ds_fusion``, ``Preset.reliability``); the preset's (the
        paper's rules) by default. ``metrics.json["fusion_rules"]`` scores
        the fused maps of this survey under every rule besides.
    sonar_model : {"paper", "calibrated"}, optional
        The sonar inverse model (``Preset.sonar_inverse``); the preset's by default.
    sift_model : {"paper", "calibrated"}, optional
        The SIFT landmark inverse model (``Preset.sift_inverse``); the
        preset's by default.
    low_band : bool, optional
        Map the landmarks under the sonar ring apart (``Preset.low_band``);
        the preset's by default.

    Returns
    -------
    dict
        The contents of ``metrics.json``.
    """
    from .. import fusion
    from . import figures
    from .report import check_writable, reproduce_report, write_json, write_text
    from .survey import (
        CLOSED_LOOP_MAPS,
        choose_goal,
        drive_closed_loop,
        explore_radii,
        footprint_outline,
        make_survey_world,
        plan_and_drive,
        run_survey,
        survey_metrics,
    )
    from .visible import score_visible, visible_masks

    pre = get_preset(preset, no_echo=no_echo, survey=survey, bayes_fusion=bayes_fusion,
                     ds_fusion=ds_fusion, reliability=reliability, sonar_model=sonar_model,
                     sift_model=sift_model, low_band=low_band)
    t0 = time.perf_counter()
    # Build the world first: an unknown scene or a bad start fails before anything is written.
    world = make_survey_world(scene, seed=seed, start=start, preset=pre)
    with world:
        if start is None and getattr(world, "default_start", None) is not None:
            start = tuple(float(v) for v in world.default_start)
            world.reset(start=start)
        check_writable(out)
        survey = run_survey(world, pre, progress=progress,
                            settings={"seed": int(seed), "scene_arg": scene})
        t_survey = time.perf_counter() - t0
        mapper, truth, spec = survey.mapper, survey.truth, survey.spec
        start_pose = survey.start
        if goal is None:
            goal = getattr(world, "default_goal", None)
        if goal is None:
            goal = choose_goal(truth, spec, start_pose[:2], np.random.default_rng(seed),
                               robot_radius=judge_radius(world))
        goal = (float(goal[0]), float(goal[1]))
        if not bool(spec.contains(goal[0], goal[1])):
            raise ValueError(f"goal {goal} lies outside the map {spec.extent}")
        maps = mapper.maps()
        map_scores = fusion.score_mapper(mapper, truth, maps=maps)
        masks = visible_masks(survey, world)
        visible = score_visible(survey, world, maps, masks)
        paper_side = paper_model_scores(survey, pre, masks, footprint_outline(world))
        rule_scores = score_fusion_rules(mapper, truth)
        paths = plan_and_drive(world, maps, PLAN_MAPS, spec, truth, start_pose, goal, pre,
                               seed=seed, observed=mapper.observed("fused"))
        closed = {CLOSED_LOOP_MAPS[m]: drive_closed_loop(world, mapper, m, start_pose, goal, pre,
                                                         seed=seed)
                  for m in CLOSED_LOOP_MAPS}
    t_total = time.perf_counter() - t0

    # --- figures ---------------------------------------------------------
    figs: dict[str, str] = {}
    captions: dict[str, str] = {}
    figures.plot_ground_truth(os.path.join(out, "ground_truth.png"), truth, spec,
                              route=survey.route, trajectory=survey.trajectory,
                              start=start_pose, goal=goal)
    figs["ground_truth"] = "ground_truth.png"
    captions["ground_truth"] = ("Ground truth (black = occupied) with the survey route "
                                "(dashed) and the track the robot drove (orange).")
    scans = survey.recording.scans
    picks = sorted({round(f * (len(scans) - 1)) for f in (0.15, 0.5, 0.85)}) if scans else []
    figures.plot_world_overview(os.path.join(out, "world_overview.png"), truth, spec,
                                route=survey.route, trajectory=survey.trajectory,
                                scans=[scans[i] for i in picks], frame=survey.sample_frame,
                                landmarks=survey.sample_landmarks, start=start_pose, goal=goal)
    figs["world_overview"] = "world_overview.png"
    captions["world_overview"] = (
        "The world and the sensors: ground truth (black = occupied), the survey route and "
        "driven track, the sonar ring's cones at three poses with their echoes (dots; faint "
        "dotted cones got no echo), and the left/right images of the stereo frame that gave "
        "the most SIFT landmarks (its field of view and landmarks in cyan on the map).")
    layers = {"ds_m_o": maps["ds_m_o"], "ds_m_e": maps["ds_m_e"], "ds_m_oe": maps["ds_m_oe"],
              "bayes_fused": maps["bayes_fused"], "ds_fused": maps["ds_fused"]}
    from .survey import map_for_planning

    for name in PLAN_MAPS:
        _, fname, _ = figures.FIGURES[name]
        p = paths[name]
        U, U_att = _potential(map_for_planning(name, maps), spec, goal, seed,
                              p["plan_radius_m"])
        figures.plot_map_figure(os.path.join(out, fname), name, layers[name], spec,
                                truth=truth, plan_path=p["path"], trajectory=p["trajectory"],
                                start=start_pose, goal=goal, potential=U, potential_att=U_att,
                                status=p["status"], collision=p["collision"])
        figs[name] = fname
        captions[name] = figures.CAPTIONS[name]
    figures.plot_maps_overview(
        os.path.join(out, "maps_overview.png"), maps, spec,
        keys=["bayes_sonar", "bayes_sift", "bayes_fused", "ds_sonar", "ds_sift", "ds_fused",
              "ds_m_o", "ds_m_e", "ds_m_oe"],
        title="Per-sensor and fused maps")
    figs["maps_overview"] = "maps_overview.png"
    captions["maps_overview"] = ("Per-sensor grids (sonar, SIFT) and fused maps for both "
                                 "methods; grey scale, white = occupied / high mass.")

    # --- maps out --------------------------------------------------------
    nav2_dir = os.path.join(out, "nav2")
    os.makedirs(nav2_dir, exist_ok=True)
    fusion.export_nav2(maps["bayes_fused"], spec, os.path.join(nav2_dir, "bayes_fused"))
    fusion.export_nav2(maps["ds_fused"], spec, os.path.join(nav2_dir, "ds_fused"))
    fusion.export_nav2(truth.astype(np.float32), spec, os.path.join(nav2_dir, "ground_truth"))
    fusion.save_maps(os.path.join(out, "maps.npz"), spec=spec,
                     layers={**{k: np.asarray(v) for k, v in maps.items()},
                             "ground_truth": truth.astype(np.float32)},
                     settings=survey.settings)

    # --- metrics + report ------------------------------------------------
    claims, common = paper_claims(mapper, maps, map_scores, truth)
    metrics = {
        "version": 1,
        "run": {
            "scene": scene, "scene_name": getattr(world, "scene_name", scene), "seed": int(seed),
            "preset": pre.name, "resolution": spec.resolution, "start": list(start_pose),
            "goal": list(goal), "plan_robot_radius": plan_radius(world, pre),
            "plan_robot_radii": list(plan_radii(world, pre)),
            "no_echo": pre.no_echo, "sonar_model": pre.sonar_inverse,
            "sift_model": pre.sift_inverse,
            "fusion": mapper.fusion.to_dict(),
            "truth_robot_radius": judge_radius(world),
            "n_scans": survey.n_scans,
            "n_frames": survey.n_frames,
            "survey_reached_end": survey.reached, "survey_collision": survey.collided,
            "survey_time_s": float(survey.trajectory[-1, 0]),
            "wall_survey_s": t_survey, "wall_total_s": t_total,
        },
        "survey": survey_metrics(survey, explore_radii(world)[1]),
        "maps": map_scores,
        "maps_visible": visible["maps"],
        "visible_anchors": visible["anchors"],
        "visible_cells": visible["visible_cells"],
        "paths": {k: {kk: vv for kk, vv in v.items() if kk not in ("path", "trajectory")}
                  for k, v in paths.items()},
        "closed_loop": {k: {kk: vv for kk, vv in v.items() if kk != "trajectory"}
                        for k, v in closed.items()},
        "claims": claims,
        "brier_on_sonar_cells": common,
        "paper_model": paper_side,
        "fusion_rules": rule_scores,
    }
    write_json(os.path.join(out, "metrics.json"), metrics)
    write_text(os.path.join(out, "report.md"), reproduce_report(metrics, figs, captions))
    return metrics
