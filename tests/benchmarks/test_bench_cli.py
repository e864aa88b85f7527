"""The command line without the simulator: help, usage errors, results folders, perf, summaries."""

import io
import json
import math
import subprocess
import sys
import types

import numpy as np
import pytest
from _bench_helpers import snapshot

from sonarsift.benchmarks.perf import perf
from sonarsift.cli import build_parser
from sonarsift.experiment.survey import map_for_planning
from sonarsift.experiment.sweep import BENCH_VERSION, summarize

SUBCOMMANDS = ("reproduce", "bench", "perf", "record", "map", "compare")


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_help_on_every_subcommand(cli, sub):
    rc, out, _ = cli(sub, "--help")
    assert rc == 0
    assert f"sonarsift {sub}" in out
    assert "--" in out


def test_python_m_benchmarks_is_the_same_command():
    res = subprocess.run([sys.executable, "-m", "sonarsift", "--help"], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0
    for sub in SUBCOMMANDS:
        assert sub in res.stdout


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["bench", "--seeds", "0"], "--seeds"),
        (["bench", "--scenes", "-1"], "--scenes"),
        (["bench", "--workers", "two"], "--workers"),
        (["reproduce", "--start", "1,2"], "--start"),
        (["reproduce", "--goal", "1,nan"], "--goal"),
        (["reproduce", "--preset", "huge"], "--preset"),
        (["record"], "--out"),
        (["frobnicate"], "frobnicate"),
    ],
)
def test_usage_errors_are_one_line(cli, argv, needle):
    rc, out, err = cli(*argv)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sonarsift: error:")
    assert needle in lines[0]
    assert "Traceback" not in err
    assert out == ""


def _results_folder(tmp_path, version):
    d = tmp_path / "res"
    (d / "tasks").mkdir(parents=True)
    (d / "manifest.json").write_text(json.dumps({"format": "sonarsift-bench",
                                                 "version": version, "settings": {}}))
    (d / "tasks" / "scene000_seed000.json").write_text(json.dumps({"version": version, "rows": []}))
    (d / "results.csv").write_text("scene,seed\n0,0\n")
    return d


def test_incompatible_results_folder_is_refused_and_left_alone(cli, tmp_path):
    d = _results_folder(tmp_path, BENCH_VERSION + 41)
    before = snapshot(d)
    rc, _, err = cli("bench", "--scenes", "1", "--seeds", "1", "--out", str(d))
    assert rc == 1
    assert len(err.strip().splitlines()) == 1
    assert err.startswith("sonarsift: error:")
    assert "version" in err
    assert snapshot(d) == before


def test_other_settings_are_refused(cli, tmp_path):
    d = _results_folder(tmp_path, BENCH_VERSION)  # same version, settings {} differ
    before = snapshot(d)
    rc, _, err = cli("bench", "--scenes", "1", "--seeds", "1", "--out", str(d))
    assert rc == 1
    assert "other settings" in err
    assert len(err.strip().splitlines()) == 1
    assert snapshot(d) == before


def test_foreign_nonempty_folder_is_refused(cli, tmp_path):
    d = tmp_path / "mine"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    rc, _, err = cli("bench", "--scenes", "1", "--seeds", "1", "--out", str(d))
    assert rc == 1
    assert "not empty" in err
    assert (d / "thesis.tex").read_text() == "precious"
    assert sorted(p.name for p in d.iterdir()) == ["thesis.tex"]


def test_unwritable_out_is_one_line_error(cli, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, _, err = cli("bench", "--scenes", "1", "--seeds", "1", "--out", str(blocker / "sub"))
    assert rc == 1
    assert err.startswith("sonarsift: error:")
    assert len(err.strip().splitlines()) == 1
    assert blocker.read_text() == "x"


def test_ray_backend_without_ray_is_one_line_error(cli, tmp_path):
    pytest.importorskip("numpy")
    try:
        import ray  # noqa: F401

        pytest.skip("ray is installed")
    except ImportError:
        pass
    rc, _, err = cli("bench", "--backend", "ray", "--out", str(tmp_path / "r"))
    assert rc == 1
    assert "ray" in err.lower()
    assert not (tmp_path / "r").exists()


def test_perf_tolerates_missing_and_failing_modules(monkeypatch):
    good = types.ModuleType("sonarsift.benchmarks.bench_fake_good")
    good.run = lambda quick=False: [{"what": "thing per call", "value": 2.5, "unit": "ms",
                                     "reference": 250.0, "ratio": 100.0, "target": ">= 100x"}]
    bad = types.ModuleType("sonarsift.benchmarks.bench_fake_bad")

    def boom(quick=False):
        raise RuntimeError("no GL here")

    bad.run = boom
    monkeypatch.setitem(sys.modules, "sonarsift.benchmarks.bench_fake_good", good)
    monkeypatch.setitem(sys.modules, "sonarsift.benchmarks.bench_fake_bad", bad)
    buf = io.StringIO()
    rows = perf(quick=True, modules=["bench_fake_good", "bench_does_not_exist", "bench_fake_bad"],
                stream=buf, isolate=False)
    text = buf.getvalue()
    assert [r["what"] for r in rows] == ["thing per call"]
    assert "thing per call" in text
    assert "2.5 ms" in text
    assert "250 ms" in text
    assert "100" in text
    assert "bench_does_not_exist: not available" in text
    assert "bench_fake_bad: failed (RuntimeError: no GL here)" in text


def test_perf_isolated_reports_a_missing_module_in_one_line():
    buf = io.StringIO()
    rows = perf(modules=["bench_does_not_exist"], stream=buf, timeout=60)
    assert rows == []
    assert "bench_does_not_exist: not available" in buf.getvalue()


def test_map_metrics_on_hand_made_maps():
    from sonarsift import fusion

    truth = np.zeros((6, 8), bool)
    truth[2:4, 3:6] = True
    perfect = fusion.map_metrics(truth.astype(np.float32), truth)
    assert perfect["brier"] == pytest.approx(0.0)
    assert perfect["auc"] == pytest.approx(1.0)
    assert perfect["balanced_accuracy"] == pytest.approx(1.0)
    assert perfect["iou_occupied"] == pytest.approx(1.0)
    half = fusion.map_metrics(np.full(truth.shape, 0.5, np.float32), truth)
    assert half["brier"] == pytest.approx(0.25)
    assert half["cross_entropy"] == pytest.approx(math.log(2.0), rel=1e-6)
    assert half["auc"] == pytest.approx(0.5)


def test_mass_layers_become_planning_maps():
    m_o = np.array([[0.9, 0.0, 0.1]], np.float32)
    m_e = np.array([[0.0, 0.0, 0.8]], np.float32)
    m_oe = 1 - m_o - m_e
    maps = {"ds_m_o": m_o, "ds_m_e": m_e, "ds_m_oe": m_oe, "bayes_fused": m_o}
    np.testing.assert_allclose(map_for_planning("ds_m_o", maps), m_o)
    np.testing.assert_allclose(map_for_planning("ds_m_e", maps), [[1.0, 1.0, 0.2]], atol=1e-6)
    # occupied -> blocked, no evidence -> blocked, known empty -> free
    np.testing.assert_allclose(map_for_planning("ds_m_oe", maps), [[0.9, 1.0, 0.1]], atol=1e-6)
    with pytest.raises(ValueError, match="no planning map"):
        map_for_planning("ds_m_x", maps)


def _row(scene, seed, method, sensors, brier, success):
    return {"scene": scene, "seed": seed, "method": method, "sensors": sensors,
            "brier": brier, "success": success}


def test_summary_means_cis_and_paired_differences():
    rows = []
    bayes = [0.10, 0.12, 0.14, 0.16]
    ds = [0.11, 0.14, 0.17, 0.20]
    for i, (b, d) in enumerate(zip(bayes, ds, strict=True)):
        for sensors in ("sonar", "sift", "fused"):
            rows.append(_row(i, 0, "bayes", sensors, b, True))
            rows.append(_row(i, 0, "ds", sensors, d, i % 2 == 0))
    s = summarize(rows)
    fused = {(r["method"]): r for r in s["means"]["brier"] if r["sensors"] == "fused"}
    assert fused["bayes"]["mean"] == pytest.approx(0.13)
    # t-interval by hand: sd of (0.10, 0.12, 0.14, 0.16) = 0.0258199, t(0.975, 3) = 3.182446
    h = 3.182446 * 0.0258199 / 2
    assert fused["bayes"]["ci_low"] == pytest.approx(0.13 - h, rel=1e-4)
    assert fused["bayes"]["ci_high"] == pytest.approx(0.13 + h, rel=1e-4)
    succ = {r["method"]: r for r in s["means"]["success"] if r["sensors"] == "sonar"}
    assert succ["ds"]["mean"] == pytest.approx(0.5)
    assert succ["bayes"]["mean"] == 1.0
    pair = next(p for p in s["paired"] if p["metric"] == "brier" and p["sensors"] == "fused")
    assert pair["n"] == 4
    assert pair["mean"] == pytest.approx(-0.025)
    # Wilcoxon exact two-sided p for 4 differences all of one sign: 2/16.
    assert pair["p_value"] == pytest.approx(0.125)


def test_summary_with_one_pair_has_no_ci_or_p():
    rows = [_row(0, 0, "bayes", s, 0.1, True) for s in ("sonar", "sift", "fused")]
    rows += [_row(0, 0, "ds", s, 0.2, False) for s in ("sonar", "sift", "fused")]
    s = summarize(rows)
    pair = next(p for p in s["paired"] if p["metric"] == "brier")
    assert pair["n"] == 1
    assert pair["mean"] == pytest.approx(-0.1)
    assert math.isnan(pair["ci_low"])
    assert math.isnan(pair["p_value"])


def test_parser_builds_without_heavy_imports():
    code = ("import sys; from sonarsift.cli import build_parser; build_parser(); "
            "heavy = ('mujoco', 'sonarsift.sim', 'cv2', 'matplotlib'); "
            "bad = [m for m in heavy if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    assert build_parser().prog == "sonarsift"


def test_preset_choices_match_the_presets():
    # The parser lists them without importing numpy; they must not drift apart.
    from sonarsift import sim
    from sonarsift.cli import FAMILIES, PRESET_NAMES, SURVEY_MODES
    from sonarsift.experiment import survey

    assert sorted(PRESET_NAMES) == sorted(survey.PRESETS)
    assert SURVEY_MODES == survey.SURVEY_MODES
    assert FAMILIES == sim.SCENE_FAMILIES
