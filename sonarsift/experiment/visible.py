"""The "visible cells" scoring protocol, with its two anchors.

Beside the per-map protocol (each map over the cells its own sensors
observed), every map is scored over the cells a *perfect* sensor of the same
kind could have seen from the poses the survey actually drove
(:mod:`fusion.visibility`): the sonar maps over the perfect sonar's cells,
the SIFT maps over the perfect camera's, the fused maps over their union.
A map that never looked at a visible cell leaves it at ½ and pays for it, so
maps that observe little no longer score well by saying little.

Two anchors are scored over the same cells:

* ``uninformed``: the all-½ map (Brier 0.25, AUC 0.5): whether a map carries
  information at all;
* ``lidar``: an ideal 360-beam planar range sensor on the same trajectory,
  mapped the OctoMap way (:func:`fusion.visibility.lidar_reference`), with the
  sonar's maximum range: what a narrow-beam sensor makes of the same drive.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LIDAR_BEAMS", "score_visible", "visible_masks"]

#: Beams of the ideal lidar anchor over a full turn.
LIDAR_BEAMS = 360


def _camera_poses(survey) -> np.ndarray:
    """``(x, y, yaw)`` of the left camera at each stereo frame (yaw from the trajectory)."""
    lms = survey.recording.landmarks
    if not lms:
        return np.zeros((0, 3))
    traj = np.asarray(survey.trajectory, dtype=np.float64)
    t = np.array([lm.time for lm in lms])
    theta = np.unwrap(traj[:, 3])
    yaw = np.interp(t, traj[:, 0], theta)
    cam = np.array([lm.camera[:2] for lm in lms])
    return np.column_stack([cam, yaw])


def visible_masks(survey, world) -> dict[str, np.ndarray]:
    """Cells a perfect sonar, camera and both could have seen on this survey's drive.

    Returns
    -------
    dict
        ``{"sonar", "sift", "fused"}`` → ``(H, W)`` bool on the survey's grid.
    """
    from .. import fusion
    from ..fusion import visibility

    truth, spec = np.asarray(survey.truth, dtype=bool), survey.spec
    sonar = visibility.sonar_visible(truth, spec, survey.recording.scans)
    fx, _, cx, _ = world.intrinsics
    half_fov = math.atan2(cx + 0.5, fx)
    z_max = fusion.StereoConfig().z_max if survey.mapper.stereo_config is None \
        else survey.mapper.stereo_config.z_max
    sift = visibility.camera_visible(truth, spec, _camera_poses(survey), half_fov, z_max)
    return {"sonar": sonar, "sift": sift, "fused": sonar | sift}


def score_visible(survey, world, maps: dict | None = None,
                  masks: dict[str, np.ndarray] | None = None) -> dict:
    """Score every map variant and both anchors over the visible cells.

    Returns
    -------
    dict
        ``maps``: ``{variant: metrics}`` as :func:`fusion.score_mapper`;
        ``anchors``: ``{sensors: {"uninformed": metrics, "lidar": metrics}}``;
        ``visible_cells``: ``{sensors: count}``.
    """
    from .. import fusion
    from ..fusion import visibility

    truth, spec, mapper = np.asarray(survey.truth, dtype=bool), survey.spec, survey.mapper
    masks = visible_masks(survey, world) if masks is None else masks
    maps = mapper.maps() if maps is None else maps
    scores = fusion.score_mapper(mapper, truth, maps=maps, cells=masks)
    rmax = survey.recording.scans[0].max_range if survey.recording.scans else 5.0
    lidar, _ = visibility.lidar_reference(truth, spec, survey.trajectory[:, 1:3],
                                          beams=LIDAR_BEAMS, max_range=rmax)
    half = np.full(spec.shape, 0.5, np.float32)
    anchors = {}
    for sensors, mask in masks.items():
        anchors[sensors] = {
            name: {k: float(v) for k, v in
                   fusion.map_metrics(m, truth, mask, free_space=~truth).items()}
            for name, m in (("uninformed", half), ("lidar", lidar))}
    return {"maps": scores, "anchors": anchors,
            "visible_cells": {k: int(v.sum()) for k, v in masks.items()}}
