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
import math
import os

import numpy as np

__all__ = ["RECORD_FORMATS", "footprint_from_settings", "map_recording",
           "mapper_kwargs_from_settings", "record", "spec_from_settings"]


#: What ``record`` writes: the project's ``.npz`` recording, or a ROS 2 bag (MCAP).
RECORD_FORMATS = ("npz", "rosbag2")


def record(out: str, *, scene: str = "office", start=None, seed: int = 0,
           preset: str = "fast", images: bool = False, progress: bool = True,
           no_echo: str | None = None, format: str = "npz", survey: str | None = None,
           sonar_model: str | None = None, sift_model: str | None = None,
           low_band: bool | None = None) -> dict:
    """Drive the survey and save it to ``out`` (an ``.npz``).

    With ``format="rosbag2"``, ``out`` is a ROS 2 bag folder to create instead
    (:func:`~sonarsift.experiment.bag.record_bag`; the images are always kept).

    Returns
    -------
    dict
        ``n_scans``, ``n_frames``, ``path``.

    Raises
    ------
    ValueError
        A bad ``seed``, ``format`` or preset, or (for ``npz``) an ``out`` that
        is a folder, found before the world is built.
    """
    from .. import fusion
    from .report import check_writable
    from .survey import get_preset, make_survey_world, run_survey

    pre = get_preset(preset, no_echo=no_echo, survey=survey, sonar_model=sonar_model,
                     sift_model=sift_model, low_band=low_band)
    out = os.fspath(out)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
    if format not in RECORD_FORMATS:
        raise ValueError(f"format must be one of {', '.join(RECORD_FORMATS)}, got {format!r}")
    if format == "rosbag2":
        from .bag import record_bag

        return record_bag(out, scene=scene, start=start, seed=seed, preset=preset,
                          progress=progress, no_echo=no_echo, survey=survey,
                          sonar_model=sonar_model, sift_model=sift_model,
                          low_band=low_band)
    if os.path.isdir(out):
        raise ValueError(f"recording path {out!r} is a folder; give a file name such as run.npz")
    check_writable(os.path.dirname(os.path.abspath(out)))
    world = make_survey_world(scene, seed=seed, start=start, preset=pre)
    with world:
        if start is None and getattr(world, "default_start", None) is not None:
            world.reset(start=tuple(float(v) for v in world.default_start))
        survey = run_survey(world, pre, keep_frames=images, progress=progress,
                            settings={"seed": int(seed), "scene_arg": scene})
    fusion.save_recording(out, survey.recording)
    return {"n_scans": survey.n_scans, "n_frames": survey.n_frames, "path": out,
            "survey": survey}


def _prefix(source) -> str:
    return f"{os.fspath(source)}: " if source is not None else ""


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _kind(v) -> str:
    """How a JSON value is named in messages."""
    if v is None:
        return "null"
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean"}.get(
        type(v), f"{type(v).__name__} {v!r}")


def _spec_fields(spec, where: str) -> tuple[tuple[float, float], float, tuple[int, int]]:
    """``(origin, resolution, shape)`` of a settings ``spec`` object, checked."""
    want = ("an object {\"origin\": [x, y], \"resolution\": metres, "
            "\"shape\": [rows, cols]}")
    if not isinstance(spec, dict):
        raise ValueError(f"{where}settings 'spec' must be {want}, got {_kind(spec)}")
    missing = [k for k in ("origin", "resolution", "shape") if k not in spec]
    if missing:
        raise ValueError(f"{where}settings 'spec' lacks {', '.join(map(repr, missing))}; "
                         f"it must be {want}")
    origin, res, shape = spec["origin"], spec["resolution"], spec["shape"]
    if not (isinstance(origin, list | tuple) and len(origin) == 2
            and all(_is_number(v) for v in origin)):
        raise ValueError(f"{where}settings 'spec.origin' must be two finite numbers [x, y], "
                         f"got {origin!r}")
    if not (_is_number(res) and res > 0):
        raise ValueError(f"{where}settings 'spec.resolution' must be a finite number > 0, "
                         f"got {res!r}")
    if not (isinstance(shape, list | tuple) and len(shape) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in shape)):
        raise ValueError(f"{where}settings 'spec.shape' must be two whole numbers >= 1 "
                         f"[rows, cols], got {shape!r}")
    return (float(origin[0]), float(origin[1])), float(res), (int(shape[0]), int(shape[1]))


def spec_from_settings(settings: dict, recording=None, resolution: float | None = None, *,
                       source=None):
    """Return the grid of a recording: from its settings, else its poses' box + max range.

    Parameters
    ----------
    settings : dict
        The recording's settings; its optional ``spec`` is
        ``{"origin": [x, y], "resolution": r, "shape": [rows, cols]}``.
    recording : fusion.Recording, optional
        Its poses and scans give the grid when ``settings`` holds no ``spec``.
    resolution : float, optional
        Cell size overriding the recorded one (the same area is covered).
    source : path-like, optional
        The recording's file, named in error messages.

    Raises
    ------
    ValueError
        A malformed ``spec``, a bad ``resolution``, no grid to be had, or a
        grid that ``fusion.GridSpec`` refuses (e.g. too many cells); the
        message names ``source``.
    """
    from .. import fusion

    where = _prefix(source)
    if resolution is not None and not (_is_number(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a finite number > 0, got {resolution!r}")
    if not isinstance(settings, dict):
        settings = {}
    if "spec" in settings:
        origin, r0, (rows, cols) = _spec_fields(settings["spec"], where)
        if resolution is None:
            return _grid(lambda: fusion.GridSpec(origin=origin, resolution=r0, shape=(rows, cols)),
                         f"{where}settings 'spec'")
        ox, oy = origin
        return _grid(lambda: fusion.GridSpec.from_bounds(ox, oy, ox + cols * r0, oy + rows * r0,
                                                         float(resolution)),
                     f"{where}the recorded grid at resolution {resolution:g} m")
    if recording is None or len(recording.poses) == 0:
        raise ValueError(f"{where}recording has neither a grid in its settings nor any poses")
    res = float(resolution if resolution is not None else 0.05)
    xy = np.asarray(recording.poses)[:, 1:3]
    reach = max([s.max_range for s in recording.scans] or [5.0])
    lo = xy.min(axis=0) - reach
    hi = xy.max(axis=0) + reach
    return _grid(lambda: fusion.GridSpec.from_bounds(lo[0], lo[1], hi[0], hi[1], res),
                 f"{where}a grid around the poses at resolution {res:g} m")


def _grid(build, what: str):
    """``build()``, its refusal (bad or too large a grid) re-raised naming ``what``."""
    try:
        return build()
    except (ValueError, OverflowError) as exc:
        raise ValueError(f"{what}: {exc}") from None


def mapper_kwargs_from_settings(settings: dict, *, source=None) -> dict:
    """``Mapper`` keyword arguments rebuilt from a recording's settings (same as live).

    The optional ``mapper`` object may hold ``t_o`` (a number), ``fusion``
    (the rules, ``fusion.FusionConfig.to_dict``'s object; a recording
    without it was mapped by the paper's rules) and ``sonar_model`` /
    ``sift_model`` / ``stereo_config`` (objects of ``fusion.SonarModel`` /
    ``fusion.SiftModel`` / ``fusion.StereoConfig`` fields; other keys are
    ignored; a recording without ``sift_model`` was mapped by the paper's
    SIFT model).

    Raises
    ------
    ValueError
        A malformed ``mapper`` or a field value the model refuses; the message
        names ``source`` (the recording's file) and the key.
    """
    from .. import fusion

    where = _prefix(source)
    if not isinstance(settings, dict) or "mapper" not in settings:
        return {}
    m = settings["mapper"]
    if not isinstance(m, dict):
        raise ValueError(f"{where}settings 'mapper' must be an object, got {_kind(m)}")
    kwargs: dict = {}
    if "t_o" in m:
        if not _is_number(m["t_o"]):
            raise ValueError(f"{where}settings 'mapper.t_o' must be a finite number, "
                             f"got {m['t_o']!r}")
        kwargs["t_o"] = float(m["t_o"])
    if "fusion" in m:
        fz = m["fusion"]
        if not isinstance(fz, dict):
            raise ValueError(f"{where}settings 'mapper.fusion' must be an object, got {_kind(fz)}")
        if "t_o" in kwargs and "t_o" not in fz:
            fz = {**fz, "t_o": kwargs["t_o"]}
        try:
            kwargs["fusion"] = fusion.FusionConfig.from_dict(fz)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}settings 'mapper.fusion': {exc}") from None
        if kwargs.pop("t_o", kwargs["fusion"].t_o) != kwargs["fusion"].t_o:
            raise ValueError(f"{where}settings 'mapper.t_o' {m['t_o']!r} differs from "
                             f"'mapper.fusion.t_o' {kwargs['fusion'].t_o!r}")
    if "low_band" in m:
        try:
            kwargs["low_band"] = fusion.check_low_band(m["low_band"])
        except ValueError as exc:
            raise ValueError(f"{where}settings 'mapper.low_band': {exc}") from None
    for key, cls in (("sonar_model", fusion.SonarModel), ("sift_model", fusion.SiftModel),
                     ("stereo_config", fusion.StereoConfig)):
        if key not in m:
            continue
        if not isinstance(m[key], dict):
            raise ValueError(f"{where}settings 'mapper.{key}' must be an object, "
                             f"got {_kind(m[key])}")
        names = {f.name for f in dataclasses.fields(cls)}
        vals = {k: (tuple(v) if isinstance(v, list) else v)
                for k, v in m[key].items() if k in names}
        try:
            kwargs[key] = cls(**vals)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}settings 'mapper.{key}': {exc}") from None
    return kwargs


def footprint_from_settings(settings: dict, *, source=None) -> np.ndarray | None:
    """Return the chassis outline a survey marked free at every pose (None: not recorded).

    Raises
    ------
    ValueError
        A ``footprint`` that is not a list of at least three finite ``[x, y]``
        pairs; the message names ``source`` (the recording's file).
    """
    where = _prefix(source)
    if not isinstance(settings, dict) or settings.get("footprint") is None:
        return None
    fp = settings["footprint"]
    ok = (isinstance(fp, list) and len(fp) >= 3
          and all(isinstance(p, list) and len(p) == 2 and all(_is_number(v) for v in p)
                  for p in fp))
    if not ok:
        raise ValueError(f"{where}settings 'footprint' must be a list of at least three "
                         f"finite [x, y] pairs, got {str(fp)[:80]}")
    return np.asarray(fp, dtype=np.float64)


_MAP_FILES = ("maps.npz", "maps_overview.png", "fig5_bayes_fused.png", "map_info.json",
              "nav2/bayes_fused.pgm", "nav2/bayes_fused.yaml", "nav2/ds_fused.pgm",
              "nav2/ds_fused.yaml")


def _check_map_out(out: str) -> None:
    """Refuse an output folder where a result could not be written, before any work."""
    from .report import check_output_layout, check_writable

    check_output_layout(out, what="output folder", writer="map", folders=("nav2",),
                        files=_MAP_FILES)
    nav2 = os.path.join(out, "nav2")
    check_writable(out)
    if os.path.isdir(nav2):
        check_writable(nav2)


def map_recording(path: str, out: str, *, resolution: float | None = None,
                  bag: dict | None = None, fusion_rules: dict | None = None) -> dict:
    """Replay the recording at ``path`` through the Mapper and write maps, figures and nav2 files.

    ``path`` is an ``.npz`` recording or a ROS bag (:func:`fusion.read_bag`,
    whose keyword arguments ``bag`` holds; the stereo landmarks of a bag are
    detected from its images). ``fusion_rules`` overrides fields of the
    recording's fusion rules (``fusion.FusionConfig`` fields: ``bayes``,
    ``ds``, ``t_o``, ``reliability``); the rules used are written to
    ``map_info.json`` and the saved maps' settings.

    Outputs in ``out``: ``maps.npz`` (:func:`fusion.save_maps`), ``nav2/bayes_fused.{pgm,yaml}``
    and ``nav2/ds_fused.{pgm,yaml}``, ``maps_overview.png``, ``fig5_bayes_fused.png`` and
    ``map_info.json``.

    Returns
    -------
    dict
        ``maps`` (the layers), ``spec``, ``mapper``.

    Raises
    ------
    ValueError
        An unreadable or malformed recording (its settings included), a bad
        ``resolution``, a grid ``fusion.GridSpec`` refuses, or an ``out`` where
        the results cannot be written; checked before any map is computed,
        and the message names the file.
    MemoryError
        The grid's layers do not fit in memory (the message names the file
        and the grid).
    """
    from .. import fusion
    from . import figures
    from .bag import load_for_mapping
    from .report import write_json

    path, out = os.fspath(path), os.fspath(out)
    rec, from_frames = load_for_mapping(path, bag)
    settings = dict(rec.settings or {})
    spec = spec_from_settings(settings, rec, resolution, source=path)
    kwargs = mapper_kwargs_from_settings(settings, source=path)
    try:
        rules = kwargs.pop("fusion", None) or fusion.FusionConfig(t_o=kwargs.pop("t_o", 0.9))
        kwargs.pop("t_o", None)
        if fusion_rules:
            rules = dataclasses.replace(rules, **fusion_rules)
    except ValueError as exc:  # a recorded T_o, or a rule, the fusion refuses
        raise ValueError(f"{path}: {exc}") from None
    except TypeError as exc:  # a key that is no FusionConfig field
        raise ValueError(f"fusion_rules: {exc}") from None
    kwargs["fusion"] = rules
    footprint = footprint_from_settings(settings, source=path)
    _check_map_out(out)
    try:
        mapper = fusion.replay(rec, spec, stereo_from_frames=from_frames, footprint=footprint,
                               **kwargs)
        maps = {k: np.asarray(v) for k, v in mapper.maps().items()}
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    except MemoryError as exc:
        rows, cols = spec.shape
        raise MemoryError(f"{path}: the {rows} x {cols} grid at {spec.resolution:g} m does not "
                          f"fit in memory ({exc}); use a coarser resolution") from None
    mapper_info = settings.get("mapper") if isinstance(settings.get("mapper"), dict) else {}
    fusion.save_maps(os.path.join(out, "maps.npz"), spec=spec, layers=maps,
                     settings={"source": os.path.abspath(path), **settings,
                               "mapper": {**mapper_info, "t_o": rules.t_o,
                                          "fusion": rules.to_dict()}})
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
                "fusion": rules.to_dict(),
                "spec": {"origin": list(spec.origin), "resolution": spec.resolution,
                         "shape": list(spec.shape)}})
    return {"maps": maps, "spec": spec, "mapper": mapper}
