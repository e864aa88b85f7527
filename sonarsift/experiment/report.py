"""Atomic output files and the Markdown reports of ``reproduce`` and ``bench``.

Every file is written to a temporary name in its folder and renamed with
``os.replace``, so an interrupted run leaves either the old file or the new
one, never half of one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Sequence

import numpy as np

from ..fusion.atomic import atomic_write

__all__ = [
    "check_output_layout",
    "check_writable",
    "reproduce_report",
    "sweep_report",
    "write_json",
    "write_text",
]


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`sonarsift.fusion.atomic.atomic_write`)."""
    atomic_write(path, text)


def _clean(obj):
    """JSON-able copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def write_json(path: str | os.PathLike, obj) -> None:
    """Write ``obj`` as indented JSON atomically (NaN and inf become ``null``)."""
    write_text(path, json.dumps(_clean(obj), indent=2, sort_keys=False) + "\n")


def check_output_layout(out: str, *, what: str, writer: str, folders=(), files=()) -> None:
    """Refuse, before any work, an output folder where some result could not be written.

    ``out`` must be a folder (or not exist yet); each of ``folders`` (paths
    relative to it) a folder or absent; each of ``files`` a regular file or
    absent. ``what`` names ``out`` in messages, ``writer`` the command.

    Raises
    ------
    ValueError
        Naming the path that is in the way.
    """
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"{what} {out!r} is a file, not a folder")
    for name in folders:
        path = os.path.join(out, name)
        if os.path.exists(path) and not os.path.isdir(path):
            raise ValueError(f"{path} is not a folder; {writer} writes into a folder there")
    for name in files:
        path = os.path.join(out, name)
        if os.path.exists(path) and not os.path.isfile(path):
            raise ValueError(f"{path} is not a regular file; {writer} writes its {name} there")


def check_writable(out: str | os.PathLike) -> str:
    """Create ``out`` if needed and prove a file can be written there.

    Raises
    ------
    OSError
        With a message naming the folder, if it cannot be created or written.
    """
    out = os.fspath(out)
    try:
        os.makedirs(out, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".probe-", dir=out)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise OSError(f"cannot write to output folder {out!r}: {exc.strerror or exc}") from None
    return out


def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        v = float(v)
        if not math.isfinite(v):
            return "–"
        return f"{v:.{digits}f}"
    return str(v)


def _table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


MAP_COLUMNS = ("brier", "cross_entropy", "auc", "balanced_accuracy", "iou_occupied", "coverage")
PATH_COLUMNS = ("status", "reached", "collision", "length_m", "length_ratio", "min_clearance_m",
                "planning_time_s")


def reproduce_report(metrics: dict, figures: dict[str, str], captions: dict[str, str]) -> str:
    """Build the Markdown report of ``sonarsift reproduce``: tables, figures, captions."""
    info = metrics.get("run", {})
    lines = [
        "# sonarsift reproduce",
        "",
        f"Scene `{info.get('scene')}`, seed {info.get('seed')}, preset `{info.get('preset')}`, "
        f"grid {info.get('resolution')} m, {info.get('n_scans')} sonar scans, "
        f"{info.get('n_frames')} stereo frames, survey {info.get('survey_time_s', 0):.0f} s "
        f"simulated; start {info.get('start')}, goal {info.get('goal')}.",
        "",
        f"Fusion rules: {_rules_line(info.get('fusion'))}.",
        "",
        "## Maps against the ground truth",
        "",
        "Scored over the cells each sensor set observed (lower Brier and cross-entropy are "
        "better; higher AUC, balanced accuracy, IoU and coverage are better).",
        "",
    ]
    maps = metrics.get("maps", {})
    lines.append(_table(("variant", *MAP_COLUMNS, "mean m(o,e)", "mean K"),
                        [(k, *(v.get(c) for c in MAP_COLUMNS), v.get("mean_ignorance"),
                          v.get("mean_conflict")) for k, v in maps.items()]))
    vis = metrics.get("maps_visible")
    if vis:
        anchors = metrics.get("visible_anchors", {})
        cells = metrics.get("visible_cells", {})
        lines += ["", "## Maps over the cells a perfect sensor could have seen", "",
                  "Each map scored over the cells a perfect sensor of its kind could have "
                  "observed from the poses driven (sonar: the cones to R_max; SIFT: the "
                  "camera's field of view to its depth limit; fused: either), ray-cast on the "
                  "ground truth; a cell its sensors never updated counts at ½. Anchors over "
                  "the same cells: `uninformed` is the all-½ map, `lidar` an ideal 360-beam "
                  "planar range sensor on the same trajectory mapped the OctoMap way "
                  "(docs/benchmarks.md).", ""]
        cols = ("brier", "cross_entropy", "auc", "balanced_accuracy", "iou_occupied")
        rows = [(k, cells.get(k.split("_", 1)[1]), *(v.get(c) for c in cols))
                for k, v in vis.items()]
        for sensors, per in anchors.items():
            rows += [(f"{name} ({sensors})", cells.get(sensors), *(v.get(c) for c in cols))
                     for name, v in per.items()]
        lines.append(_table(("map", "cells", *cols), rows))
    paper = metrics.get("paper_model")
    if paper:
        run = metrics.get("run", {})
        model = "run"
        fz = run.get("fusion") or {}
        lines += ["", "## The paper's inverse models, side by side", "",
                  "The same survey mapped again with the paper's pipeline (sonar eqs. "
                  "(1)-(3), corrected; the SIFT evidence as the paper assumes it; the T_o rule "
                  "for Bayes and Dempster's rule) instead of the run's (sonar "
                  f"`{run.get('sonar_model')}`, SIFT `{run.get('sift_model')}`, Bayes "
                  f"`{fz.get('bayes', '?')}`, DS `{fz.get('ds', '?')}`); Brier / AUC over each "
                  "map's observed cells and over the visible cells.", ""]
        rows = []
        for k, v in maps.items():
            pv, pvis = paper["maps"].get(k, {}), paper["maps_visible"].get(k, {})
            rv = (metrics.get("maps_visible") or {}).get(k, {})
            rows.append((k, v.get("brier"), pv.get("brier"), rv.get("brier"), pvis.get("brier"),
                         rv.get("auc"), pvis.get("auc")))
        lines.append(_table(("variant", f"Brier {model}", "Brier paper",
                             f"visible Brier {model}", "visible Brier paper",
                             f"visible AUC {model}", "visible AUC paper"), rows))
        lines += ["", "The paper's claims with the paper's models:", ""]
        for text, ok in paper.get("claims", {}).items():
            lines.append(f"- {text}: **{'yes' if ok else 'no'}**")
    rules = metrics.get("fusion_rules")
    if rules:
        lines += ["", "## The fused maps under every fusion rule", "",
                  "The same survey's grids fused by each rule (the table above and the paths "
                  "use the run's rules); docs/model.md states each rule.", ""]
        lines.append(_table(("method", "rule", *MAP_COLUMNS[:-1]),
                            [(method, rule, *(v.get(c) for c in MAP_COLUMNS[:-1]))
                             for method, per in rules.items() for rule, v in per.items()]))
    claim = metrics.get("claims", {})
    if claim:
        lines += ["", "## The paper's claims", ""]
        for text, ok in claim.items():
            lines.append(f"- {text}: **{'yes' if ok else 'no'}**")
    lines += ["", "## Paths planned on the maps, driven in MuJoCo", "",
              "`reached`: the planner reached the goal and the robot driving the path with the "
              "follower got there; `collision`: the robot touched an obstacle in MuJoCo; "
              "`length_ratio`: path length over the A* length on the ground truth.", ""]
    paths = metrics.get("paths", {})
    lines.append(_table(("map", *PATH_COLUMNS),
                        [(k, *(v.get(c) for c in PATH_COLUMNS)) for k, v in paths.items()]))
    lines += ["", "## Figures", ""]
    for key, fname in figures.items():
        cap = captions.get(key, "")
        lines += [f"![{key}]({fname})", "", f"*{key}*: {cap}", ""]
    return "\n".join(lines) + "\n"


def _rules_line(fusion) -> str:
    """Describe the fusion settings of a run (a ``FusionConfig.to_dict`` object) in words."""
    if not isinstance(fusion, dict):
        return "the paper's (t_o, dempster)"
    text = f"Bayes `{fusion.get('bayes')}`, DS `{fusion.get('ds')}`, T_o {fusion.get('t_o')}"
    rel = fusion.get("reliability")
    if isinstance(rel, list | tuple) and len(rel) == 2:
        text += f", reliability sonar {rel[0]}, SIFT {rel[1]}"
    return text


def sweep_report(summary: dict, plots: Sequence[str]) -> str:
    """Build the Markdown summary of ``sonarsift bench``."""
    lines = [
        "# sonarsift bench",
        "",
        f"{summary['n_tasks']} tasks ({summary['n_scenes']} scenes × {summary['n_seeds']} seeds), "
        f"preset `{summary['preset']}`. Means with 95% confidence intervals (t distribution over "
        "scene × seed pairs).",
        "",
    ]
    for metric, table in summary["means"].items():
        lines += [f"### {metric}", ""]
        lines.append(_table(("method", "sensors", "n", "mean", "95% CI low", "95% CI high"),
                            [(r["method"], r["sensors"], r["n"], r["mean"], r["ci_low"],
                              r["ci_high"]) for r in table]))
        lines.append("")
    anchors = summary.get("visible_anchors")
    if anchors:
        lines += ["## Anchors of the visible-cells protocol", "",
                  "`visible_*` metrics score each map over the cells a perfect sensor of its "
                  "kind could have seen from the poses driven; over the same cells the all-½ "
                  "map (`uninformed`) and an ideal 360-beam lidar on the same trajectory "
                  "(`lidar`) score as below (means over tasks).", ""]
        lines.append(_table(("sensors", "anchor", "n", "Brier", "AUC"),
                            [(sensors, name, v.get("n"), v.get("brier"), v.get("auc"))
                             for sensors, per in anchors.items() for name, v in per.items()]))
        lines.append("")
    lines += ["## Paired differences Bayes − DS", "",
              "Same scene, seed and sensors; Wilcoxon signed-rank test (p-value; – where fewer "
              "than 2 pairs or all differences are 0).", ""]
    lines.append(_table(("metric", "sensors", "n", "mean diff", "95% CI low", "95% CI high", "p"),
                        [(r["metric"], r["sensors"], r["n"], r["mean"], r["ci_low"],
                          r["ci_high"], r["p_value"]) for r in summary["paired"]]))
    rules = summary.get("fusion_rules")
    if rules:
        lines += ["", "## The fused maps under every fusion rule", "",
                  f"Rows above: {_rules_line(summary.get('fusion'))}. Here every task's grids "
                  "are fused by each rule (same surveys); `diff` is rule − the paper's rule "
                  "(t_o for Bayes, dempster for DS) on the same task, with a Wilcoxon "
                  "signed-rank p-value.", ""]
        lines.append(_table(("method", "rule", "metric", "n", "mean", "95% CI low",
                             "95% CI high", "diff", "p"),
                            [(r["method"], r["rule"], r["metric"], r["n"], r["mean"],
                              r["ci_low"], r["ci_high"], r["diff"], r["p_value"])
                             for r in rules]))
    lines += ["", "## Plots", ""]
    lines += [f"![{p}]({p})" for p in plots]
    return "\n".join(lines) + "\n"
