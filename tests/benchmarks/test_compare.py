"""``sonarsift compare``: statistics against exact answers, the gate on hand-made bench folders."""

import itertools
import json
import math
import os
import re
import shutil
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from _bench_helpers import needs_world
from hypothesis import example, given, settings
from hypothesis import strategies as st

from sonarsift.experiment import compare as cmp
from sonarsift.experiment.sweep import BENCH_VERSION, METRICS

METHODS = ("bayes", "ds")
SENSORS = ("sonar", "sift", "fused")


# --- hand-made bench folders ----------------------------------------------


def base_value(metric, scene, seed, method, sensors):
    """A deterministic, varied value per task and variant (no two differences tie by accident)."""
    if metric.startswith("closed_") and sensors != "fused":
        return None  # the closed-loop drive runs on the fused maps only
    if metric in ("success", "plan_reached", "drive_reached", "closed_success"):
        return (scene + seed) % 2 == 0
    if metric in ("collision", "closed_collision"):
        return False
    if metric == "status":
        return "reached"
    if metric in ("mean_ignorance", "mean_conflict") and method == "bayes":
        return None
    k = 1 + METRICS.index(metric) + 7 * scene + 3 * seed + 11 * METHODS.index(method) \
        + 5 * SENSORS.index(sensors)
    return 0.3 + 0.4 * ((k * 0.6180339887) % 1.0)


def make_rows(scenes=4, seeds=2, change=None):
    """Rows of every task and variant; ``change(row)`` may edit each row in place."""
    rows = []
    for scene in range(scenes):
        for seed in range(seeds):
            for method in METHODS:
                for sensors in SENSORS:
                    row = {"scene": scene, "seed": seed, "method": method, "sensors": sensors}
                    for m in METRICS:
                        row[m] = base_value(m, scene, seed, method, sensors)
                    if change is not None:
                        change(row)
                    rows.append(row)
    return rows


def write_bench(folder, rows, *, no_echo="skip"):
    """A bench results folder of the documented layout: manifest.json and tasks/*.json."""
    os.makedirs(os.path.join(folder, "tasks"))
    manifest = {"format": "sonarsift-bench", "version": BENCH_VERSION,
                "settings": {"preset": {"name": "tiny", "no_echo": no_echo}, "scene": "random"}}
    with open(os.path.join(folder, "manifest.json"), "w") as fh:
        json.dump(manifest, fh)
    tasks = sorted({(r["scene"], r["seed"]) for r in rows})
    for scene, seed in tasks:
        data = {"version": BENCH_VERSION, "task": {"scene": scene, "seed": seed},
                "rows": [r for r in rows if (r["scene"], r["seed"]) == (scene, seed)],
                "info": {}}
        with open(os.path.join(folder, "tasks", f"scene{scene:03d}_seed{seed:03d}.json"),
                  "w") as fh:
            json.dump(data, fh)
    return str(folder)


def shift(metric, by, variant=("bayes", "fused")):
    def change(row):
        if (row["method"], row["sensors"]) == variant:
            row[metric] = row[metric] + by

    return change


def flip(metric, to, n_tasks, variant=("ds", "fused")):
    """Set ``metric`` to ``to`` in the first ``n_tasks`` tasks (scene-major) of ``variant``."""
    def change(row):
        if (row["method"], row["sensors"]) == variant and 2 * row["scene"] + row["seed"] < n_tasks:
            row[metric] = to

    return change


def check(result, metric, method="bayes", sensors="fused"):
    (c,) = [c for c in result["checks"]
            if (c["metric"], c["method"], c["sensors"]) == (metric, method, sensors)]
    return c


# --- independent truth ----------------------------------------------------


def average_ranks(values):
    order = sorted(values)
    return [np.mean([i + 1 for i, v in enumerate(order) if v == x]) for x in values]


def brute_wilcoxon(diffs):
    """Two-sided exact signed-rank p-value by enumerating every sign flip (zeros dropped)."""
    d = [x for x in diffs if x != 0]
    if not d:
        return 1.0
    ranks = average_ranks([abs(x) for x in d])
    total = sum(ranks)
    observed = min(sum(r for r, x in zip(ranks, d, strict=True) if x > 0),
                   sum(r for r, x in zip(ranks, d, strict=True) if x < 0))
    hits = 0
    for signs in itertools.product((0, 1), repeat=len(d)):
        plus = sum(r for r, s in zip(ranks, signs, strict=True) if s)
        hits += min(plus, total - plus) <= observed + 1e-9
    return hits / 2 ** len(d)


def sign_p(k, n):
    """Two-sided exact binomial p-value of k successes in n at 1/2, by math.comb."""
    tail = sum(math.comb(n, i) for i in range(min(k, n - k) + 1))
    return min(1.0, 2 * tail / 2 ** n)


# --- the tests themselves --------------------------------------------------


@pytest.mark.parametrize(("k", "n"), [(1, 6), (0, 6), (6, 6), (3, 6), (2, 9), (0, 1), (7, 20)])
def test_sign_test_matches_math_comb(k, n):
    diffs = [1.0] * k + [-1.0] * (n - k) + [0.0, 0.0]  # the ties are not counted
    assert cmp.sign_test(diffs) == pytest.approx(sign_p(k, n), rel=1e-12)


def test_sign_test_by_hand():
    # One of six discordant pairs went the other way: p = 2 (C(6,0) + C(6,1)) / 2^6.
    assert cmp.sign_test([1, 1, 1, 1, 1, -1]) == pytest.approx(14 / 64)


def test_wilcoxon_by_hand():
    # Ranks 1..5, W- = 4; sign flips with W- <= 4: {}, {1}, {2}, {3}, {4}, {1,2}, {1,3}.
    assert cmp.wilcoxon_test([1, 2, 3, -4, 5]) == pytest.approx(2 * 7 / 32)
    # Tied magnitudes (ranks 1, 2.5, 2.5, 4, 5) and a zero (dropped).
    assert cmp.wilcoxon_test([1, 2, 2, 0, -4, 5]) == pytest.approx(2 * 7 / 32)
    assert cmp.wilcoxon_test([0.1] * 8) == pytest.approx(2 / 256)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(-4, 4), min_size=1, max_size=10))
def test_wilcoxon_equals_the_enumerated_exact_distribution(diffs):
    # Small integers: zeros and ties in most draws.
    assert cmp.wilcoxon_test(diffs) == pytest.approx(brute_wilcoxon(diffs), rel=1e-9, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-5, 5, allow_nan=False).filter(lambda x: abs(x) > 1e-3),
                min_size=1, max_size=9, unique=True))
def test_wilcoxon_untied_equals_the_enumerated_exact_distribution(diffs):
    if len({abs(x) for x in diffs}) < len(diffs):
        return
    assert cmp.wilcoxon_test(diffs) == pytest.approx(brute_wilcoxon(diffs), rel=1e-9)


def test_mean_ci_is_the_t_interval():
    mean, lo, hi = cmp.mean_ci([1.0, 2.0, 3.0], alpha=0.05)
    half = 4.302652729911275 / math.sqrt(3)  # t(0.975, 2 df) · sd 1 / sqrt(3)
    assert (mean, lo, hi) == pytest.approx((2.0, 2.0 - half, 2.0 + half), rel=1e-9)
    assert all(math.isnan(v) for v in cmp.mean_ci([]))
    m, lo, hi = cmp.mean_ci([0.5])
    assert m == 0.5
    assert math.isnan(lo)
    assert math.isnan(hi)


def test_all_zero_differences_give_no_change_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cmp.mean_ci([0.0] * 5) == (0.0, 0.0, 0.0)
        assert cmp.wilcoxon_test([0.0] * 5) == 1.0
        assert cmp.sign_test([0.0] * 5) == 1.0
        rows = make_rows()
        res = cmp.compare_rows(rows, make_rows(), metrics=list(cmp.METRIC_INFO))
    assert not res["regressed"]
    assert res["n_worse"] == res["n_better"] == 0
    for c in res["checks"]:
        assert c["verdict"] == "no change"
        if not c["skipped"]:
            assert c["p_value"] == 1.0
            assert (c["mean_diff"], c["ci_low"], c["ci_high"]) == (0.0, 0.0, 0.0)


def test_a_large_shift_is_worse_only_where_it_was_made():
    res = cmp.compare_rows(make_rows(), make_rows(change=shift("brier", 0.05)))
    c = check(res, "brier")
    assert c["verdict"] == "worse"
    assert c["p_value"] == pytest.approx(2 / 2 ** 8)  # all 8 pairs worse: the exact minimum
    assert c["mean_diff"] == pytest.approx(0.05)
    assert c["ci_low"] <= 0.05 <= c["ci_high"]
    assert res["regressed"]
    assert res["n_worse"] == 1
    assert all(o["verdict"] == "no change" for o in res["checks"] if o is not c)


@pytest.mark.parametrize(("metric", "by", "verdict"), [
    ("brier", +0.05, "worse"), ("brier", -0.05, "better"),
    ("cross_entropy", +0.2, "worse"),
    ("auc", -0.1, "worse"), ("auc", +0.1, "better"),
    ("coverage", -0.1, "worse"), ("iou_occupied", +0.1, "better"),
])
def test_direction_follows_the_metric_table(metric, by, verdict):
    res = cmp.compare_rows(make_rows(), make_rows(change=shift(metric, by)), metrics=[metric])
    assert check(res, metric)["verdict"] == verdict
    assert res["regressed"] == (verdict == "worse")


def test_min_effect_keeps_small_significant_changes_out():
    base, new = make_rows(), make_rows(change=shift("brier", 0.05))
    for effect in (0.06, "0.06", "brier=0.06", "0.0,brier=0.06", {"brier": 0.06}):
        res = cmp.compare_rows(base, new, min_effect=effect)
        c = check(res, "brier")
        assert c["verdict"] == "no change"
        assert c["p_value"] < 0.05
        assert "minimum effect" in c["note"]
        assert not res["regressed"]
    res = cmp.compare_rows(base, new, min_effect="0.06,brier=0.04")
    assert check(res, "brier")["verdict"] == "worse"


@pytest.mark.parametrize(("metric", "start", "to", "flips", "verdict", "p"), [
    ("success", True, False, 6, "worse", 2 / 64),
    ("success", False, True, 6, "better", 2 / 64),
    ("success", True, False, 5, "no change", 2 / 32),  # 5 pairs cannot reach p < 0.05
    ("collision", False, True, 8, "worse", 2 / 256),
])
def test_yes_no_metrics_use_the_sign_test(metric, start, to, flips, verdict, p):
    def base_change(row):
        row[metric] = start

    base = make_rows(change=base_change)
    new = make_rows(change=lambda r: (base_change(r), flip(metric, to, flips)(r)))
    res = cmp.compare_rows(base, new)
    c = check(res, metric, "ds", "fused")
    assert c["test"] == "sign"
    assert c["p_value"] == pytest.approx(p)
    assert c["verdict"] == verdict
    assert c["mean_diff"] == pytest.approx((1 if to else -1) * flips / 8)
    if verdict == "no change":
        assert "cannot reach" in c["note"]


def test_significance_is_strictly_below_alpha():
    base = make_rows(change=lambda r: r.update(success=True))
    new = make_rows(change=lambda r: (r.update(success=True), flip("success", False, 6)(r)))
    # Six of six discordant tasks worse: p = 2/64 exactly.
    assert not cmp.compare_rows(base, new, alpha=2 / 64)["regressed"]
    assert cmp.compare_rows(base, new, alpha=2 / 64 + 1e-9)["regressed"]


def test_test_and_mean_disagreeing_is_no_change():
    # AUC a hair better in 11 tasks, far worse in one: the signed ranks say "better" with
    # p = 2 (1 + 11 + 1 + C(11, 2)) / 2^12 < 0.05, the mean says "worse".
    def base(row):
        row["auc"] = 0.5

    def change(row):
        base(row)
        if (row["method"], row["sensors"]) == ("bayes", "fused"):
            # Binary fractions, so the 11 small differences tie exactly.
            row["auc"] += -1.0 if (row["scene"], row["seed"]) == (0, 0) else 2 ** -6

    res = cmp.compare_rows(make_rows(6, 2, change=base), make_rows(6, 2, change=change),
                           metrics=["auc"])
    c = check(res, "auc")
    assert c["p_value"] == pytest.approx(2 * (1 + 11 + 1 + math.comb(11, 2)) / 2 ** 12)
    assert c["p_value"] == pytest.approx(brute_wilcoxon([2 ** -6] * 11 + [-1.0]))
    assert c["p_value"] < 0.05
    assert c["mean_diff"] < 0
    assert c["verdict"] == "no change"
    assert "disagree" in c["note"]


def test_rows_fresh_from_a_run_may_hold_numpy_scalars():
    def to_numpy(row):
        row.update(scene=np.int64(row["scene"]), success=np.bool_(row["success"]),
                   brier=np.float64(row["brier"] + 0.05 * (row["method"] == "ds")))

    res = cmp.compare_rows(make_rows(), make_rows(change=to_numpy))
    assert [(c["metric"], c["method"], c["verdict"]) for c in res["checks"]
            if c["verdict"] != "no change"] == [("brier", "ds", "worse")] * 3


def test_undefined_values_are_dropped_and_counted():
    def change(row):
        if (row["method"], row["sensors"]) == ("ds", "sonar") and row["scene"] == 0:
            row["auc"] = None

    res = cmp.compare_rows(make_rows(), make_rows(change=change),
                           metrics=["auc", "mean_ignorance"])
    c = check(res, "auc", "ds", "sonar")
    assert (c["n_pairs"], c["n_dropped"]) == (6, 2)
    assert "defined in BASE only for 2" in c["note"]
    skipped = [c for c in res["checks"] if c["skipped"]]
    # Bayes grids have no ignorance: no paired value, reported as skipped, not as NaN.
    assert {(c["metric"], c["method"]) for c in skipped} == {("mean_ignorance", "bayes")}
    assert res["n_skipped"] == 3
    assert all(c["verdict"] == "no change" for c in skipped)


def test_benjamini_hochberg_adjustment_decides_when_asked():
    base = make_rows(change=lambda r: r.update(success=True))
    new = make_rows(change=lambda r: (r.update(success=True), flip("success", False, 6)(r)))
    assert cmp.compare_rows(base, new)["regressed"]
    res = cmp.compare_rows(base, new, adjust="bh")
    c = check(res, "success", "ds", "fused")
    # One p of 2/64 among 48 checks whose other p-values are 1: q = p * 48 / 1.
    assert c["p_adjusted"] == pytest.approx(min(1.0, 2 / 64 * 48))
    assert c["verdict"] == "no change"
    assert not res["regressed"]


# --- folders, mismatches and malformed input -------------------------------


def test_load_bench_reads_the_documented_layout(tmp_path):
    rows = make_rows(2, 1)
    run = cmp.load_bench(write_bench(tmp_path / "a", rows))
    assert run["tasks"] == [(0, 0), (1, 0)]
    assert sorted(run["rows"], key=lambda r: (r["scene"], r["method"], r["sensors"])) == sorted(
        rows, key=lambda r: (r["scene"], r["method"], r["sensors"]))
    assert run["settings"]["preset"]["no_echo"] == "skip"


def test_settings_diff_names_nested_keys():
    assert cmp.settings_diff({"preset": {"no_echo": "skip", "name": "tiny"}, "scene": "random"},
                             {"preset": {"no_echo": "free", "name": "tiny"}, "scene": "random"}
                             ) == ["preset.no_echo: 'skip' -> 'free'"]
    assert cmp.settings_diff({"a": 1}, {"a": 1}) == []


def _drop_task(rows, scene, seed):
    return [r for r in rows if (r["scene"], r["seed"]) != (scene, seed)]


@pytest.mark.parametrize(("new_rows", "needles"), [
    (_drop_task(make_rows(), 3, 1), ["task lists differ", "1 only in", "scene003_seed001"]),
    (make_rows(5, 2), ["task lists differ", "2 only in", "scene004_seed000", "scene004_seed001"]),
    ([r for r in make_rows() if r["sensors"] != "fused" or r["scene"] != 0],
     ["variants differ", "bayes/fused", "ds/fused"]),
])
def test_mismatched_runs_are_refused(tmp_path, cli, new_rows, needles):
    base = write_bench(tmp_path / "base", make_rows())
    new = write_bench(tmp_path / "new", new_rows)
    with pytest.raises(ValueError, match="differ") as info:
        cmp.compare(base, new)
    for needle in needles:
        assert needle in str(info.value)
    rc, out, err = cli("compare", base, new)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("sonarsift: error: the runs'")
    assert "Traceback" not in err
    assert out == ""


def _write(path, text):
    with open(path, "w") as fh:
        fh.write(text)


def _task(folder):
    return os.path.join(folder, "tasks", "scene000_seed000.json")


def _edit_task(folder, edit):
    with open(_task(folder)) as fh:
        data = json.load(fh)
    edit(data)
    _write(_task(folder), json.dumps(data))


MALFORMED = [
    ("no manifest", lambda f: os.remove(os.path.join(f, "manifest.json")), "no manifest.json"),
    ("manifest not JSON", lambda f: _write(os.path.join(f, "manifest.json"), "{"),
     "cannot read bench manifest"),
    ("other format", lambda f: _write(os.path.join(f, "manifest.json"), '{"format": "x"}'),
     "not a sonarsift bench manifest"),
    ("other version", lambda f: _write(os.path.join(f, "manifest.json"),
                                       '{"format": "sonarsift-bench", "version": 99}'),
     "version 99"),
    ("no tasks", lambda f: [os.remove(os.path.join(f, "tasks", n))
                            for n in os.listdir(os.path.join(f, "tasks"))], "no finished tasks"),
    ("task not JSON", lambda f: _write(_task(f), "[1,"), "cannot read bench task file"),
    ("task without rows", lambda f: _write(_task(f), '{"version": 1}'), "no 'rows' list"),
    ("task of another version", lambda f: _edit_task(f, lambda d: d.update(version=7)),
     "version 7"),
    ("row without method", lambda f: _edit_task(f, lambda d: d["rows"][0].pop("method")),
     "'method'"),
    ("seed not a number", lambda f: _edit_task(f, lambda d: d["rows"][0].update(seed="0")),
     "'seed'"),
    ("metric not a number", lambda f: _edit_task(f, lambda d: d["rows"][0].update(brier="low")),
     "brier of bayes/sonar is 'low'"),
    ("yes/no metric 0.5", lambda f: _edit_task(f, lambda d: d["rows"][0].update(success=0.5)),
     "not 0 or 1"),
    ("duplicate row", lambda f: _edit_task(f, lambda d: d["rows"].append(d["rows"][0])),
     "is also in"),
]


@pytest.mark.parametrize(("what", "damage", "needle"), MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_folders_are_one_line_errors(tmp_path, cli, what, damage, needle):
    base = write_bench(tmp_path / "base", make_rows(2, 1))
    new = write_bench(tmp_path / "new", make_rows(2, 1))
    damage(new)
    with pytest.raises(ValueError, match=re.escape(needle)):
        cmp.compare(base, new)
    rc, out, err = cli("compare", base, new, "--junit", str(tmp_path / "r.xml"))
    assert rc == 2, what
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sonarsift: error:")
    assert needle in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "r.xml").exists()


def test_a_missing_folder_is_a_one_line_error(tmp_path, cli):
    base = write_bench(tmp_path / "base", make_rows(2, 1))
    rc, _, err = cli("compare", base, str(tmp_path / "nope"))
    assert rc == 2
    assert err.startswith("sonarsift: error:")
    assert "nope" in err
    assert "not a folder" in err


BAD_OPTIONS = [
    (["--alpha", "0"], "--alpha"), (["--alpha", "1"], "--alpha"), (["--alpha", "nan"], "--alpha"),
    (["--alpha", "x"], "--alpha"), (["--metric", "brier,nope"], "nope"),
    (["--metric", "status"], "categorical"), (["--metric", "brier,,auc"], "--metric"),
    (["--min-effect", "-1"], "--min-effect"), (["--min-effect", "nan"], "--min-effect"),
    (["--min-effect", "abc"], "--min-effect"), (["--min-effect", "1,2"], "at most one"),
    (["--min-effect", "brier="], "--min-effect for brier"),
    (["--min-effect", "nope=1"], "'nope'"),
    (["--metric", "auc", "--min-effect", "brier=0.1"], "not compared"),
    (["--adjust", "holm"], "--adjust"),
]


@pytest.mark.parametrize(("argv", "needle"), BAD_OPTIONS)
def test_bad_options_exit_2_with_one_line(tmp_path, cli, argv, needle):
    base = write_bench(tmp_path / "base", make_rows(2, 1))
    rc, out, err = cli("compare", base, base, *argv)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sonarsift: error:")
    assert needle in lines[0]
    assert out == ""


def test_check_options_normalises():
    opts = cmp.check_options("brier, success", 0.1, "0.01,success=0.25")
    assert opts == {"metrics": ("brier", "success"), "alpha": 0.1,
                    "min_effect": {"brier": 0.01, "success": 0.25}, "adjust": "none"}
    assert cmp.check_options()["metrics"] == cmp.DEFAULT_METRICS
    assert set(cmp.METRIC_INFO) == set(METRICS) - {"status"}


# --- exit status, JUnit, Markdown ------------------------------------------


def test_help(cli):
    rc, out, _ = cli("compare", "--help")
    assert rc == 0
    assert "sonarsift compare" in out
    assert "--min-effect" in out
    rc, out, _ = cli("bench", "--help")
    assert rc == 0
    assert "--baseline" in out


def test_exit_status_and_reports(tmp_path, cli):
    base = write_bench(tmp_path / "base", make_rows())
    same = write_bench(tmp_path / "same", make_rows())
    worse = write_bench(tmp_path / "worse", make_rows(change=shift("auc", -0.1)), no_echo="free")
    rc, out, err = cli("compare", base, same)
    assert (rc, err) == (0, "")
    assert "0 worse" in out
    junit, md = tmp_path / "rep" / "r.xml", tmp_path / "rep" / "r.md"
    metrics = ("brier", "auc", "success", "mean_ignorance")
    rc, out, err = cli("compare", base, worse, "--junit", str(junit), "--markdown", str(md),
                       "--metric", ",".join(metrics))
    assert (rc, err) == (1, "")
    assert "auc bayes/fused: worse" in out
    assert "preset.no_echo: 'skip' -> 'free'" in out

    root = ET.parse(junit).getroot()
    (suite,) = root.iter("testsuite")
    cases = list(suite.iter("testcase"))
    assert len(cases) == len(metrics) * 6
    assert len({(c.get("classname"), c.get("name")) for c in cases}) == len(cases)
    failed = [c for c in cases if c.find("failure") is not None]
    assert [c.get("name") for c in failed] == ["auc[bayes/fused]"]
    for el in (root, suite):
        assert int(el.get("tests")) == len(cases)
        assert int(el.get("failures")) == len(failed)
        assert int(el.get("skipped")) == sum(c.find("skipped") is not None for c in cases) == 3
        assert int(el.get("errors")) == sum(c.find("error") is not None for c in cases) == 0

    text = md.read_text()
    assert "**regression**" in text
    assert "| **worse** | auc | bayes | fused |" in text
    for metric in metrics:
        png = tmp_path / "rep" / f"r_{metric}.png"
        assert f"]({png.name})" in text
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_identical_runs_write_a_clean_junit_file(tmp_path):
    base = write_bench(tmp_path / "base", make_rows())
    res = cmp.compare(base, base, metrics="brier,mean_ignorance", junit=tmp_path / "j.xml")
    root = ET.parse(tmp_path / "j.xml").getroot()
    cases = list(root.iter("testcase"))
    assert len(cases) == 12
    assert root.get("failures") == "0"
    assert int(root.get("skipped")) == 3 == res["n_skipped"]
    assert not res["regressed"]


def test_too_few_tasks_are_flagged(tmp_path, cli):
    base = write_bench(tmp_path / "base", make_rows(2, 2))
    new = write_bench(tmp_path / "new", make_rows(2, 2, change=shift("brier", 0.05)))
    rc, out, _ = cli("compare", base, new)
    assert rc == 0  # 4 pairs: the smallest possible p is 2/16
    assert "smallest possible p-value is 0.125" in out


def test_bench_compare_options_need_a_baseline_and_a_valid_one(tmp_path, cli):
    out = tmp_path / "out"
    rc, _, err = cli("bench", "--metric", "brier", "--out", str(out))
    assert rc == 2
    assert "--metric need --baseline" in err
    base = write_bench(tmp_path / "base", make_rows(2, 1))
    for argv, needle in ((["--baseline", str(tmp_path / "nope")], "not a folder"),
                         (["--baseline", base, "--scenes", "3", "--seeds", "1"],
                          "scene002_seed000"),
                         (["--baseline", base, "--scenes", "2", "--seeds", "1", "--alpha", "5"],
                          "--alpha")):
        rc, _, err = cli("bench", *argv, "--preset", "tiny", "--out", str(out))
        assert rc == 2
        assert err.count("\n") == 1
        assert needle in err
        # Refused before the run: nothing was started or written.
        assert not out.exists()


@needs_world
@pytest.mark.slow
@pytest.mark.gl
def test_bench_baseline_end_to_end(tmp_path, cli):
    base, new = tmp_path / "base", tmp_path / "new"
    rc, _, err = cli("bench", "--preset", "tiny", "--scenes", "1", "--seeds", "1",
                     "--out", str(base))
    assert rc == 0, err
    # The same task again: its file is taken over (the bench resumes it, run
    # to run determinism is the ray test's), so the gate compares equal rows.
    shutil.copytree(base / "tasks", new / "tasks")
    shutil.copy(base / "manifest.json", new / "manifest.json")
    rc, out, err = cli("bench", "--preset", "tiny", "--scenes", "1", "--seeds", "1",
                       "--out", str(new), "--baseline", str(base), "--junit",
                       str(tmp_path / "j.xml"))
    assert rc == 0, err
    assert "0 tasks run, 1 already done" in out
    assert "0 worse, 0 better" in out
    assert ET.parse(tmp_path / "j.xml").getroot().get("failures") == "0"


# --- power -----------------------------------------------------------------


def brute_sign_power(n, p_worse, p_better, alpha=0.05):
    """Sum over every (worse, better, tie) count of n tasks: P(count) · [p < alpha, worse wins]."""
    total = 0.0
    for w in range(n + 1):
        for b in range(n - w + 1):
            if w > b and sign_p(w, w + b) < alpha:
                total += (math.comb(n, w) * math.comb(n - w, b) * p_worse ** w * p_better ** b
                          * (1 - p_worse - p_better) ** (n - w - b))
    return total


def test_sign_test_power_by_hand():
    assert cmp.sign_test_power(6, 1.0) == pytest.approx(1.0)
    assert cmp.sign_test_power(5, 1.0) == 0.0  # min p = 2/32
    # Six discordant pairs reject only when all six are worse.
    assert cmp.sign_test_power(6, 0.9, 0.1) == pytest.approx(0.9 ** 6)
    # Seven tasks, half tied: only 6 of 6 or 7 of 7 worse rejects: (7 + 1) / 2^7.
    assert cmp.sign_test_power(7, 0.5) == pytest.approx(8 / 128)
    assert cmp.pairs_needed("sign", p_worse=1.0) == 6


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 14), st.floats(0, 1), st.floats(0, 1))
@example(7, 1.1e-308, 0.0)  # a probability near the smallest float
def test_sign_test_power_equals_brute_force(n, a, b):
    p_worse, p_better = a * (1 - b), a * b
    assert cmp.sign_test_power(n, p_worse, p_better) == pytest.approx(
        brute_sign_power(n, p_worse, p_better), abs=1e-12)


def test_wilcoxon_power_limits():
    assert cmp.wilcoxon_power(5, 10.0) == 0.0  # 5 pairs cannot reach p < 0.05
    assert cmp.wilcoxon_power(6, 10.0, reps=200) == 1.0
    # No effect: "worse" is found in about alpha / 2 of the draws, never more than alpha.
    assert cmp.wilcoxon_power(12, 0.0, reps=4000) < 0.035
    assert cmp.wilcoxon_power(12, 0.8, reps=500, seed=3) == cmp.wilcoxon_power(
        12, 0.8, reps=500, seed=3)
    # A t-test needs about 15 pairs for d = 0.8; Wilcoxon (95 % as efficient) a few more.
    n = cmp.pairs_needed("wilcoxon", effect_size=0.8, reps=1000)
    assert 12 <= n <= 20
    with pytest.raises(ValueError, match="test"):
        cmp.pairs_needed("t")
