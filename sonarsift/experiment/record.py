"""``sonarsift record`` and ``sonarsift map``: save a survey drive, and map a saved one.

``record`` drives the survey in MuJoCo and saves its timestamped sonar scans,
stereo landmarks (optionally the images), poses and settings with
:func:`fusion.save_recording`. ``map`` replays a recording through
:class:`fusion.Mapper` alone (:func:`fusion.replay`): this module imports
neither ``sim`` nor ``mujoco`` on that path, so a user's own robot data maps
on a machine without MuJoCo.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

__all__ = ["map_recording", "mapper_kwargs_from_settings", "record", "spec_from_settings"]


def record(out: str, *, scene: str = "office", start=None, seed: int = 0,
           preset: str = "fast", images: bool = False, progress: bool = True,
           no_echo: str = "free") -> dict:
    """Drive the survey and save it to ``out`` (an ``.npz``).

    Returns
    -------
    dict
        ``n_scans``, ``n_frames``, ``path``.
    """
    from .. import fusion
    from .report import check_writable
    from .survey import get_preset, make_survey_world, run_survey

    pre = get_preset(preset, no_echo=no_echo)
    out = os.fspath(out)
    world = make_survey_world(scene, seed=seed, start=start, preset=pre)
    with world:
        if start is None and getattr(world, "default_start", None) is not None:
            world.reset(start=tuple(float(v) for v in world.default_start))
        check_writable(os.path.dirname(os.path.abspath(out)))
        survey = run_survey(world, pre, keep_frames=images, progress=progress,
                            settings={"seed": int(seed), "scene_arg": scene})
    fusion.save_recording(out, survey.recording)
    return {"n_scans": survey.n_scans, "n_frames": survey.n_frames, "path": out,
            "survey": survey}


def spec_from_settings(settings: dict, recording=None, resolution: float | None = None):
    """Return the grid of a recording: from its settings, else its poses' box + max range."""
    from .. import fusion

    spec = settings.get("spec") if isinstance(settings, dict) else None
    if spec and resolution is None:
        return fusion.GridSpec(origin=tuple(spec["origin"]), resolution=float(spec["resolution"]),
                               shape=tuple(spec["shape"]))
    res = float(resolution if resolution is not None else (spec or {}).get("resolution", 0.05))
    if spec:
        ox, oy = spec["origin"]
        rows, cols = spec["shape"]
        r0 = float(spec["resolution"])
        return fusion.GridSpec.from_bounds(ox, oy, ox + cols * r0, oy + rows * r0, res)
    if recording is None or len(recording.poses) == 0:
        raise ValueError("recording has neither a grid in its settings nor any poses")
    xy = np.asarray(recording.poses)[:, 1:3]
    reach = max([s.max_range for s in recording.scans] or [5.0])
    lo = xy.min(axis=0) - reach
    hi = xy.max(axis=0) + reach
    return fusion.GridSpec.from_bounds(lo[0], lo[1], hi[0], hi[1], res)


def mapper_kwargs_from_settings(settings: dict) -> dict:
    """``Mapper`` keyword arguments rebuilt from a recording's settings (same as live)."""
    from .. import fusion

    m = settings.get("mapper", {}) if isinstance(settings, dict) else {}
    kwargs: dict = {}
    if "t_o" in m:
        kwargs["t_o"] = float(m["t_o"])
    for key, cls in (("sonar_model", fusion.SonarModel), ("stereo_config", fusion.StereoConfig)):
        if key in m:
            names = {f.name for f in dataclasses.fields(cls)}
            vals = {k: (tuple(v) if isinstance(v, list) else v)
                    for k, v in m[key].items() if k in names}
            kwargs[key] = cls(**vals)
    return kwargs


def map_recording(path: str, out: str, *, resolution: float | None = None) -> dict:
    """Replay the recording at ``path`` through the Mapper and write maps, figures and nav2 files.

    Outputs in ``out``: ``maps.npz`` (:func:`fusion.save_maps`), ``nav2/bayes_fused.{pgm,yaml}``
    and ``nav2/ds_fused.{pgm,yaml}``, ``maps_overview.png`` and ``trajectory.png``.

    Returns
    -------
    dict
        ``maps`` (the layers), ``spec``, ``mapper``.
    """
    from .. import fusion
    from . import figures
    from .report import check_writable, write_json

    rec = fusion.load_recording(path)
    settings = dict(rec.settings or {})
    spec = spec_from_settings(settings, rec, resolution)
    kwargs = mapper_kwargs_from_settings(settings)
    check_writable(out)
    mapper = fusion.replay(rec, spec, **kwargs)
    maps = {k: np.asarray(v) for k, v in mapper.maps().items()}
    fusion.save_maps(os.path.join(out, "maps.npz"), spec=spec, layers=maps,
                     settings={"source": os.path.abspath(path), **settings})
    nav2_dir = os.path.join(out, "nav2")
    os.makedirs(nav2_dir, exist_ok=True)
    fusion.export_nav2(maps["bayes_fused"], spec, os.path.join(nav2_dir, "bayes_fused"))
    fusion.export_nav2(maps["ds_fused"], spec, os.path.join(nav2_dir, "ds_fused"))
    figures.plot_maps_overview(
        os.path.join(out, "maps_overview.png"), maps, spec,
        keys=["bayes_sonar", "bayes_sift", "bayes_fused", "ds_sonar", "ds_sift", "ds_fused",
              "ds_m_o", "ds_m_e", "ds_m_oe"],
        title=f"Maps replayed from {os.path.basename(path)}")
    poses = np.asarray(rec.poses)
    figures.plot_map_figure(os.path.join(out, "fig5_bayes_fused.png"), "bayes_fused",
                            maps["bayes_fused"], spec,
                            trajectory=poses[:, 1:4] if len(poses) else None,
                            status="survey track")
    write_json(os.path.join(out, "map_info.json"),
               {"recording": os.path.abspath(path), "n_scans": len(rec.scans),
                "n_landmarks": len(rec.landmarks), "n_frames": len(rec.frames),
                "spec": {"origin": list(spec.origin), "resolution": spec.resolution,
                         "shape": list(spec.shape)}})
    return {"maps": maps, "spec": spec, "mapper": mapper}
