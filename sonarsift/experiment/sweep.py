"""``sonarsift bench``: Bayes against Dempster-Shafer against ground truth across many offices.

One task = one generated office (``scene="random"``, layout seed = scene
index) × one run seed (sensor noise, goal choice, planner escapes). A task
runs one survey; the same measurements feed every variant {bayes, ds} ×
{sonar, sift, fused}; each variant is scored against the ground truth and a
path planned on it is driven in MuJoCo.

Resumable: each finished task is written atomically to
``OUT/tasks/scene{i}_seed{j}.json`` the moment it ends; a rerun with the same
``OUT`` skips those; a run killed part way loses none and duplicates none
(one file per task, written by rename). ``OUT/manifest.json`` holds the
format version and the settings; a folder from another version or other
settings is refused, and so is a task file that does not match its schema
or the manifest (both are checked, with the output folder, before any task
runs). Local workers end with the process that started them.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import re
import time
from collections.abc import Mapping, Sequence

import numpy as np

from .pool import init_worker, run_local, run_ray
from .rules import check_rule_scores, score_fusion_rules, summarize_rules
from .survey import METHODS, SENSORS, get_preset

__all__ = ["BENCH_VERSION", "METRICS", "bench", "run_task", "summarize"]

#: Version of the results-folder format; bump when rows change meaning.
BENCH_VERSION = 3

MAP_METRICS = ("brier", "cross_entropy", "auc", "balanced_accuracy", "iou_occupied",
               "coverage", "mean_ignorance", "mean_conflict")
PLAN_METRICS = ("success", "plan_reached", "drive_reached", "collision", "length_m",
                "length_ratio", "min_clearance_m", "planning_time_s", "status",
                "unknown_share")
#: The closed-loop drive (fused rows only; None on the others).
CLOSED_METRICS = ("closed_success", "closed_collision", "closed_time_s")
#: The same map metrics over the cells a perfect sensor of the variant's kind
#: could have seen (:mod:`sonarsift.experiment.visible`).
VISIBLE_METRICS = ("visible_brier", "visible_cross_entropy", "visible_auc",
                   "visible_balanced_accuracy", "visible_iou_occupied")
METRICS = MAP_METRICS + PLAN_METRICS + CLOSED_METRICS + VISIBLE_METRICS
#: Columns that depend on the machine's speed, not on the seeds.
TIMING_COLUMNS = ("planning_time_s",)
#: Metrics summarised with means, CIs and paired tests.
SUMMARY_METRICS = ("brier", "cross_entropy", "auc", "balanced_accuracy", "iou_occupied",
                   "coverage", "success", "collision", "length_ratio", "min_clearance_m",
                   "planning_time_s", "visible_brier", "visible_auc")

#: Files ``bench`` writes into the results folder besides ``manifest.json`` and ``tasks/``.
OUTPUT_FILES = ("results.csv", "results.json", "summary.json", "summary.md", "map_metrics.png",
                "plan_metrics.png")
_ROW_KEYS = ("scene", "seed", "method", "sensors")
_TASK_FILE = re.compile(r"scene(\d+)_seed(\d+)\.json")


def task_name(scene: int, seed: int) -> str:
    """File stem of one task's result."""
    return f"scene{scene:03d}_seed{seed:03d}"


def run_task(task: dict) -> dict:
    """Run one scene × seed task (in a worker process) and return its rows.

    Parameters
    ----------
    task : dict
        ``scene`` (index, also the layout seed), ``seed`` (run seed) and ``preset`` (name).

    Returns
    -------
    dict
        ``task``, ``version``, ``rows`` (one dict per variant) and ``info``.
    """
    init_worker()
    from .. import fusion
    from .survey import (
        choose_goal,
        drive_closed_loop,
        judge_radius,
        make_survey_world,
        plan_and_drive,
        run_survey,
    )
    from .visible import score_visible

    pre = dataclasses.replace(get_preset(task["preset"], no_echo=task.get("no_echo", "free"),
                                         survey=task.get("survey", "auto")),
                              **_task_fusion(task))
    scene, seed = int(task["scene"]), int(task["seed"])
    family = task.get("family", "random")
    t0 = time.perf_counter()
    world = make_survey_world(family, seed=seed, layout_seed=scene, preset=pre)
    with world:
        survey = run_survey(world, pre, progress=False)
        truth, spec, mapper = survey.truth, survey.spec, survey.mapper
        goal = getattr(world, "default_goal", None)
        if goal is None:
            # The goal depends on the layout and the run seed only.
            goal = choose_goal(truth, spec, survey.start[:2],
                               np.random.default_rng([scene, seed]),
                               robot_radius=judge_radius(world))
        maps = mapper.maps()
        scores = fusion.score_mapper(mapper, truth, maps=maps)
        visible = score_visible(survey, world, maps)
        names = [f"{m}_{s}" for m in METHODS for s in SENSORS]
        paths = plan_and_drive(world, maps, names, spec, truth, survey.start, goal, pre,
                               seed=seed, observed=mapper.observed("fused"))
        closed = {m: drive_closed_loop(world, mapper, m, survey.start, goal, pre, seed=seed)
                  for m in METHODS}
        rule_scores = score_fusion_rules(mapper, truth)
    rows = []
    for method in METHODS:
        for sensors in SENSORS:
            key = f"{method}_{sensors}"
            row = {"scene": scene, "seed": seed, "method": method, "sensors": sensors}
            for m in MAP_METRICS:
                row[m] = scores[key].get(m, float("nan"))
            for m in PLAN_METRICS:
                row[m] = paths[key][m]
            c = closed[method] if sensors == "fused" else None
            row["closed_success"] = None if c is None else c["success"]
            row["closed_collision"] = None if c is None else c["collision"]
            row["closed_time_s"] = None if c is None else c["time_s"]
            for m in VISIBLE_METRICS:
                row[m] = visible["maps"][key].get(m[len("visible_"):], float("nan"))
            rows.append(row)
    from .survey import explore_radii, survey_metrics

    info = {"n_scans": survey.n_scans, "n_frames": survey.n_frames,
            "survey_reached_end": survey.reached, "survey_collision": survey.collided,
            "survey": survey_metrics(survey, explore_radii(world)[1]),
            "closed_loop": {m: {k: v for k, v in c.items() if k != "trajectory"}
                            for m, c in closed.items()},
            "start": list(survey.start), "goal": list(goal),
            "fusion_rules": rule_scores, "visible_anchors": visible["anchors"],
            "visible_cells": visible["visible_cells"], "wall_s": time.perf_counter() - t0}
    return {"version": BENCH_VERSION, "task": dict(task), "rows": rows, "info": info}


# --- results folder -------------------------------------------------------


#: A task's model and fusion settings (``task["fusion"]``: the preset's fields)
#: where a task or manifest names none of them. Every task written now names
#: them all; one that does not predates them and ran the paper's pipeline
#: (its inverse models and T_o rule), whatever the presets' defaults are now.
TASK_DEFAULTS = {"bayes_fusion": "t_o", "ds_fusion": "dempster", "t_o": 0.9, "low_band": False,
                 "reliability": [1.0, 1.0], "sonar_inverse": "paper",
                 "sift_inverse": "paper"}


def task_fusion(pre) -> dict:
    """Return the model and fusion settings a task records: every key of :data:`TASK_DEFAULTS`."""
    return {k: (list(getattr(pre, k)) if isinstance(getattr(pre, k), tuple) else getattr(pre, k))
            for k in TASK_DEFAULTS}


def _task_fusion(task: dict) -> dict:
    """Return the preset fields of a task's fusion settings (defaults where it has none)."""
    fz = task.get("fusion")
    fz = fz if isinstance(fz, dict) else {}
    return {k: fz.get(k, v) for k, v in TASK_DEFAULTS.items()}


def _settings(preset, family: str = "random") -> dict:
    import dataclasses

    return {"preset": dataclasses.asdict(preset), "scene": family}


def _read_json(path: str, what: str):
    """Return the JSON value in ``path``; any failure is a ValueError naming the file."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{what} {path} is not valid JSON ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {path} is not UTF-8 text ({exc.reason})") from None
    except RecursionError:
        raise ValueError(f"{what} {path} is not readable JSON (nested too deeply)") from None
    except OSError as exc:
        raise ValueError(f"cannot read {what} {path}: {exc.strerror or exc}") from None


def _kind(v) -> str:
    """How a JSON value is named in messages."""
    if v is None:
        return "null"
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
            int: "a number", float: "a number"}.get(type(v), type(v).__name__)


def _is_count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _differences(have, want, prefix: str = "") -> list[str]:
    """Dotted keys where two JSON values differ, with both values."""
    if isinstance(have, dict) and isinstance(want, dict):
        out = []
        for key in sorted(set(have) | set(want), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in have:
                out.append(f"{name} missing there, {want[key]!r} now")
            elif key not in want:
                out.append(f"{name} {have[key]!r} there, not set now")
            else:
                out.extend(_differences(have[key], want[key], name))
        return out
    if have == want and type(have) is type(want):
        return []
    return [f"{prefix or 'settings'} {have!r} there, {want!r} now"]


def _check_folder(out: str) -> None:
    """Refuse, before any work, a results folder where some output could not be written."""
    from .report import check_output_layout

    check_output_layout(out, what="results folder", writer="bench", folders=("tasks",),
                        files=("manifest.json", *OUTPUT_FILES))


def _check_manifest(data, path: str, settings: dict) -> None:
    """Refuse a manifest off its schema, of another format version or of other settings."""
    if not isinstance(data, dict) or data.get("format") != "sonarsift-bench":
        raise ValueError(f"{path} is not a sonarsift bench manifest (want a JSON object with "
                         f"\"format\": \"sonarsift-bench\", got {_kind(data)})")
    version = data.get("version")
    if isinstance(version, bool) or version != BENCH_VERSION:
        raise ValueError(
            f"{path}: this results folder was written by bench format version "
            f"{version!r}, this sonarsift writes version {BENCH_VERSION}; use another --out")
    if not isinstance(data.get("settings"), dict):
        raise ValueError(f"{path}: 'settings' must be an object, got {_kind(data.get('settings'))}")
    have = data["settings"]
    if isinstance(have.get("preset"), dict):
        # A folder written before the presets had fusion settings was run
        # with the defaults: it resumes and compares as such.
        have = {**have, "preset": {**TASK_DEFAULTS, **have["preset"]}}
    diffs = _differences(have, json.loads(json.dumps(settings)))
    if diffs:
        more = f"; {len(diffs) - 3} more" if len(diffs) > 3 else ""
        raise ValueError(f"{path}: this results folder holds a run with other settings "
                         f"({'; '.join(diffs[:3])}{more}); use another --out")


def _open_results(out: str, settings: dict) -> None:
    """Create or check ``out`` and its manifest; refuse another version or other settings."""
    from .report import check_writable, write_json

    _check_folder(out)
    manifest = os.path.join(out, "manifest.json")
    tdir = os.path.join(out, "tasks")
    if os.path.exists(manifest):
        _check_manifest(_read_json(manifest, "bench manifest"), manifest, settings)
        check_writable(out)
        check_writable(tdir)
        return
    if os.path.isdir(out) and any(not n.startswith(".") for n in os.listdir(out)):
        raise ValueError(f"output folder {out!r} is not empty and holds no bench manifest; "
                         "use an empty or new folder")
    check_writable(out)
    os.makedirs(tdir, exist_ok=True)
    write_json(manifest, {"format": "sonarsift-bench", "version": BENCH_VERSION,
                          "settings": settings})


def _check_task(data, path: str, preset: dict) -> None:
    """Refuse a task file off its schema (docs/benchmarks.md) or not of the manifest's preset."""
    def bad(problem: str) -> ValueError:
        return ValueError(f"task file {path} {problem}; delete it to run that task again")

    if not isinstance(data, dict):
        raise bad(f"holds {_kind(data)}, not a JSON object")
    version = data.get("version")
    if isinstance(version, bool) or version != BENCH_VERSION:
        raise bad(f"is from bench format version {version!r}, not {BENCH_VERSION}")
    missing = [k for k in ("task", "rows", "info") if k not in data]
    if missing:
        raise bad(f"lacks {', '.join(map(repr, missing))}")
    task, rows = data["task"], data["rows"]
    if not isinstance(task, dict):
        raise bad(f"has 'task' {_kind(task)}, not an object")
    for key in ("scene", "seed"):
        if not _is_count(task.get(key)):
            raise bad(f"has task {key!r} {task.get(key)!r}, not a whole number >= 0")
    scene, seed = task["scene"], task["seed"]
    name = task_name(scene, seed) + ".json"
    if os.path.basename(path) != name:
        raise bad(f"holds scene {scene} seed {seed}, whose file is {name}")
    # A task names its preset; the manifest holds the preset's every setting.
    # JSON round trips, so that a tuple of the preset equals the list read back.
    have = json.loads(json.dumps({"preset": task.get("preset"),
                                  "no_echo": task.get("no_echo", "free"),
                                  "fusion": _task_fusion(task)}))
    want = json.loads(json.dumps({
        "preset": preset.get("name"), "no_echo": preset.get("no_echo", "free"),
        "fusion": {k: preset.get(k, v) for k, v in TASK_DEFAULTS.items()}}))
    for key in have:
        if have[key] != want[key]:
            raise bad(f"was run with {key} {have[key]!r}, but the folder's manifest says "
                      f"{want[key]!r}")
    if not isinstance(rows, list):
        raise bad(f"has 'rows' {_kind(rows)}, not a list")
    variants = {(m, s) for m in METHODS for s in SENSORS}
    seen = set()
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise bad(f"has row {i} {_kind(row)}, not an object")
        missing = [k for k in ("scene", "seed", "method", "sensors", *METRICS) if k not in row]
        if missing:
            raise bad(f"has row {i} without {', '.join(map(repr, missing))}")
        if any(not _is_count(row[k]) or row[k] != task[k] for k in ("scene", "seed")):
            raise bad(f"has row {i} of scene {row['scene']!r} seed {row['seed']!r}, "
                      f"not of its task")
        variant = (row["method"], row["sensors"])
        if not all(isinstance(v, str) for v in variant) or variant not in variants:
            raise bad(f"has row {i} of unknown variant {variant!r}")
        if variant in seen:
            raise bad(f"has variant {variant!r} twice")
        seen.add(variant)
        for m in METRICS:
            v = row[m]
            ok = (v is None or isinstance(v, str)) if m == "status" else (
                v is None or isinstance(v, bool | int | float))
            if not ok:
                kind = "a string or null" if m == "status" else "a number, true/false or null"
                raise bad(f"has row {i} {m!r} {v!r}, not {kind}")
    if seen != variants:
        raise bad(f"lacks the rows of {sorted(variants - seen)}")
    if not isinstance(data["info"], dict):
        raise bad(f"has 'info' {_kind(data['info'])}, not an object")
    if "fusion_rules" in data["info"]:
        problem = check_rule_scores(data["info"]["fusion_rules"])
        if problem:
            raise bad(f"has info {problem}")


def _load_done(out: str, preset: dict) -> dict[str, dict]:
    """Finished tasks of ``out`` by name, each file checked against its schema and ``preset``."""
    done = {}
    tdir = os.path.join(out, "tasks")
    if not os.path.isdir(tdir):
        return done
    for fname in sorted(os.listdir(tdir)):
        # Dot files are the atomic writes' temporaries; other files are not bench's.
        if fname.startswith(".") or not fname.endswith(".json"):
            continue
        path = os.path.join(tdir, fname)
        if not _TASK_FILE.fullmatch(fname):
            raise ValueError(f"{path} is not named like a task file (sceneNNN_seedNNN.json); "
                             f"move it out of {tdir}")
        data = _read_json(path, "task file")
        _check_task(data, path, preset)
        done[fname[:-5]] = data
    return done


# --- backends -------------------------------------------------------------


# --- summary --------------------------------------------------------------


def _num(v) -> float:
    if v is None or v == "":
        return float("nan")
    if isinstance(v, bool):
        return float(v)
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _mean_ci(vals: np.ndarray) -> tuple[float, float, float]:
    from scipy import stats

    vals = vals[np.isfinite(vals)]
    n = vals.size
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    mean = float(vals.mean())
    if n < 2:
        return mean, float("nan"), float("nan")
    sem = float(vals.std(ddof=1) / math.sqrt(n))
    h = float(stats.t.ppf(0.975, n - 1) * sem)
    return mean, mean - h, mean + h


def summarize(rows: Sequence[dict]) -> dict:
    """Means with 95% CIs per variant, and paired Bayes − DS differences with a Wilcoxon test.

    With fewer than two pairs (or all differences zero) the CI and the p-value
    are NaN rather than an error.
    """
    from scipy import stats

    if isinstance(rows, str | bytes | Mapping) or not isinstance(rows, Sequence):
        raise ValueError(f"summarize needs a sequence of rows, got {type(rows).__name__}")
    for i, r in enumerate(rows):
        if not isinstance(r, Mapping) or any(k not in r for k in _ROW_KEYS):
            raise ValueError(f"summarize: row {i} must be a mapping with keys "
                             f"{', '.join(_ROW_KEYS)}, got {type(r).__name__}")
        try:
            hash(tuple(r[k] for k in _ROW_KEYS))
        except TypeError:
            raise ValueError(f"summarize: row {i} has an unhashable "
                             f"{', '.join(_ROW_KEYS)}") from None
    means: dict[str, list] = {}
    for metric in SUMMARY_METRICS:
        table = []
        for method in METHODS:
            for sensors in SENSORS:
                vals = np.asarray([_num(r.get(metric)) for r in rows
                                   if r["method"] == method and r["sensors"] == sensors])
                mean, lo, hi = _mean_ci(vals)
                table.append({"method": method, "sensors": sensors,
                              "n": int(np.isfinite(vals).sum()), "mean": mean,
                              "ci_low": lo, "ci_high": hi})
        means[metric] = table
    paired = []
    index = {(r["scene"], r["seed"], r["method"], r["sensors"]): r for r in rows}
    keys = sorted({(r["scene"], r["seed"]) for r in rows})
    for metric in SUMMARY_METRICS:
        for sensors in SENSORS:
            diffs = []
            for sc, sd in keys:
                b = index.get((sc, sd, "bayes", sensors))
                d = index.get((sc, sd, "ds", sensors))
                if b is None or d is None:
                    continue
                diff = _num(b.get(metric)) - _num(d.get(metric))
                if math.isfinite(diff):
                    diffs.append(diff)
            arr = np.asarray(diffs, dtype=float)
            mean, lo, hi = _mean_ci(arr)
            p = float("nan")
            if arr.size >= 2 and np.any(arr != 0):
                try:
                    p = float(stats.wilcoxon(arr).pvalue)
                except ValueError:
                    p = float("nan")
            paired.append({"metric": metric, "sensors": sensors, "n": int(arr.size),
                           "mean": mean, "ci_low": lo, "ci_high": hi, "p_value": p,
                           "test": "wilcoxon"})
    return {"means": means, "paired": paired}


def summarize_anchors(infos: Sequence[dict]) -> dict:
    """Mean Brier and AUC of the visible-cells anchors per sensor set over the tasks.

    ``{sensors: {anchor: {"brier", "auc", "n"}}}``; tasks without anchors
    (results folders of older versions) are left out.
    """
    acc: dict = {}
    for info in infos:
        for sensors, per in (info.get("visible_anchors") or {}).items():
            for name, m in per.items():
                slot = acc.setdefault(sensors, {}).setdefault(name, {"brier": [], "auc": []})
                for k in ("brier", "auc"):
                    slot[k].append(_num(m.get(k)))
    out: dict = {}
    for sensors, per in acc.items():
        for name, vals in per.items():
            b, a = np.asarray(vals["brier"]), np.asarray(vals["auc"])
            out.setdefault(sensors, {})[name] = {
                "brier": float(np.nanmean(b)) if np.isfinite(b).any() else float("nan"),
                "auc": float(np.nanmean(a)) if np.isfinite(a).any() else float("nan"),
                "n": int(np.isfinite(b).sum())}
    return out


def _csv(rows: Sequence[dict]) -> str:
    buf = io.StringIO()
    cols = ["scene", "seed", "method", "sensors", *METRICS]
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if isinstance(r.get(k), float) and not math.isfinite(r[k])
                        else r.get(k)) for k in cols})
    return buf.getvalue()


# --- the command ----------------------------------------------------------


def bench(
    out: str,
    *,
    scenes: int = 4,
    seeds: int = 2,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    preset: str = "fast",
    progress: bool = True,
    no_echo: str | None = None,
    family: str = "random",
    survey: str | None = None,
    bayes_fusion: str | None = None,
    ds_fusion: str | None = None,
    reliability: tuple[float, float] | None = None,
    sonar_model: str | None = None,
    sift_model: str | None = None,
    low_band: bool | None = None,
) -> dict:
    """Run (or resume) the sweep and write results, summary and plots into ``out``.

    ``family`` is the scene generator (one of ``sim.SCENE_FAMILIES``:
    ``"random"`` offices, ``"corridor"``, ...), layout seed = scene index;
    ``no_echo``, ``survey``, the fusion settings ``bayes_fusion``,
    ``ds_fusion``, ``reliability`` and the inverse models ``sonar_model``,
    ``sift_model`` and ``low_band`` override the preset's. Whatever the
    rules of the rows, each task also scores the fused maps under every
    rule (``info.fusion_rules``, summarised in ``summary["fusion_rules"]``).

    Returns
    -------
    dict
        ``rows``, ``summary``, ``n_run`` (tasks run now), ``n_skipped`` (found finished).

    Raises
    ------
    ValueError
        A bad argument, or a results folder that is refused: not a folder,
        a non-empty one without a manifest, a manifest of another version or
        other settings, a task file off its schema or of another preset, an
        output path taken by a folder. All of it is checked before any task
        runs, and nothing in ``out`` is changed then.
    """
    if scenes < 1:
        raise ValueError(f"--scenes must be >= 1, got {scenes}")
    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if backend not in ("local", "ray"):
        raise ValueError(f"--backend must be local or ray, got {backend!r}")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ValueError("--backend ray needs Ray: pip install 'sonarsift[ray]'") from None
    from .. import sim

    if family not in sim.SCENE_FAMILIES:
        raise ValueError(f"--family must be one of {', '.join(sim.SCENE_FAMILIES)}, "
                         f"got {family!r}")
    pre = get_preset(preset, no_echo=no_echo, survey=survey, bayes_fusion=bayes_fusion,
                     ds_fusion=ds_fusion, reliability=reliability, sonar_model=sonar_model,
                     sift_model=sift_model, low_band=low_band)
    settings = _settings(pre, family)
    _open_results(out, settings)
    done = _load_done(out, settings["preset"])
    fusion = task_fusion(pre)
    all_tasks = [{"scene": i, "seed": j, "preset": pre.name, "no_echo": pre.no_echo,
                  "survey": pre.survey, "family": family, "fusion": fusion}
                 for i in range(scenes) for j in range(seeds)]
    todo = [t for t in all_tasks if task_name(t["scene"], t["seed"]) not in done]
    from .report import write_json

    def on_done(result: dict) -> None:
        t = result["task"]
        name = task_name(int(t["scene"]), int(t["seed"]))
        write_json(os.path.join(out, "tasks", name + ".json"), result)
        done[name] = result

    if todo:
        if backend == "local":
            run_local(run_task, todo, workers, on_done, progress, desc="bench")
        else:
            run_ray(run_task, todo, workers, address, on_done, progress, desc="bench")
    wanted = {task_name(t["scene"], t["seed"]) for t in all_tasks}
    rows = [r for name in sorted(wanted) for r in done[name]["rows"]]
    summary = summarize(rows)
    summary.update({"n_tasks": len(all_tasks), "n_scenes": scenes, "n_seeds": seeds,
                    "preset": pre.name, "fusion": pre.fusion_config().to_dict(),
                    "fusion_rules": summarize_rules([done[n]["info"] for n in sorted(wanted)]),
                    "visible_anchors": summarize_anchors([done[n]["info"]
                                                          for n in sorted(wanted)])})
    from . import figures
    from .report import sweep_report, write_text

    write_text(os.path.join(out, "results.csv"), _csv(rows))
    write_json(os.path.join(out, "results.json"),
               {"version": BENCH_VERSION, "settings": settings, "rows": rows,
                "tasks": {n: done[n]["info"] for n in sorted(wanted)}})
    write_json(os.path.join(out, "summary.json"), summary)
    plots = []
    for fname, metrics in (("map_metrics.png", ("brier", "cross_entropy", "auc",
                                                  "balanced_accuracy", "iou_occupied",
                                                  "coverage")),
                           ("plan_metrics.png", ("success", "collision", "length_ratio",
                                                   "min_clearance_m", "planning_time_s"))):
        figures.plot_sweep(os.path.join(out, fname), rows, metrics)
        plots.append(fname)
    write_text(os.path.join(out, "summary.md"), sweep_report(summary, plots))
    return {"rows": rows, "summary": summary, "n_run": len(todo),
            "n_skipped": len(all_tasks) - len(todo)}
