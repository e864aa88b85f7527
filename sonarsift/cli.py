"""The ``sonarsift`` command: reproduce, bench, compare, perf, record, map.

Every subcommand imports its heavy dependencies lazily, so ``--help`` is
instant and ``sonarsift map`` never imports MuJoCo. Bad input ends with one
line ``sonarsift: error: ...`` on stderr and a non-zero exit (2 for usage
errors, 1 for errors found while running), never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line: ``sonarsift: error: ...``."""

    def error(self, message: str):  # type: ignore[override]
        sub = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        where = f" {sub}" if sub else ""
        self.exit(2, f"sonarsift: error:{where} {message} (see sonarsift{where} --help)\n")


def _floats(n: int, what: str):
    def parse(text: str) -> tuple[float, ...]:
        try:
            vals = tuple(float(v) for v in text.split(","))
        except ValueError:
            vals = ()
        if len(vals) != n or not all(v == v and abs(v) != float("inf") for v in vals):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return vals

    return parse


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def _seed(text: str) -> int:
    v = _int(text)
    if v < 0:
        # numpy's generators take seeds >= 0: refuse here, naming the flag.
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def _topics(text: str) -> tuple[str, ...]:
    names = tuple(t.strip() for t in text.split(","))
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected topic names separated by commas, got {text!r}")
    return names


def _families(text: str) -> tuple[str, ...]:
    names = tuple(t.strip() for t in text.split(","))
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected family names separated by commas, got {text!r}")
    return names


def _stereo(text: str) -> tuple[str, str] | bool:
    if text.strip().lower() == "none":
        return False
    names = tuple(t.strip() for t in text.split(","))
    if len(names) != 2 or not all(n.strip("/") for n in names):
        raise argparse.ArgumentTypeError(
            f"expected LEFT_NS,RIGHT_NS (two namespaces) or none, got {text!r}")
    return names


#: The presets' names, kept in sync with sonarsift.experiment.survey.PRESETS
#: (tested) without importing numpy for --help; so are the survey modes, the
#: scene generators (sonarsift.sim.SCENE_FAMILIES) and the fusion rules
#: (sonarsift.fusion.BAYES_RULES, DS_RULES).
PRESET_NAMES = ("fast", "full", "tiny")
SURVEY_MODES = ("auto", "route", "explore")
FAMILIES = ("random", "corridor", "clutter", "maze", "rooms")
BAYES_RULES = ("t_o", "logodds", "weighted_logodds")
DS_RULES = ("dempster", "discounted")

_SURVEY_HELP = (
    "how the survey drives: route (the scene's own survey route), explore (frontier "
    "exploration with the robot's own sensors and map), auto (route where the scene ships "
    "one, else explore) (default: auto)"
)


_NO_ECHO_HELP = (
    "how sonar readings with no echo are used: skip (ignore them, the sonar model's "
    "default) or free (clear the cone to max range at reduced weight; see "
    "docs/benchmarks.md) (default: skip)"
)


def _reliability(text: str) -> tuple[float, float]:
    vals = _floats(2, "SONAR,SIFT: two numbers")(text)
    if not all(0.0 <= v <= 1.0 for v in vals):
        raise argparse.ArgumentTypeError(f"both factors must be in [0, 1], got {text!r}")
    return vals


def _add_fusion_options(p: argparse.ArgumentParser, default: str) -> None:
    """Add the fusion-rule options; ``default`` ("... {}") says what applies without them."""
    p.add_argument("--bayes-fusion", choices=BAYES_RULES, default=None,
                   help="rule that fuses the Bayes sonar and SIFT grids: t_o (the paper's "
                        "threshold rule; one sensor above T_o makes a cell occupied), logodds "
                        "(Bayes' rule for independent sensors, the log-odds sum), "
                        "weighted_logodds (the sum weighted by --reliability) "
                        f"(default: {default.format('t_o')}; docs/model.md)")
    p.add_argument("--ds-fusion", choices=DS_RULES, default=None,
                   help="rule that fuses the Dempster-Shafer grids: dempster (Dempster's rule) "
                        "or discounted (each sensor's masses discounted by its --reliability "
                        f"first) (default: {default.format('dempster')})")
    p.add_argument("--reliability", type=_reliability, default=None, metavar="SONAR,SIFT",
                   help="reliability of the sonar and of the SIFT stereo, each in [0, 1], used "
                        "by weighted_logodds and discounted (default: "
                        f"{default.format('1,1')})")


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """Add the options of every command that drives a survey: preset, no-echo, survey mode."""
    p.add_argument("--preset", choices=PRESET_NAMES, default="fast",
                   help="fast: 0.05 m grid, 320x240 images, stereo every 0.8 s (what CI "
                        "runs); full: stereo every 0.2 s; tiny: 0.1 m, 96x72, for "
                        "tests (default: fast)")
    p.add_argument("--no-echo", choices=("skip", "free"), default="skip", help=_NO_ECHO_HELP)
    p.add_argument("--survey", choices=SURVEY_MODES, default="auto", help=_SURVEY_HELP)
    p.add_argument("--sonar-model", choices=("paper", "calibrated"), default=None,
                   help="sonar inverse model: paper (eqs. (1)-(3), corrected) or calibrated "
                        "(P(occupied | range, bearing, offset) measured by sonarsift "
                        "calibrate; the table ships with the package) (default: the "
                        "preset's, calibrated; docs/model.md)")
    p.add_argument("--sift-model", choices=("paper", "calibrated"), default=None,
                   help="SIFT landmark inverse model: paper (assumed footprint and free-ray "
                        "weights) or calibrated (P(occupied | range, Mahalanobis distance, "
                        "support) and P(occupied | range, distance before the landmark) "
                        "measured by sonarsift calibrate; the table ships with the package) "
                        "(default: the preset's, calibrated; docs/model.md)")
    p.add_argument("--low-band", choices=("on", "off"), default=None,
                   help="on: map the stereo landmarks under the sonar ring as obstacles "
                                  "the sonar cannot clear, and guard the chassis against them; "
                                  "off: the paper's two sensor grids only (default: the "
                                  "preset's, on; docs/fusion.md)")


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``sonarsift`` and its subcommands."""
    p = _Parser(prog="sonarsift",
                description="Sonar + SIFT-stereo occupancy mapping: Bayes vs Dempster-Shafer "
                            "fusion and potential-field planning, evaluated in MuJoCo.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    r = sub.add_parser("reproduce", help="the paper's experiment and figures (Figs. 5-9)",
                       description="Survey a scene, build the Bayes and Dempster-Shafer maps from "
                                   "sonar and SIFT stereo, plan potential-field paths on them, "
                                   "drive them in MuJoCo, and write figures, metrics.json, "
                                   "report.md, nav2 maps and saved maps into --out.")
    r.add_argument("--scene", default="office",
                   help="built-in scene (office, random) or a path to an MJCF file "
                        "(default: office)")
    r.add_argument("--start", type=_floats(3, "X,Y,THETA"), metavar="X,Y,THETA",
                   help="start pose in metres and radians (default: the scene's)")
    r.add_argument("--goal", type=_floats(2, "X,Y"), metavar="X,Y",
                   help="goal in metres (default: the scene's, else a far reachable cell)")
    r.add_argument("--seed", type=_seed, default=0, help="seed of noise, goal and planner "
                                                        "(default: 0)")
    _add_run_options(r)
    _add_fusion_options(r, "the preset's, {}")
    r.add_argument("--out", default="sonarsift-out", help="output folder (default: sonarsift-out)")
    r.set_defaults(func=_cmd_reproduce)

    b = sub.add_parser("bench", help="sweep Bayes vs DS over generated offices and seeds",
                       description="For each generated office (scene 'random', layout seed = "
                                   "scene index) and seed, one survey feeds every variant "
                                   "{bayes, ds} x {sonar, sift, fused}; each is scored against "
                                   "the ground truth and its planned path driven in MuJoCo. "
                                   "Resumable: rerun with the same --out to continue.")
    b.add_argument("--scenes", type=_positive_int, default=4, help="number of offices (default 4)")
    b.add_argument("--seeds", type=_positive_int, default=2, help="seeds per office (default 2)")
    b.add_argument("--workers", type=_positive_int, default=1, help="parallel workers (default 1)")
    b.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local process pool or Ray (optional extra) (default: local)")
    b.add_argument("--address", default=None,
                   help="Ray cluster address (default: start a local Ray for the run)")
    _add_run_options(b)
    _add_fusion_options(b, "the preset's, {}")
    b.add_argument("--family", choices=FAMILIES, default="random",
                   help="scene generator: random offices, or a scene family (corridor with "
                        "offices, cluttered open plan, maze, rooms with narrow doors); the "
                        "layout seed is the scene index (default: random)")
    b.add_argument("--out", default="sonarsift-bench", help="results folder "
                                                            "(default: sonarsift-bench)")
    b.add_argument("--baseline", default=None, metavar="BASE",
                   help="after the run, compare it against the bench results folder BASE as "
                        "'sonarsift compare BASE OUT' does, with the options below; the exit "
                        "status is compare's (1 = a regression, 2 = any error)")
    _add_compare_options(b, "with --baseline: ")
    b.set_defaults(func=_cmd_bench)

    c = sub.add_parser("compare", help="regression gate: a bench run against a baseline run",
                       description="Pair the rows of two bench results folders on (scene, seed, "
                                   "method, sensors) and, per metric x method x sensors, report "
                                   "the mean difference NEW - BASE with a t confidence interval, "
                                   "a paired test (Wilcoxon signed-rank; exact sign test for "
                                   "yes/no metrics) and a verdict: better, worse or no change. "
                                   "Exit status: 0 nothing got worse, 1 something got "
                                   "significantly worse by at least --min-effect, 2 bad "
                                   "argument or unreadable input.")
    c.add_argument("base", metavar="BASE", help="baseline bench results folder")
    c.add_argument("new", metavar="NEW", help="bench results folder to judge")
    _add_compare_options(c, "")
    c.set_defaults(func=_cmd_compare)

    f = sub.add_parser("perf", help="run the speed benchmarks and print one table",
                       description="Run benchmarks/bench_*.py (world, fusion, stereo, planner, "
                                   "env, bag, rays) and print one table: what, figure, reference, "
                                   "ratio, target.")
    f.add_argument("--quick", action="store_true", help="fewer repeats")
    f.add_argument("--only", nargs="+", metavar="PART",
                   help="parts to run: world fusion stereo planner env bag")
    f.add_argument("--timeout", type=float, default=300.0,
                   help="seconds per benchmark module before it is reported as failed "
                        "(default 300)")
    f.set_defaults(func=_cmd_perf)

    rec = sub.add_parser("record", help="record a survey drive to an .npz or a ROS 2 bag",
                         description="Drive the survey route in MuJoCo and save the timestamped "
                                     "sonar scans, stereo landmarks (and with --images the "
                                     "images), poses and settings (fusion.save_recording).")
    rec.add_argument("--scene", default="office", help="built-in scene or MJCF path")
    rec.add_argument("--start", type=_floats(3, "X,Y,THETA"), metavar="X,Y,THETA")
    rec.add_argument("--seed", type=_int, default=0)
    _add_run_options(rec)
    rec.add_argument("--images", action="store_true", help="also store the stereo images")
    rec.add_argument("--format", choices=("npz", "rosbag2"), default="npz",
                     help="npz: the project's recording (fusion.save_recording); rosbag2: a ROS 2 "
                          "bag folder (MCAP) with Range, Image/CameraInfo, Odometry, tf and "
                          "tf_static topics, images always included (docs/formats.md) "
                          "(default: npz)")
    rec.add_argument("--out", required=True,
                     help="recording file, e.g. run.npz; with --format rosbag2 the bag folder "
                          "to create, which must not exist")
    rec.set_defaults(func=_cmd_record)

    cal = sub.add_parser("calibrate",
                         help="measure the sonar and SIFT inverse models on generated scenes",
                         description="Survey generated scenes of each family (layout seeds far "
                                     "from bench's), bin every sonar reading against the ground "
                                     "truth, and write P(occupied | range, bearing, offset) as "
                                     "a JSON table (fusion.calibration.SonarCalibration); bin "
                                     "every stereo frame's landmarks likewise and write the "
                                     "SIFT table (fusion.stereo_calibration.SiftCalibration) "
                                     "to --out-sift.")
    cal.add_argument("--families", type=_families, metavar="F1,F2,...",
                     help="scene families (default: every family)")
    cal.add_argument("--seeds", type=_int, default=3, help="scenes per family (default 3)")
    cal.add_argument("--preset", choices=PRESET_NAMES, default="fast",
                     help="survey preset (default: fast)")
    cal.add_argument("--workers", type=_int, default=None,
                     help="worker processes (default: the CPU count)")
    cal.add_argument("--out", required=True, help="the sonar table to write, e.g. sonar.json")
    cal.add_argument("--out-sift", default=None,
                     help="the SIFT table to write (default: sift_calibration.json in the "
                          "folder of --out)")
    cal.set_defaults(func=_cmd_calibrate)

    m = sub.add_parser("map", help="map a recording (no MuJoCo needed)",
                       description="Replay a recording (an .npz, or a ROS 1 or ROS 2 bag read "
                                   "with fusion.read_bag) through fusion.Mapper and write the "
                                   "maps (maps.npz), figures and nav2 map files into --out.")
    m.add_argument("recording", help="a recording .npz, a ROS 1 .bag or a ROS 2 bag folder "
                                     "(sonarsift record, or your robot's data)")
    m.add_argument("--sonar-topics", type=_topics, metavar="T1,T2,...",
                   help="bag: the sensor_msgs/Range topics of the sonar ring (default: every "
                        "Range topic)")
    m.add_argument("--odom-topic", metavar="TOPIC",
                   help="bag: the nav_msgs/Odometry topic (default: the only one, else /tf)")
    m.add_argument("--stereo", type=_stereo, metavar="LEFT_NS,RIGHT_NS|none",
                   help="bag: namespaces of the left and right camera, each holding one Image "
                        "and one CameraInfo topic, or none to ignore cameras (default: found "
                        "by 'left'/'right' in the topic names)")
    m.add_argument("--base-frame", metavar="FRAME",
                   help="bag: the robot's base frame (default: the odometry's child_frame_id, "
                        "else base_link)")
    m.add_argument("--resolution", type=float, default=None,
                   help="grid cell size in metres (default: the recording's)")
    _add_fusion_options(m, "the recording's, else {}")
    m.add_argument("--out", required=True, help="output folder")
    m.set_defaults(func=_cmd_map)
    return p


def _fusion_kwargs(a) -> dict:
    out = {"bayes_fusion": a.bayes_fusion, "ds_fusion": a.ds_fusion,
           "reliability": a.reliability, "sonar_model": getattr(a, "sonar_model", None),
           "sift_model": getattr(a, "sift_model", None)}
    if hasattr(a, "low_band"):
        out["low_band"] = _on_off(a.low_band)
    return out


def _on_off(v: str | None) -> bool | None:
    return None if v is None else v == "on"


def _cmd_reproduce(a) -> int:
    from .experiment.reproduce import reproduce

    metrics = reproduce(a.out, scene=a.scene, start=a.start, goal=a.goal, seed=a.seed,
                        preset=a.preset, no_echo=a.no_echo, survey=a.survey,
                        **_fusion_kwargs(a))
    run = metrics["run"]
    brier = {k: v["brier"] for k, v in metrics["maps"].items()}
    print(f"wrote {a.out}/report.md, metrics.json and figures ({run['wall_total_s']:.1f} s; "
          f"Brier bayes sonar {brier['bayes_sonar']:.3f} -> fused {brier['bayes_fused']:.3f})")
    return 0


def _cmd_bench(a) -> int:
    from .experiment.sweep import bench

    if a.baseline is not None or any(getattr(a, k) is not None for k in _COMPARE_OPTIONS):
        return _bench_then_compare(a)
    res = bench(a.out, scenes=a.scenes, seeds=a.seeds, workers=a.workers, backend=a.backend,
                address=a.address, preset=a.preset, no_echo=a.no_echo, family=a.family,
                survey=a.survey, **_fusion_kwargs(a))
    print(f"wrote {a.out}/results.csv ({len(res['rows'])} rows; {res['n_run']} tasks run, "
          f"{res['n_skipped']} already done)")
    return 0


_COMPARE_OPTIONS = ("metric", "alpha", "min_effect", "adjust", "junit", "markdown")


def _add_compare_options(p: argparse.ArgumentParser, when: str) -> None:
    p.add_argument("--metric", default=None, metavar="M1,M2,...",
                   help=f"{when}metrics to compare (default: brier, cross_entropy, auc, "
                        "balanced_accuracy, iou_occupied, coverage, success, collision)")
    p.add_argument("--alpha", type=float, default=None,
                   help=f"{when}significance level of each test; the CIs are at 1 - alpha "
                        "(default 0.05)")
    p.add_argument("--min-effect", default=None, metavar="V|M=V,...",
                   help=f"{when}smallest mean difference that counts as a change, in the "
                        "metric's units (a share of tasks for yes/no metrics): one value for "
                        "all, or e.g. 0.01,success=0.25 (default 0)")
    p.add_argument("--adjust", choices=("none", "bh"), default=None,
                   help=f"{when}bh: decide on Benjamini-Hochberg adjusted p-values over all "
                        "checks (default: none)")
    p.add_argument("--junit", default=None, metavar="FILE",
                   help=f"{when}write JUnit XML: one test case per metric x variant, a failure "
                        "per regression")
    p.add_argument("--markdown", default=None, metavar="FILE",
                   help=f"{when}write a Markdown summary, with plots next to it")


def _compare_kwargs(a) -> dict:
    return {"metrics": a.metric, "alpha": 0.05 if a.alpha is None else a.alpha,
            "min_effect": a.min_effect, "adjust": a.adjust or "none"}


def _compare_error(exc: BaseException) -> int:
    print(f"sonarsift: error: {_one_line(exc)}", file=sys.stderr)
    return 2


def _compare_done(cmp, result: dict, a) -> int:
    print(cmp.format_summary(result))
    for flag, path in (("JUnit", a.junit), ("Markdown", a.markdown)):
        if path is not None:
            print(f"wrote {flag} report {path}")
    return 1 if result["regressed"] else 0


def _cmd_compare(a) -> int:
    from .experiment import compare as cmp

    try:
        result = cmp.compare(a.base, a.new, junit=a.junit, markdown=a.markdown,
                             **_compare_kwargs(a))
    except (ValueError, OSError) as exc:
        return _compare_error(exc)
    return _compare_done(cmp, result, a)


def _bench_then_compare(a) -> int:
    # Exit 1 must mean "a regression" and nothing else, so every error here is 2.
    from .experiment import compare as cmp
    from .experiment.sweep import bench

    if a.baseline is None:
        given = [f"--{k.replace('_', '-')}" for k in _COMPARE_OPTIONS if getattr(a, k) is not None]
        return _compare_error(ValueError(f"{', '.join(given)} need --baseline"))
    try:
        kwargs = _compare_kwargs(a)
        cmp.check_options(**kwargs)
        cmp.prepare_outputs(a.junit, a.markdown)
        base = cmp.load_bench(a.baseline)
        # Refused before the run, not after it.
        cmp.check_task_lists(base["tasks"], [(i, j) for i in range(a.scenes)
                                             for j in range(a.seeds)], (a.baseline, a.out))
        res = bench(a.out, scenes=a.scenes, seeds=a.seeds, workers=a.workers,
                    backend=a.backend, address=a.address, preset=a.preset, no_echo=a.no_echo,
                    family=a.family, survey=a.survey, **_fusion_kwargs(a))
    except (ValueError, OSError, RuntimeError, MemoryError) as exc:
        return _compare_error(exc)
    print(f"wrote {a.out}/results.csv ({len(res['rows'])} rows; {res['n_run']} tasks run, "
          f"{res['n_skipped']} already done)")
    try:
        new = {**cmp.load_bench(a.out), "rows": res["rows"]}
        result = cmp.compare(base, new, junit=a.junit, markdown=a.markdown, **kwargs)
    except (ValueError, OSError) as exc:
        return _compare_error(exc)
    return _compare_done(cmp, result, a)


def _cmd_perf(a) -> int:
    from .benchmarks.perf import perf

    if not a.timeout > 0:
        raise ValueError(f"--timeout must be > 0, got {a.timeout}")
    perf(quick=a.quick, only=a.only, timeout=a.timeout)
    return 0


def _cmd_record(a) -> int:
    from .experiment.record import record

    if a.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {a.seed}")
    res = record(a.out, scene=a.scene, start=a.start, seed=a.seed, preset=a.preset,
                 images=a.images, no_echo=a.no_echo, format=a.format, survey=a.survey,
                 sonar_model=a.sonar_model, sift_model=a.sift_model,
                 low_band=_on_off(a.low_band))
    print(f"wrote {res['path']} ({res['n_scans']} scans, {res['n_frames']} stereo frames)")
    return 0


def _cmd_calibrate(a) -> int:
    from .experiment.calibrate import calibrate

    if a.workers is not None and a.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {a.workers}")
    res = calibrate(a.out, families=a.families, seeds=a.seeds, preset=a.preset,
                    workers=a.workers, out_sift=a.out_sift)
    print(f"wrote {res['path']} ({res['tasks']} surveys, {res['n_scans']} scans, "
          f"{res['samples']:,} samples, occupied share {res['prior']:.3f}, reliability of "
          f"one reading {res['discount']:g})")
    sift = res["sift"]
    print(f"wrote {sift['path']} ({sift['n_frames']} stereo frames, {sift['n_landmarks']:,} "
          f"landmarks, {sift['samples']:,} samples, occupied share {sift['prior']:.3f}, "
          f"reliability of one frame {sift['discount']:g})")
    return 0


def _cmd_map(a) -> int:
    from .experiment.record import map_recording

    if a.resolution is not None and not 0 < a.resolution < float("inf"):
        raise ValueError(f"--resolution must be a finite number > 0, got {a.resolution}")
    bag = {k: getattr(a, k) for k in ("sonar_topics", "odom_topic", "stereo", "base_frame")}
    rules = {k: v for k, v in (("bayes", a.bayes_fusion), ("ds", a.ds_fusion),
                               ("reliability", a.reliability)) if v is not None}
    map_recording(a.recording, a.out, resolution=a.resolution, bag=bag, fusion_rules=rules)
    print(f"wrote maps, figures and nav2 files to {a.out}")
    return 0


def _one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in text:
        text = f"{text}: {exc.filename}"
    return " ".join(text.split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sonarsift`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("sonarsift: interrupted; finished work is kept (bench: rerun with the same --out "
              "to resume)", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"sonarsift: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except RuntimeError as exc:
        # e.g. no OpenGL context for the cameras: a clear message, no traceback.
        print(f"sonarsift: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except MemoryError as exc:
        # e.g. a grid too fine for this machine; the message says what did not fit.
        print(f"sonarsift: error: out of memory: {_one_line(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
