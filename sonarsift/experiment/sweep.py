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
settings is refused.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from collections.abc import Sequence

import numpy as np

from .survey import METHODS, SENSORS, get_preset

__all__ = ["BENCH_VERSION", "METRICS", "bench", "run_task", "summarize"]

#: Version of the results-folder format; bump when rows change meaning.
BENCH_VERSION = 1

MAP_METRICS = ("brier", "cross_entropy", "auc", "balanced_accuracy", "iou_occupied",
               "coverage", "mean_ignorance", "mean_conflict")
PLAN_METRICS = ("success", "plan_reached", "drive_reached", "collision", "length_m",
                "length_ratio", "min_clearance_m", "planning_time_s", "status")
METRICS = MAP_METRICS + PLAN_METRICS
#: Columns that depend on the machine's speed, not on the seeds.
TIMING_COLUMNS = ("planning_time_s",)
#: Metrics summarised with means, CIs and paired tests.
SUMMARY_METRICS = ("brier", "cross_entropy", "auc", "balanced_accuracy", "iou_occupied",
                   "coverage", "success", "collision", "length_ratio", "min_clearance_m",
                   "planning_time_s")

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS", "LP_NUM_THREADS")


def task_name(scene: int, seed: int) -> str:
    """File stem of one task's result."""
    return f"scene{scene:03d}_seed{seed:03d}"


def _init_worker() -> None:
    """Worker set-up: one thread per library, so W workers use W cores."""
    for var in _THREAD_VARS:
        os.environ[var] = "1"
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover - cv2 is a dependency
        pass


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
    _init_worker()
    from .survey import choose_goal, make_survey_world, plan_and_drive, run_survey, score_maps

    pre = get_preset(task["preset"], no_echo=task.get("no_echo", "free"))
    scene, seed = int(task["scene"]), int(task["seed"])
    t0 = time.perf_counter()
    world = make_survey_world("random", seed=seed, layout_seed=scene, preset=pre)
    with world:
        survey = run_survey(world, pre, progress=False)
        truth, spec, mapper = survey.truth, survey.spec, survey.mapper
        goal = getattr(world, "default_goal", None)
        if goal is None:
            # The goal depends on the layout and the run seed only.
            goal = choose_goal(truth, spec, survey.start[:2],
                               np.random.default_rng([scene, seed]))
        maps = mapper.maps()
        scores = score_maps(mapper, truth, maps)
        names = [f"{m}_{s}" for m in METHODS for s in SENSORS]
        paths = plan_and_drive(world, maps, names, spec, truth, survey.start, goal, pre,
                               seed=seed)
    rows = []
    for method in METHODS:
        for sensors in SENSORS:
            key = f"{method}_{sensors}"
            row = {"scene": scene, "seed": seed, "method": method, "sensors": sensors}
            for m in MAP_METRICS:
                row[m] = scores[key].get(m, float("nan"))
            for m in PLAN_METRICS:
                row[m] = paths[key][m]
            rows.append(row)
    info = {"n_scans": survey.n_scans, "n_frames": survey.n_frames,
            "survey_reached_end": survey.reached, "survey_collision": survey.collided,
            "start": list(survey.start), "goal": list(goal),
            "wall_s": time.perf_counter() - t0}
    return {"version": BENCH_VERSION, "task": dict(task), "rows": rows, "info": info}


# --- results folder -------------------------------------------------------


def _settings(preset) -> dict:
    import dataclasses

    return {"preset": dataclasses.asdict(preset), "scene": "random"}


def _open_results(out: str, settings: dict) -> None:
    """Create or check ``out``'s manifest; refuse another version or other settings."""
    from .report import check_writable, write_json

    manifest = os.path.join(out, "manifest.json")
    if os.path.exists(manifest):
        try:
            with open(manifest, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"{manifest} is not a sonarsift bench manifest ({exc})") from None
        if not isinstance(data, dict) or data.get("format") != "sonarsift-bench":
            raise ValueError(f"{manifest} is not a sonarsift bench manifest")
        if data.get("version") != BENCH_VERSION:
            raise ValueError(
                f"results folder {out!r} was written by bench format version "
                f"{data.get('version')!r}, this sonarsift writes version {BENCH_VERSION}; "
                "use another --out")
        if data.get("settings") != json.loads(json.dumps(settings)):
            raise ValueError(
                f"results folder {out!r} holds a run with other settings "
                f"(preset {data.get('settings', {}).get('preset', {}).get('name')!r}); "
                "use another --out")
        check_writable(out)
        return
    if os.path.isdir(out) and any(not n.startswith(".") for n in os.listdir(out)):
        raise ValueError(f"output folder {out!r} is not empty and holds no bench manifest; "
                         "use an empty or new folder")
    check_writable(out)
    os.makedirs(os.path.join(out, "tasks"), exist_ok=True)
    write_json(manifest, {"format": "sonarsift-bench", "version": BENCH_VERSION,
                          "settings": settings})


def _load_done(out: str) -> dict[str, dict]:
    done = {}
    tdir = os.path.join(out, "tasks")
    if not os.path.isdir(tdir):
        return done
    for fname in sorted(os.listdir(tdir)):
        if not fname.endswith(".json") or fname.startswith("."):
            continue
        with open(os.path.join(tdir, fname), encoding="utf-8") as fh:
            data = json.load(fh)
        if data.get("version") != BENCH_VERSION:
            raise ValueError(f"task file {fname} is from bench format version "
                             f"{data.get('version')!r}, not {BENCH_VERSION}")
        done[fname[:-5]] = data
    return done


# --- backends -------------------------------------------------------------


def _run_local(tasks, workers: int, on_done, progress: bool) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from tqdm import tqdm

    # Spawned workers inherit the environment: one thread per library each.
    for var in _THREAD_VARS:
        os.environ[var] = "1"
    ctx = mp.get_context("spawn")
    bar = tqdm(total=len(tasks), desc="bench", unit="task", disable=None if progress else True)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)
    try:
        pending = {pool.submit(run_task, t) for t in tasks}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                on_done(fut.result())
                bar.update(1)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        bar.close()
    pool.shutdown(wait=True)


def _run_ray(tasks, workers: int, address: str | None, on_done, progress: bool) -> None:
    try:
        import ray
    except ImportError:
        raise ValueError("--backend ray needs Ray: pip install 'sonarsift[ray]'") from None
    from tqdm import tqdm

    env = {var: "1" for var in _THREAD_VARS}
    started = False
    if not ray.is_initialized():
        kwargs = {"runtime_env": {"env_vars": env}, "include_dashboard": False,
                  "log_to_driver": False}
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=workers, **kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(run_task)
        refs = [remote.remote(t) for t in tasks]
        bar = tqdm(total=len(tasks), desc="bench (ray)", unit="task",
                   disable=None if progress else True)
        try:
            while refs:
                ready, refs = ray.wait(refs, num_returns=1)
                for ref in ready:
                    on_done(ray.get(ref))
                    bar.update(1)
        finally:
            bar.close()
    finally:
        if started:
            ray.shutdown()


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
    no_echo: str = "free",
) -> dict:
    """Run (or resume) the sweep and write results, summary and plots into ``out``.

    Returns
    -------
    dict
        ``rows``, ``summary``, ``n_run`` (tasks run now), ``n_skipped`` (found finished).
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
    pre = get_preset(preset, no_echo=no_echo)
    settings = _settings(pre)
    _open_results(out, settings)
    done = _load_done(out)
    all_tasks = [{"scene": i, "seed": j, "preset": pre.name, "no_echo": pre.no_echo}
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
            _run_local(todo, workers, on_done, progress)
        else:
            _run_ray(todo, workers, address, on_done, progress)
    wanted = {task_name(t["scene"], t["seed"]) for t in all_tasks}
    rows = [r for name in sorted(wanted) for r in done[name]["rows"]]
    summary = summarize(rows)
    summary.update({"n_tasks": len(all_tasks), "n_scenes": scenes, "n_seeds": seeds,
                    "preset": pre.name})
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
