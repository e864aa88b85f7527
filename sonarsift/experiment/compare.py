"""``sonarsift compare``: a statistical regression gate between two ``bench`` runs.

Rows of a BASE and a NEW results folder are paired on (scene, seed, method,
sensors); every metric × method × sensor set gets the paired difference
NEW − BASE, a confidence interval, a paired test and a verdict (``better``,
``worse`` or ``no change``, i.e. no detectable change).

Statistics, and why:

- **Test.** Continuous metrics: Wilcoxon signed-rank (:func:`scipy.stats.wilcoxon`)
  on the non-zero differences; exact for up to 50 untied pairs, an exact
  permutation over all sign flips for up to 16 pairs with tied magnitudes,
  the tie-corrected normal approximation beyond. It assumes no distribution
  for the differences, only symmetry under "no change", and one outlier
  task cannot dominate it. Yes/no metrics (``success``, ``collision``, ...):
  the exact two-sided sign (binomial) test on the discordant pairs, the
  tasks where the two runs disagree (McNemar's exact test).
- **Interval.** The mean paired difference with a Student t interval at
  level 1 − alpha. It is deterministic (no resampling seed to pin), has its
  nominal coverage for normal differences at any number of pairs, and at
  the few pairs a CI job affords it is far better calibrated than a
  percentile bootstrap, whose intervals are too narrow below a few dozen
  pairs. For yes/no metrics it is an approximation; the sign test decides.
- **Verdict.** ``worse`` (or ``better``) when the test's p-value is below
  alpha *and* the mean difference points the bad (good) way by at least the
  metric's minimum effect; otherwise ``no change``. The direction of the
  test statistic must agree with the sign of the mean; when one outlier makes
  them disagree the verdict is ``no change`` with a note.

With n pairs that all differ the smallest attainable two-sided p-value of
either test is 2 / 2**n: below 6 pairs no change is detectable at alpha
0.05, which the report says instead of passing silently.
:func:`sign_test_power` and :func:`wilcoxon_power` compute how many paired
tasks a given effect needs.

A results folder is read from its documented layout (``manifest.json`` and
``tasks/*.json``, one file per finished task) by :func:`load_bench`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .survey import METHODS, SENSORS
from .sweep import BENCH_VERSION, task_name

__all__ = [
    "DEFAULT_METRICS",
    "METRIC_INFO",
    "VERDICTS",
    "MetricInfo",
    "check_options",
    "check_task_lists",
    "compare",
    "compare_rows",
    "format_summary",
    "junit_xml",
    "load_bench",
    "markdown_report",
    "mean_ci",
    "pair_rows",
    "pairs_needed",
    "power_table",
    "prepare_outputs",
    "settings_diff",
    "sign_test",
    "sign_test_power",
    "wilcoxon_power",
    "wilcoxon_test",
    "write_outputs",
]


@dataclass(frozen=True)
class MetricInfo:
    """How one bench metric is compared.

    Attributes
    ----------
    higher_is_better : bool
        Direction of improvement.
    binary : bool
        A yes/no metric (compared with the sign test on discordant pairs).
    """

    higher_is_better: bool
    binary: bool = False


#: Every metric of a bench row that can be compared (``status`` is categorical:
#: compare ``success`` or ``plan_reached`` instead).
METRIC_INFO: dict[str, MetricInfo] = {
    "brier": MetricInfo(higher_is_better=False),
    "cross_entropy": MetricInfo(higher_is_better=False),
    "auc": MetricInfo(higher_is_better=True),
    "balanced_accuracy": MetricInfo(higher_is_better=True),
    "iou_occupied": MetricInfo(higher_is_better=True),
    "coverage": MetricInfo(higher_is_better=True),
    "mean_ignorance": MetricInfo(higher_is_better=False),
    "mean_conflict": MetricInfo(higher_is_better=False),
    "success": MetricInfo(higher_is_better=True, binary=True),
    "plan_reached": MetricInfo(higher_is_better=True, binary=True),
    "drive_reached": MetricInfo(higher_is_better=True, binary=True),
    "collision": MetricInfo(higher_is_better=False, binary=True),
    "length_m": MetricInfo(higher_is_better=False),
    "length_ratio": MetricInfo(higher_is_better=False),
    "min_clearance_m": MetricInfo(higher_is_better=True),
    "planning_time_s": MetricInfo(higher_is_better=False),
    "unknown_share": MetricInfo(higher_is_better=False),
    "closed_success": MetricInfo(higher_is_better=True, binary=True),
    "closed_collision": MetricInfo(higher_is_better=False, binary=True),
    "closed_time_s": MetricInfo(higher_is_better=False),
    "visible_brier": MetricInfo(higher_is_better=False),
    "visible_cross_entropy": MetricInfo(higher_is_better=False),
    "visible_auc": MetricInfo(higher_is_better=True),
    "visible_balanced_accuracy": MetricInfo(higher_is_better=True),
    "visible_iou_occupied": MetricInfo(higher_is_better=True),
}

#: Compared when ``--metric`` is not given: the map metrics and the yes/no
#: outcomes. Path shape (length, clearance) is only meaningful next to success,
#: and planning time depends on the machine, so those are compared on request.
DEFAULT_METRICS = ("brier", "cross_entropy", "auc", "balanced_accuracy", "iou_occupied",
                   "coverage", "success", "collision", "closed_success", "closed_collision",
                   "visible_brier", "visible_auc")

VERDICTS = ("better", "worse", "no change")

#: Up to this many non-zero differences with tied magnitudes the Wilcoxon
#: p-value is the exact permutation over all 2**n sign flips.
_EXACT_PERMUTATION_MAX = 16
_KEYS = ("scene", "seed", "method", "sensors")


# --- reading results folders ---------------------------------------------


def _read_json(path: str, what: str):
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise ValueError(f"cannot read {what} {path}: {reason}") from None


def _check_row(row, where: str) -> tuple:
    if not isinstance(row, dict):
        raise ValueError(f"{where}: a row is not an object")
    for k in ("scene", "seed"):
        if not isinstance(row.get(k), int | np.integer) or isinstance(row.get(k), bool):
            raise ValueError(f"{where}: row has no whole-number {k!r}")
    for k in ("method", "sensors"):
        if not isinstance(row.get(k), str) or not row[k]:
            raise ValueError(f"{where}: row has no {k!r} name")
    for metric in METRIC_INFO:
        v = row.get(metric)
        # Rows fresh from a run may hold numpy scalars; rows read from JSON never do.
        if v is not None and not isinstance(v, int | float | np.integer | np.floating | np.bool_):
            raise ValueError(f"{where}: {metric} of {row['method']}/{row['sensors']} is "
                             f"{v!r}, not a number")
    return tuple(row[k] for k in _KEYS)


def load_bench(folder: str | os.PathLike) -> dict:
    """Read a ``bench`` results folder: its manifest and every finished task's rows.

    Parameters
    ----------
    folder : path
        A folder written by ``sonarsift bench`` (``manifest.json`` and
        ``tasks/*.json``; the summaries and plots are not needed).

    Returns
    -------
    dict
        ``folder``, ``settings`` (the manifest's), ``tasks`` (sorted
        ``(scene, seed)`` pairs) and ``rows`` (every row of every task file).

    Raises
    ------
    ValueError
        If the folder, its manifest or a task file is missing, unreadable,
        from another bench format version, or holds malformed rows.
    """
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise ValueError(f"{folder!r} is not a folder (expected a sonarsift bench results "
                         "folder)")
    manifest_path = os.path.join(folder, "manifest.json")
    if not os.path.isfile(manifest_path):
        raise ValueError(f"{folder!r} holds no manifest.json: not a sonarsift bench results "
                         "folder")
    manifest = _read_json(manifest_path, "bench manifest")
    if not isinstance(manifest, dict) or manifest.get("format") != "sonarsift-bench":
        raise ValueError(f"{manifest_path} is not a sonarsift bench manifest")
    if manifest.get("version") != BENCH_VERSION:
        raise ValueError(f"{folder!r} was written by bench format version "
                         f"{manifest.get('version')!r}; this sonarsift reads version "
                         f"{BENCH_VERSION}")
    tdir = os.path.join(folder, "tasks")
    names = sorted(n for n in os.listdir(tdir) if n.endswith(".json")
                   and not n.startswith(".")) if os.path.isdir(tdir) else []
    if not names:
        raise ValueError(f"{folder!r} holds no finished tasks (tasks/*.json)")
    rows, seen = [], {}
    for name in names:
        path = os.path.join(tdir, name)
        data = _read_json(path, "bench task file")
        if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
            raise ValueError(f"{path} is not a bench task file (no 'rows' list)")
        if data.get("version") != BENCH_VERSION:
            raise ValueError(f"{path} is from bench format version {data.get('version')!r}, "
                             f"not {BENCH_VERSION}")
        for row in data["rows"]:
            key = _check_row(row, path)
            if key in seen:
                raise ValueError(f"{path}: scene {key[0]} seed {key[1]} {key[2]}/{key[3]} "
                                 f"is also in {seen[key]}")
            seen[key] = path
            rows.append(row)
    return {"folder": folder, "settings": manifest.get("settings"),
            "tasks": sorted({(r["scene"], r["seed"]) for r in rows}), "rows": rows}


def settings_diff(base, new, prefix: str = "") -> list[str]:
    """Lines ``key: BASE -> NEW`` for every setting that differs (nested keys joined by dots)."""
    if isinstance(base, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(base) | set(new), key=str):
            out += settings_diff(base.get(k), new.get(k), f"{prefix}{k}.")
        return out
    if base == new:
        return []
    return [f"{prefix.rstrip('.')}: {base!r} -> {new!r}"]


def _listing(items: Sequence[str], limit: int = 6) -> str:
    shown = ", ".join(items[:limit])
    return shown + (f" and {len(items) - limit} more" if len(items) > limit else "")


def check_task_lists(base_tasks: Iterable[tuple[int, int]], new_tasks: Iterable[tuple[int, int]],
                     names: tuple[str, str] = ("BASE", "NEW")) -> None:
    """Refuse two runs whose (scene, seed) task lists differ, naming the tasks that differ.

    Raises
    ------
    ValueError
        Listing the tasks only in one run and only in the other.
    """
    base, new = set(base_tasks), set(new_tasks)
    if base == new:
        return
    only_b = [task_name(*t) for t in sorted(base - new)]
    only_n = [task_name(*t) for t in sorted(new - base)]
    parts = []
    if only_b:
        parts.append(f"{len(only_b)} only in {names[0]} ({_listing(only_b)})")
    if only_n:
        parts.append(f"{len(only_n)} only in {names[1]} ({_listing(only_n)})")
    raise ValueError(f"the runs' task lists differ: {'; '.join(parts)}; compare runs of the "
                     "same --scenes and --seeds")


def _index(rows: Sequence[dict], name: str) -> dict[tuple, dict]:
    out: dict[tuple, dict] = {}
    for row in rows:
        key = _check_row(row, name)
        if key in out:
            raise ValueError(f"{name}: scene {key[0]} seed {key[1]} {key[2]}/{key[3]} appears "
                             "twice")
        out[key] = row
    return out


def pair_rows(base_rows: Sequence[dict], new_rows: Sequence[dict],
              names: tuple[str, str] = ("BASE", "NEW")) -> list[tuple[dict, dict]]:
    """Pair the rows of two runs on (scene, seed, method, sensors).

    Returns
    -------
    list of (dict, dict)
        ``(base_row, new_row)`` sorted by scene, seed, method, sensors.

    Raises
    ------
    ValueError
        If a key appears twice in one run, or the task lists or the variants
        of the two runs differ (naming what differs).
    """
    b, n = _index(base_rows, names[0]), _index(new_rows, names[1])
    check_task_lists({k[:2] for k in b}, {k[:2] for k in n}, names)
    if b.keys() != n.keys():
        fmt = [f"{k[2]}/{k[3]}" for k in sorted(b.keys() ^ n.keys())]
        raise ValueError(f"the runs' variants differ: {_listing(sorted(set(fmt)))} appear in "
                         "only one of them")
    return [(b[k], n[k]) for k in sorted(b)]


# --- statistics -----------------------------------------------------------


def _nonzero(diffs) -> np.ndarray:
    d = np.asarray(diffs, dtype=float).ravel()
    if not np.all(np.isfinite(d)):
        raise ValueError("paired differences must be finite")
    return d[d != 0]


def sign_test(diffs) -> float:
    """Exact two-sided sign test of paired differences: a binomial test on the non-zero ones.

    For yes/no outcomes the non-zero differences are the discordant pairs
    (McNemar's exact test). Returns 1.0 when every difference is zero.
    """
    from scipy import stats

    d = _nonzero(diffs)
    if d.size == 0:
        return 1.0
    return float(stats.binomtest(int((d > 0).sum()), int(d.size), 0.5).pvalue)


def wilcoxon_test(diffs) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired differences, zeros dropped.

    Exact for up to 50 untied non-zero differences; with tied magnitudes
    the exact permutation over every sign flip up to 16 differences, the
    tie-corrected normal approximation beyond. Returns 1.0 when every
    difference is zero (no test, no warning).
    """
    from scipy import stats

    d = _nonzero(diffs)
    if d.size == 0:
        return 1.0
    tied = np.unique(np.abs(d)).size < d.size
    if not tied:
        method = "exact" if d.size <= 50 else "approx"
    elif d.size <= _EXACT_PERMUTATION_MAX:
        method = stats.PermutationMethod(n_resamples=2 ** int(d.size))
    else:
        method = "approx"
    return float(stats.wilcoxon(d, method=method).pvalue)


def _direction(diffs, binary: bool) -> int:
    """Sign of the test statistic: positives minus negatives (sign test) or signed ranks."""
    from scipy import stats

    d = _nonzero(diffs)
    if d.size == 0:
        return 0
    if binary:
        return int(np.sign((d > 0).sum() - (d < 0).sum()))
    return int(np.sign(np.sum(np.sign(d) * stats.rankdata(np.abs(d)))))


def mean_ci(diffs, alpha: float = 0.05) -> tuple[float, float, float]:
    """Mean of paired differences and its Student t interval at level 1 − ``alpha``.

    NaN for no differences; the interval is NaN for one; a constant sample
    (e.g. all zero) gives a zero-width interval at its value.
    """
    from scipy import stats

    d = np.asarray(diffs, dtype=float).ravel()
    if d.size == 0:
        return float("nan"), float("nan"), float("nan")
    mean = float(d.mean())
    if d.size < 2:
        return mean, float("nan"), float("nan")
    spread = float(np.ptp(d))
    sem = float(d.std(ddof=1) / math.sqrt(d.size)) if spread > 0 else 0.0
    h = float(stats.t.ppf(1.0 - alpha / 2.0, d.size - 1)) * sem
    return mean, mean - h, mean + h


def _min_p(n_nonzero: int) -> float:
    """Smallest two-sided p-value either test can give with this many non-zero differences."""
    return min(1.0, 2.0 / 2.0 ** n_nonzero)


# --- options --------------------------------------------------------------


def _parse_metrics(metrics) -> tuple[str, ...]:
    if metrics is None:
        return DEFAULT_METRICS
    items = metrics.split(",") if isinstance(metrics, str) else list(metrics)
    items = [str(m).strip() for m in items]
    if not items or any(not m for m in items):
        raise ValueError(f"--metric needs a comma-separated list of metrics, got {metrics!r}")
    for m in items:
        if m == "status":
            raise ValueError("--metric status is categorical and cannot be compared; use "
                             "success or plan_reached")
        if m not in METRIC_INFO:
            raise ValueError(f"--metric: unknown metric {m!r}; choose from "
                             f"{', '.join(METRIC_INFO)}")
    return tuple(dict.fromkeys(items))


def _effect(text, what: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"--min-effect {what} must be a number, got {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"--min-effect {what} must be a finite number >= 0, got {text!r}")
    return v


def _parse_min_effect(min_effect, metrics: Sequence[str]) -> dict[str, float]:
    if min_effect is None:
        return dict.fromkeys(metrics, 0.0)
    if isinstance(min_effect, int | float) and not isinstance(min_effect, bool):
        v = _effect(min_effect, "")
        return dict.fromkeys(metrics, v)
    if isinstance(min_effect, Mapping):
        items = [(str(k), v) for k, v in min_effect.items()]
    elif isinstance(min_effect, str):
        items = []
        for part in min_effect.split(","):
            key, sep, val = part.partition("=")
            items.append((key.strip(), val) if sep else (None, key))
    else:
        raise ValueError(f"--min-effect must be a number or METRIC=VALUE pairs, got "
                         f"{min_effect!r}")
    default, per = 0.0, {}
    bare = [v for k, v in items if k is None]
    if len(bare) > 1:
        raise ValueError(f"--min-effect takes at most one value for all metrics, got "
                         f"{min_effect!r}")
    if bare:
        default = _effect(bare[0].strip(), "")
    for key, val in items:
        if key is None:
            continue
        if key not in metrics:
            raise ValueError(f"--min-effect names {key!r}, which is not compared (metrics: "
                             f"{', '.join(metrics)})")
        per[key] = _effect(val.strip() if isinstance(val, str) else val, f"for {key}")
    return {m: per.get(m, default) for m in metrics}


def check_options(metrics=None, alpha: float = 0.05, min_effect=None,
                  adjust: str = "none") -> dict:
    """Validate and normalise the comparison's options.

    Parameters
    ----------
    metrics : str or sequence of str, optional
        Metrics to compare (a comma-separated string or names); default
        :data:`DEFAULT_METRICS`.
    alpha : float
        Significance level of each test, in (0, 1); the CIs are at 1 − alpha.
    min_effect : float, str or mapping, optional
        Smallest mean difference (in the metric's units, a share of tasks for
        yes/no metrics) that counts as a change: one value for every metric,
        ``{metric: value}``, or a string such as ``"0.01"``,
        ``"brier=0.005,success=0.25"`` or ``"0.01,success=0.25"`` (a bare
        value is the default of the metrics not named). Default 0.
    adjust : {"none", "bh"}
        ``bh``: Benjamini-Hochberg adjusted p-values over all the checks
        (false discovery rate) decide the verdicts.

    Returns
    -------
    dict
        ``metrics`` (tuple), ``alpha``, ``min_effect`` (a value per metric), ``adjust``.

    Raises
    ------
    ValueError
        Naming the bad option.
    """
    names = _parse_metrics(metrics)
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise ValueError(f"--alpha must be a number, got {alpha!r}") from None
    if not 0.0 < a < 1.0:
        raise ValueError(f"--alpha must be between 0 and 1, got {alpha!r}")
    if adjust not in ("none", "bh"):
        raise ValueError(f"--adjust must be none or bh, got {adjust!r}")
    return {"metrics": names, "alpha": a, "min_effect": _parse_min_effect(min_effect, names),
            "adjust": adjust}


# --- the comparison -------------------------------------------------------


def _value(row: dict, metric: str, binary: bool, where: str) -> float:
    v = row.get(metric)
    if v is None:
        return float("nan")
    v = float(v)
    if binary and math.isfinite(v) and v not in (0.0, 1.0):
        raise ValueError(f"{where}: yes/no metric {metric} of scene {row['scene']} seed "
                         f"{row['seed']} {row['method']}/{row['sensors']} is {v}, not 0 or 1")
    return v


def _variants(pairs) -> list[tuple[str, str]]:
    found = {(b["method"], b["sensors"]) for b, _ in pairs}
    m_ord = {m: i for i, m in enumerate(METHODS)}
    s_ord = {s: i for i, s in enumerate(SENSORS)}
    return sorted(found, key=lambda v: (m_ord.get(v[0], len(m_ord)), v[0],
                                        s_ord.get(v[1], len(s_ord)), v[1]))


def _verdict(mean: float, p: float, direction: int, *, alpha: float, min_effect: float,
             higher_is_better: bool) -> tuple[str, str]:
    if not p < alpha or mean == 0 or not math.isfinite(mean):
        return "no change", ""
    if direction != int(np.sign(mean)):
        return "no change", "the test and the mean difference disagree in direction"
    if abs(mean) < min_effect:
        return "no change", f"significant, but smaller than the minimum effect {min_effect:g}"
    good = mean > 0 if higher_is_better else mean < 0
    return ("better" if good else "worse"), ""


def compare_rows(base_rows: Sequence[dict], new_rows: Sequence[dict], *, metrics=None,
                 alpha: float = 0.05, min_effect=None, adjust: str = "none",
                 names: tuple[str, str] = ("BASE", "NEW")) -> dict:
    """Compare two runs' rows: per metric × method × sensors a paired test and a verdict.

    Parameters
    ----------
    base_rows, new_rows : sequence of dict
        Bench rows (``scene``, ``seed``, ``method``, ``sensors`` and the metrics).
    metrics, alpha, min_effect, adjust
        As :func:`check_options`.
    names : (str, str)
        How BASE and NEW are named in messages.

    Returns
    -------
    dict
        ``base``, ``new`` (the names), ``n_tasks``, the options, ``checks``
        (one dict per metric × variant: ``metric``, ``method``, ``sensors``,
        ``test``, ``n_pairs``, ``n_dropped`` (a value undefined in either
        run), ``n_nonzero``, ``base_mean``, ``new_mean``, ``mean_diff``,
        ``ci_low``, ``ci_high``, ``p_value``, ``p_adjusted``, ``min_p``,
        ``min_effect``, ``verdict``, ``skipped``, ``note``, and the paired
        values ``base_values``, ``new_values``), the counts ``n_worse``,
        ``n_better``, ``n_no_change``, ``n_skipped``, and ``regressed``.

    Raises
    ------
    ValueError
        For a bad option, malformed rows, or runs whose tasks or variants differ.
    """
    opts = check_options(metrics, alpha, min_effect, adjust)
    pairs = pair_rows(base_rows, new_rows, names)
    a = opts["alpha"]
    checks = []
    for metric in opts["metrics"]:
        info = METRIC_INFO[metric]
        for method, sensors in _variants(pairs):
            bv, nv, dropped, only = [], [], 0, [0, 0]
            for b, n in pairs:
                if (b["method"], b["sensors"]) != (method, sensors):
                    continue
                x = _value(b, metric, info.binary, names[0])
                y = _value(n, metric, info.binary, names[1])
                if math.isfinite(x) and math.isfinite(y):
                    bv.append(x)
                    nv.append(y)
                else:
                    dropped += 1
                    only[0] += math.isfinite(x)
                    only[1] += math.isfinite(y)
            d = np.asarray(nv, dtype=float) - np.asarray(bv, dtype=float)
            mean, lo, hi = mean_ci(d, a)
            p = sign_test(d) if info.binary else wilcoxon_test(d)
            n_nz = int(np.count_nonzero(d))
            notes = []
            if only[0] or only[1]:
                notes.append(f"defined in {names[0]} only for {only[0]} and in {names[1]} only "
                             f"for {only[1]} tasks")
            checks.append({
                "metric": metric, "method": method, "sensors": sensors,
                "test": "sign" if info.binary else "wilcoxon",
                "higher_is_better": info.higher_is_better, "n_pairs": int(d.size),
                "n_dropped": dropped, "n_nonzero": n_nz,
                "base_mean": float(np.mean(bv)) if bv else float("nan"),
                "new_mean": float(np.mean(nv)) if nv else float("nan"),
                "mean_diff": mean, "ci_low": lo, "ci_high": hi, "p_value": p,
                "min_p": _min_p(n_nz), "min_effect": opts["min_effect"][metric],
                "direction": _direction(d, info.binary), "skipped": d.size == 0,
                "notes": notes, "base_values": bv, "new_values": nv,
            })
    tested = [c for c in checks if not c["skipped"]]
    if opts["adjust"] == "bh" and tested:
        from scipy import stats

        adjusted = stats.false_discovery_control([c["p_value"] for c in tested], method="bh")
        for c, q in zip(tested, adjusted, strict=True):
            c["p_adjusted"] = float(q)
    for c in checks:
        c.setdefault("p_adjusted", c["p_value"])
        if c["skipped"]:
            c["verdict"] = "no change"
            c["notes"].insert(0, "no task has this metric defined in both runs")
        else:
            c["verdict"], note = _verdict(c["mean_diff"], c["p_adjusted"], c["direction"],
                                          alpha=a, min_effect=c["min_effect"],
                                          higher_is_better=c["higher_is_better"])
            if note:
                c["notes"].append(note)
            if c["n_nonzero"] and c["min_p"] >= a and c["verdict"] == "no change":
                c["notes"].append(f"{c['n_nonzero']} differing pairs cannot reach p < {a:g} "
                                  f"(smallest possible p {c['min_p']:.3g})")
        c["note"] = "; ".join(c.pop("notes"))
    counts = {v: sum(c["verdict"] == v for c in checks) for v in VERDICTS}
    n_tasks = len({(b["scene"], b["seed"]) for b, _ in pairs})
    return {"base": names[0], "new": names[1], "n_tasks": n_tasks, **opts,
            "checks": checks, "n_worse": counts["worse"], "n_better": counts["better"],
            "n_no_change": counts["no change"],
            "n_skipped": sum(c["skipped"] for c in checks),
            "min_p_tasks": _min_p(n_tasks), "regressed": counts["worse"] > 0,
            "settings_diff": []}


# --- reports --------------------------------------------------------------


def _g(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{digits}g}"


def _signed(v) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    return "0" if v == 0 else f"{v:+.3g}"


def _ci(c: dict) -> str:
    return f"[{_signed(c['ci_low'])}, {_signed(c['ci_high'])}]" if math.isfinite(
        c["ci_low"]) else "–"


def _check_line(c: dict, alpha: float) -> str:
    what = "higher" if c["higher_is_better"] else "lower"
    p = f"{c['test']} p={_g(c['p_value'])}"
    if c["p_adjusted"] != c["p_value"]:
        p += f" (BH-adjusted {_g(c['p_adjusted'])})"
    line = (f"{c['metric']} {c['method']}/{c['sensors']}: {c['verdict']} ({what} is better); "
            f"NEW - BASE {_signed(c['mean_diff'])}, {100 * (1 - alpha):g}% CI {_ci(c)}, "
            f"n={c['n_pairs']}, {p}")
    return line + (f"; {c['note']}" if c["note"] else "")


def format_summary(result: dict) -> str:
    """Terminal summary: settings that differ, each better/worse check, the counts, notes."""
    a = result["alpha"]
    checks = result["checks"]
    lines = [f"compare {result['new']} against {result['base']}: {result['n_tasks']} paired "
             f"tasks, {len(checks)} checks ({len(result['metrics'])} metrics x "
             f"{len(checks) // max(1, len(result['metrics']))} variants), alpha {a:g}"
             + (", Benjamini-Hochberg adjusted" if result["adjust"] == "bh" else "")]
    lines += [f"  setting differs: {s}" for s in result.get("settings_diff", [])]
    for verdict in ("worse", "better"):
        lines += [f"  {_check_line(c, a)}" for c in checks if c["verdict"] == verdict]
    lines.append(f"{result['n_worse']} worse, {result['n_better']} better, "
                 f"{result['n_no_change']} no detectable change"
                 + (f" ({result['n_skipped']} without paired values)"
                    if result["n_skipped"] else "")
                 + ("; REGRESSION" if result["regressed"] else ""))
    if result["min_p_tasks"] >= a:
        lines.append(f"warning: with {result['n_tasks']} paired tasks the smallest possible "
                     f"p-value is {result['min_p_tasks']:.3g} >= alpha {a:g}, so no change can "
                     "be detected; run more scenes or seeds (at least 6 at alpha 0.05)")
    return "\n".join(lines)


def junit_xml(result: dict) -> bytes:
    """JUnit XML: one ``<testcase>`` per check, a ``<failure>`` per regression.

    Checks without paired values are ``<skipped>``; ``errors`` is always 0
    (an error stops the comparison before any report is written).
    """
    import xml.etree.ElementTree as ET

    checks = result["checks"]
    counts = {"tests": str(len(checks)), "failures": str(result["n_worse"]), "errors": "0",
              "skipped": str(result["n_skipped"])}
    root = ET.Element("testsuites", {"name": "sonarsift compare", **counts})
    suite = ET.SubElement(root, "testsuite", {"name": "sonarsift compare", **counts,
                                              "time": "0"})
    props = ET.SubElement(suite, "properties")
    for key in ("base", "new", "n_tasks", "alpha", "adjust"):
        ET.SubElement(props, "property", name=key, value=str(result[key]))
    for c in checks:
        tc = ET.SubElement(suite, "testcase", classname=f"sonarsift.compare.{c['metric']}",
                           name=f"{c['metric']}[{c['method']}/{c['sensors']}]", time="0")
        line = _check_line(c, result["alpha"])
        if c["verdict"] == "worse":
            fail = ET.SubElement(tc, "failure", type="regression",
                                 message=f"{c['metric']} got worse for {c['method']}/"
                                         f"{c['sensors']}")
            fail.text = line
        elif c["skipped"]:
            ET.SubElement(tc, "skipped", message=c["note"])
        ET.SubElement(tc, "system-out").text = line
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def markdown_report(result: dict, plots: Mapping[str, str] | None = None) -> str:
    """Markdown summary for a review: verdict counts, regressions, the full table, plots.

    ``plots`` maps a metric to its figure's file name (relative to the report).
    """
    a = result["alpha"]
    level = f"{100 * (1 - a):g}%"
    status = "**regression**" if result["regressed"] else "no regression"
    lines = ["# sonarsift compare", "",
             f"NEW `{result['new']}` against BASE `{result['base']}`: {result['n_tasks']} paired "
             f"tasks (scene × seed), alpha {a:g}"
             + (" (Benjamini-Hochberg adjusted p-values)" if result["adjust"] == "bh" else "")
             + f". Result: {status}: {result['n_worse']} worse, {result['n_better']} better, "
             f"{result['n_no_change']} no detectable change.", ""]
    if result.get("settings_diff"):
        lines += ["Settings that differ:", ""]
        lines += [f"- `{s}`" for s in result["settings_diff"]]
        lines.append("")
    if result["min_p_tasks"] >= a:
        lines += [f"> With {result['n_tasks']} paired tasks the smallest possible p-value is "
                  f"{result['min_p_tasks']:.3g}, not below alpha: no change can be detected.",
                  ""]
    lines += [f"Differences are NEW − BASE on the same scene, seed, method and sensors; the "
              f"interval is the {level} Student t interval of the mean difference; `wilcoxon` is "
              "the Wilcoxon signed-rank test, `sign` the exact sign test on the tasks where the "
              "runs disagree. A change counts only when p < alpha and the mean difference is at "
              "least the metric's minimum effect.", ""]
    header = ("verdict", "metric", "method", "sensors", "better", "n", "BASE mean", "NEW mean",
              "NEW − BASE", f"{level} CI", "test", "p", "min effect", "note")

    def row(c):
        return (f"**{c['verdict']}**" if c["verdict"] != "no change" else c["verdict"],
                c["metric"], c["method"], c["sensors"],
                "higher" if c["higher_is_better"] else "lower", str(c["n_pairs"]),
                _g(c["base_mean"]), _g(c["new_mean"]), _signed(c["mean_diff"]), _ci(c),
                c["test"], _g(c["p_adjusted"]), _g(c["min_effect"]),
                c["note"].replace("|", "/"))

    def table(rows):
        out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        return out + ["| " + " | ".join(row(c)) + " |" for c in rows]

    changed = [c for c in result["checks"] if c["verdict"] != "no change"]
    if changed:
        lines += ["## Changes", "", *table(changed), ""]
    lines += ["## Every check", "", *table(result["checks"]), ""]
    if plots:
        lines += ["## Plots", "", "Left: NEW against BASE per task (yes/no metrics: the share "
                  "of tasks in each run). Right: the paired differences per variant with their "
                  f"mean and {level} interval; the shaded band is the minimum effect.", ""]
        for metric, fname in plots.items():
            lines += [f"![{metric}]({fname})", ""]
    return "\n".join(lines) + "\n"


def prepare_outputs(junit: str | os.PathLike | None = None,
                    markdown: str | os.PathLike | None = None) -> None:
    """Check (before any work) that the report files can be written; create their folders.

    Raises
    ------
    ValueError, OSError
        Naming the path that cannot be written.
    """
    from .report import check_writable

    for flag, path in (("--junit", junit), ("--markdown", markdown)):
        if path is None:
            continue
        path = os.fspath(path)
        if not path or os.path.isdir(path):
            raise ValueError(f"{flag} must name a file, got {path!r}")
        check_writable(os.path.dirname(os.path.abspath(path)))


def write_outputs(result: dict, *, junit: str | os.PathLike | None = None,
                  markdown: str | os.PathLike | None = None) -> dict[str, str]:
    """Write the JUnit file and the Markdown report with its plots (next to it).

    Returns
    -------
    dict
        ``{metric: plot path}`` of the plots written.
    """
    from ..fusion.atomic import atomic_write

    prepare_outputs(junit, markdown)
    written: dict[str, str] = {}
    if junit is not None:
        atomic_write(junit, junit_xml(result))
    if markdown is not None:
        from . import figures

        markdown = os.fspath(markdown)
        folder = os.path.dirname(os.path.abspath(markdown))
        stem = os.path.splitext(os.path.basename(markdown))[0]
        names = {}
        for metric in result["metrics"]:
            checks = [c for c in result["checks"] if c["metric"] == metric]
            fname = f"{stem}_{metric}.png"
            path = os.path.join(folder, fname)
            figures.plot_paired_differences(
                path, metric,
                [{"label": f"{c['method']}\n{c['sensors']}", "base": c["base_values"],
                  "new": c["new_values"], "mean": c["mean_diff"], "ci_low": c["ci_low"],
                  "ci_high": c["ci_high"], "verdict": c["verdict"]} for c in checks],
                binary=METRIC_INFO[metric].binary,
                higher_is_better=METRIC_INFO[metric].higher_is_better,
                min_effect=result["min_effect"][metric])
            names[metric] = fname
            written[metric] = path
        atomic_write(markdown, markdown_report(result, names))
    return written


def compare(base: str | os.PathLike | Mapping, new: str | os.PathLike | Mapping, *,
            metrics=None, alpha: float = 0.05, min_effect=None, adjust: str = "none",
            junit: str | os.PathLike | None = None,
            markdown: str | os.PathLike | None = None) -> dict:
    """Compare two bench results folders and write the requested reports.

    Parameters
    ----------
    base, new : path or dict
        ``bench`` results folders, or what :func:`load_bench` returned for
        them (``folder``, ``settings``, ``rows``).
    metrics, alpha, min_effect, adjust
        As :func:`check_options`.
    junit, markdown : path, optional
        JUnit XML file; Markdown report (its plots go next to it as
        ``{stem}_{metric}.png``).

    Returns
    -------
    dict
        :func:`compare_rows`'s result with ``settings_diff`` (manifest
        settings that differ). ``result["regressed"]`` is the gate.
    """
    check_options(metrics, alpha, min_effect, adjust)
    prepare_outputs(junit, markdown)
    b = base if isinstance(base, Mapping) else load_bench(base)
    n = new if isinstance(new, Mapping) else load_bench(new)
    result = compare_rows(b["rows"], n["rows"], metrics=metrics, alpha=alpha,
                          min_effect=min_effect, adjust=adjust,
                          names=(b["folder"], n["folder"]))
    result["settings_diff"] = settings_diff(b["settings"], n["settings"])
    write_outputs(result, junit=junit, markdown=markdown)
    return result


# --- power ----------------------------------------------------------------


def sign_test_power(n_tasks: int, p_worse: float, p_better: float = 0.0, *,
                    alpha: float = 0.05) -> float:
    """Return the exact chance that the sign test over ``n_tasks`` paired tasks finds "worse".

    Each task independently goes worse with probability ``p_worse``, better
    with ``p_better``, and ties otherwise; the verdict needs the two-sided
    p-value below ``alpha`` with more worse than better tasks.
    """
    from scipy import stats

    if n_tasks < 0 or not (0 <= p_worse and 0 <= p_better and p_worse + p_better <= 1):
        raise ValueError("need n_tasks >= 0 and probabilities p_worse, p_better >= 0 summing "
                         "to at most 1")
    # scipy's binomial overflows for probabilities near the smallest float; a
    # probability this small changes the power by less than itself.
    p_worse, p_better = (0.0 if v < 1e-200 else float(v) for v in (p_worse, p_better))
    f = p_worse + p_better
    if f == 0:
        return 0.0
    q = p_worse / f
    q = 0.0 if q < 1e-200 else q
    power = 0.0
    for n_disc in range(1, n_tasks + 1):
        k = np.arange(n_disc + 1)
        p = np.minimum(1.0, 2.0 * stats.binom.cdf(np.minimum(k, n_disc - k), n_disc, 0.5))
        region = (p < alpha) & (k > n_disc - k)
        if region.any():
            power += float(stats.binom.pmf(n_disc, n_tasks, f)
                           * stats.binom.pmf(k[region], n_disc, q).sum())
    return power


def wilcoxon_power(n_pairs: int, effect_size: float, *, alpha: float = 0.05,
                   reps: int = 2000, seed: int = 0) -> float:
    """Estimate by simulation the chance that the Wilcoxon test over ``n_pairs`` finds "worse".

    The paired differences are normal with mean ``effect_size`` and standard
    deviation 1 (a standardised effect in the bad direction), drawn from
    ``numpy.random.default_rng(seed)``; the verdict needs p < ``alpha`` with a
    positive signed-rank sum.
    """
    from scipy import stats

    if n_pairs < 1 or reps < 1:
        raise ValueError("need n_pairs >= 1 and reps >= 1")
    if _min_p(n_pairs) >= alpha:
        return 0.0
    d = np.random.default_rng(seed).standard_normal((reps, n_pairs)) + effect_size
    p = stats.wilcoxon(d, axis=1, method="exact" if n_pairs <= 50 else "approx").pvalue
    signed = np.sum(np.sign(d) * stats.rankdata(np.abs(d), axis=1), axis=1)
    return float(np.mean((p < alpha) & (signed > 0)))


def pairs_needed(test: str, *, alpha: float = 0.05, power: float = 0.8, n_max: int = 400,
                 p_worse: float = 0.0, p_better: float = 0.0, effect_size: float = 0.0,
                 reps: int = 2000, seed: int = 0) -> int | None:
    """Smallest number of paired tasks whose power reaches ``power`` (None if above ``n_max``).

    ``test="sign"`` uses :func:`sign_test_power` (``p_worse``, ``p_better``);
    ``test="wilcoxon"`` uses :func:`wilcoxon_power` (``effect_size``). The
    exact sign test's power is not monotone in n (discreteness); this is the
    first n that reaches it.
    """
    if test not in ("sign", "wilcoxon"):
        raise ValueError(f"test must be sign or wilcoxon, got {test!r}")
    for n in range(1, n_max + 1):
        if test == "sign":
            pw = sign_test_power(n, p_worse, p_better, alpha=alpha)
        else:
            pw = wilcoxon_power(n, effect_size, alpha=alpha, reps=reps, seed=seed)
        if pw >= power:
            return n
    return None


def _noether(effect_size: float, alpha: float, power: float) -> int:
    """Noether's normal approximation of the Wilcoxon signed-rank test's sample size."""
    from scipy import stats

    pp = stats.norm.cdf(math.sqrt(2.0) * effect_size)
    z = stats.norm.ppf(1 - alpha / 2) + stats.norm.ppf(power)
    return math.ceil(z * z / (3.0 * (pp - 0.5) ** 2))


def power_table(*, alpha: float = 0.05, power: float = 0.8, reps: int = 2000,
                seed: int = 0) -> str:
    """Markdown tables of the paired tasks needed to detect an effect, per test."""
    lines = [f"Sign test (yes/no metrics), exact, alpha {alpha:g}, power {power:g}:", "",
             "| tasks that flip | of the flips, worse | tasks needed |", "|---|---|---|"]
    for flip in (1.0, 0.5, 0.25):
        for q in (1.0, 0.9, 0.75):
            n = pairs_needed("sign", alpha=alpha, power=power, p_worse=flip * q,
                             p_better=flip * (1 - q))
            lines.append(f"| {flip:.0%} | {q:.0%} | {n if n else '> 400'} |")
    lines += ["", f"Wilcoxon signed-rank (continuous metrics), alpha {alpha:g}, power {power:g}, "
              f"normal differences; simulated ({reps} draws per n, seed {seed}) and Noether's "
              "normal approximation:", "",
              "| effect (mean / sd of the differences) | pairs needed (simulated) | "
              "Noether |", "|---|---|---|"]
    for eff in (0.5, 0.8, 1.0, 1.5, 2.0, 3.0):
        n = pairs_needed("wilcoxon", alpha=alpha, power=power, effect_size=eff, reps=reps,
                         seed=seed)
        lines.append(f"| {eff:g} | {n if n else '> 400'} | {_noether(eff, alpha, power)} |")
    return "\n".join(lines) + "\n"
