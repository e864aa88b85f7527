"""The fusion-rule flags of ``reproduce``, ``bench`` and ``map``, and what each run records.

``map`` and ``bench`` are exercised on hand-made recordings and results folders
(no simulator), where the answer is known: a recording without stereo has a
vacuous SIFT grid, so the fused maps of each rule are the sonar maps through
that rule's formula; a bench folder whose tasks hold chosen per-rule scores
has a summary that can be computed by hand.
"""

import dataclasses
import json

import numpy as np
import pytest
from _bench_helpers import needs_world, snapshot

from sonarsift import fusion
from sonarsift.experiment.reproduce import PAPER_PIPELINE
from sonarsift.experiment.survey import METHODS, SENSORS, get_preset
from sonarsift.experiment.sweep import BENCH_VERSION, METRICS, task_fusion


def _one_usage_error(rc, err, *needles):
    assert rc == 2, (rc, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sonarsift: error:"), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def _one_run_error(rc, err, *needles):
    assert rc == 1, (rc, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sonarsift: error:"), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_flag_choices_match_the_fusion_rules():
    from sonarsift import cli as sonarsift_cli

    assert sonarsift_cli.BAYES_RULES == fusion.BAYES_RULES
    assert sonarsift_cli.DS_RULES == fusion.DS_RULES


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["reproduce", "--bayes-fusion", "mean"], ["--bayes-fusion", "invalid choice"]),
        (["bench", "--ds-fusion", "yager"], ["--ds-fusion", "invalid choice"]),
        (["reproduce", "--reliability", "1.5,0.5"], ["--reliability", "[0, 1]"]),
        (["bench", "--reliability", "0.5"], ["--reliability", "SONAR,SIFT"]),
        (["map", "rec.npz", "--reliability", "a,b"], ["--reliability", "SONAR,SIFT"]),
        (["map", "rec.npz", "--reliability", "nan,1"], ["--reliability"]),
    ],
)
def test_bad_fusion_flags_are_one_usage_error(cli, tmp_path, argv, needles):
    out = tmp_path / "out"
    rc, _, err = cli(*argv, "--out", str(out))
    _one_usage_error(rc, err, *needles)
    assert not out.exists()


# --- map ----------------------------------------------------------------------------

SPEC = {"origin": [-2.0, -2.0], "resolution": 0.1, "shape": [50, 60]}


def _write_recording(path, mapper=None):
    """Sonar only (three 16-beam scans with 1.5 m echoes around (1.0-1.2, 1.0))."""
    scans = []
    for i in range(3):
        theta = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
        poses = np.column_stack([np.full(16, 1.0 + 0.1 * i), np.full(16, 1.0), theta])
        scans.append(fusion.SonarScan(ranges=np.full(16, 1.5), poses=poses, aperture=0.4,
                                      min_range=0.1, max_range=3.0, time=0.1 * i))
    poses = np.array([[0.1 * i, 1.0 + 0.1 * i, 1.0, 0.0] for i in range(3)])
    settings = {"spec": SPEC, **({"mapper": mapper} if mapper is not None else {})}
    fusion.save_recording(path, fusion.Recording(scans=scans, poses=poses, settings=settings))
    return path


def _map(cli, rec, out, *flags):
    rc, _, err = cli("map", str(rec), "--out", str(out), *flags)
    assert rc == 0, err
    saved = fusion.load_maps(out / "maps.npz")
    info = json.loads((out / "map_info.json").read_text())
    return saved, info


def test_map_applies_the_chosen_rules_and_records_them(cli, tmp_path):
    rec = _write_recording(tmp_path / "rec.npz", mapper={"t_o": 0.9})
    saved, info = _map(cli, rec, tmp_path / "paper")
    assert info["fusion"] == fusion.FusionConfig().to_dict()
    lay = saved.layers
    ps = lay["bayes_sonar"]
    assert np.any(ps > 0.5)
    assert np.all(lay["bayes_sift"] == 0.5)  # no stereo: the SIFT grids are vacuous
    # The paper's rule with a neutral SIFT grid is the threshold rule of the sonar map.
    np.testing.assert_allclose(lay["bayes_fused"], fusion.threshold(ps, 0.9), atol=1e-6)

    saved, info = _map(cli, rec, tmp_path / "rules", "--bayes-fusion", "logodds",
                       "--ds-fusion", "discounted", "--reliability", "0.5,1")
    want = {"bayes": "logodds", "ds": "discounted", "t_o": 0.9, "reliability": [0.5, 1.0]}
    assert info["fusion"] == want
    assert saved.settings["mapper"]["fusion"] == want
    lay = saved.layers
    # Log-odds sum with log-odds 0 for SIFT: the sonar map itself.
    np.testing.assert_allclose(lay["bayes_fused"], lay["bayes_sonar"], atol=1e-6)
    # Discounting the sonar by 1/2 against vacuous SIFT: BetP = (BetP_sonar - 1/2)/2 + 1/2.
    np.testing.assert_allclose(lay["ds_fused"], 0.5 * (lay["ds_sonar"] - 0.5) + 0.5, atol=1e-6)
    assert not np.allclose(lay["ds_fused"], lay["ds_sonar"], atol=1e-3)


def test_map_uses_the_recorded_rules_unless_overridden(cli, tmp_path):
    recorded = {"t_o": 0.8, "fusion": {"bayes": "weighted_logodds", "ds": "discounted",
                                       "t_o": 0.8, "reliability": [0.7, 0.6]}}
    rec = _write_recording(tmp_path / "rec.npz", mapper=recorded)
    _, info = _map(cli, rec, tmp_path / "as_recorded")
    assert info["fusion"] == recorded["fusion"]
    _, info = _map(cli, rec, tmp_path / "override", "--ds-fusion", "dempster")
    assert info["fusion"] == {**recorded["fusion"], "ds": "dempster"}


@pytest.mark.parametrize(
    ("mapper", "needles"),
    [
        ({"fusion": {"bayes": "mean"}}, ["'mapper.fusion'", "t_o, logodds, weighted_logodds"]),
        ({"fusion": {"alpha": 0.5}}, ["'mapper.fusion'", "alpha"]),
        ({"fusion": "logodds"}, ["'mapper.fusion' must be an object"]),
        ({"t_o": 0.7, "fusion": {"t_o": 0.8}}, ["'mapper.t_o'", "differs"]),
    ],
)
def test_map_refuses_bad_recorded_rules(cli, tmp_path, mapper, needles):
    rec = _write_recording(tmp_path / "rec.npz", mapper=mapper)
    out = tmp_path / "out"
    rc, _, err = cli("map", str(rec), "--out", str(out))
    _one_run_error(rc, err, str(rec), *needles)
    assert not (out / "maps.npz").exists()


# --- reproduce ----------------------------------------------------------------------


@needs_world
def test_reproduce_records_the_rules_and_scores_every_rule(cli, tmp_path):
    out = tmp_path / "out"
    rc, _, err = cli("reproduce", "--preset", "tiny", "--bayes-fusion", "logodds",
                     "--ds-fusion", "discounted", "--reliability", "0.8,0.6", "--out", str(out))
    assert rc == 0, err
    metrics = json.loads((out / "metrics.json").read_text())
    want = {"bayes": "logodds", "ds": "discounted", "t_o": 0.9, "reliability": [0.8, 0.6]}
    assert metrics["run"]["fusion"] == want
    rules = metrics["fusion_rules"]
    assert set(rules["bayes"]) == set(fusion.BAYES_RULES)
    assert set(rules["ds"]) == set(fusion.DS_RULES)
    # The run's own fused maps are the rows of its rules in the rule table.
    for key in ("brier", "auc", "cross_entropy"):
        assert rules["bayes"]["logodds"][key] == metrics["maps"]["bayes_fused"][key]
        assert rules["ds"]["discounted"][key] == metrics["maps"]["ds_fused"][key]
    # The rules really differ on a real survey.
    assert rules["bayes"]["t_o"]["brier"] != rules["bayes"]["logodds"]["brier"]
    assert rules["ds"]["dempster"]["brier"] != rules["ds"]["discounted"]["brier"]
    saved = fusion.load_maps(out / "maps.npz")
    assert saved.settings["mapper"]["fusion"] == want
    assert saved.settings["preset"]["bayes_fusion"] == "logodds"
    report = (out / "report.md").read_text()
    assert "Bayes `logodds`, DS `discounted`" in report
    assert "## The fused maps under every fusion rule" in report


# --- bench: hand-made results folders ----------------------------------------------


#: Bayes Brier per task and rule, DS likewise: task i has these plus 0.01 i.
BRIER = {"bayes": {"t_o": 0.30, "logodds": 0.20, "weighted_logodds": 0.25},
         "ds": {"dempster": 0.22, "discounted": 0.21}}


def _rule_scores(i):
    return {method: {rule: {"brier": b + 0.01 * i, "auc": 0.8, "cross_entropy": None}
                     for rule, b in per.items()}
            for method, per in BRIER.items()}


def _folder(tmp_path, name, preset, *, old=False, fusion_of_task=None, n=3):
    """A finished bench folder of ``n`` tasks (scenes 0..n-1, seed 0) for ``preset``."""
    d = tmp_path / name
    (d / "tasks").mkdir(parents=True)
    pdict = dataclasses.asdict(preset)
    if old:  # as written before presets had fusion and model settings
        for k in ("bayes_fusion", "ds_fusion", "t_o", "reliability", "sonar_inverse",
                  "sift_inverse"):
            del pdict[k]
    (d / "manifest.json").write_text(json.dumps(
        {"format": "sonarsift-bench", "version": BENCH_VERSION,
         "settings": {"preset": pdict, "scene": "random"}}))
    for i in range(n):
        rows = []
        for method in METHODS:
            for sensors in SENSORS:
                row = {"scene": i, "seed": 0, "method": method, "sensors": sensors}
                row.update({m: 0.5 for m in METRICS})
                row.update(success=True, collision=False, plan_reached=True, drive_reached=True,
                           status="reached", closed_success=None, closed_collision=None,
                           closed_time_s=None)
                rows.append(row)
        task = {"scene": i, "seed": 0, "preset": preset.name, "no_echo": preset.no_echo}
        info = {"n_scans": 10}
        if not old:
            task["fusion"] = {**task_fusion(preset), **(fusion_of_task or {})}
            info["fusion_rules"] = _rule_scores(i)
        (d / "tasks" / f"scene{i:03d}_seed000.json").write_text(json.dumps(
            {"version": BENCH_VERSION, "task": task, "rows": rows, "info": info}))
    return d


FLAGS = ("--bayes-fusion", "logodds", "--ds-fusion", "discounted", "--reliability", "0.8,0.8")
RULES = get_preset("tiny", bayes_fusion="logodds", ds_fusion="discounted",
                   reliability=(0.8, 0.8))


def _bench(cli, d, *flags, scenes=3):
    return cli("bench", "--scenes", str(scenes), "--seeds", "1", "--preset", "tiny", *flags,
               "--out", str(d))


def test_bench_summarises_every_rule_against_the_papers(cli, tmp_path, no_workers):
    d = _folder(tmp_path, "res", RULES)
    tasks = snapshot(d / "tasks")
    rc, out, err = _bench(cli, d, *FLAGS)
    assert rc == 0, err
    assert "0 tasks run, 3 already done" in out
    assert snapshot(d / "tasks") == tasks
    summary = json.loads((d / "summary.json").read_text())
    assert summary["fusion"] == {"bayes": "logodds", "ds": "discounted", "t_o": 0.9,
                                 "reliability": [0.8, 0.8]}
    table = {(r["method"], r["rule"], r["metric"]): r for r in summary["fusion_rules"]}
    assert {(m, r) for m, r, _ in table} == {(m, r) for m, per in BRIER.items() for r in per}
    for method, per in BRIER.items():
        paper = "t_o" if method == "bayes" else "dempster"
        for rule, b in per.items():
            e = table[(method, rule, "brier")]
            assert e["n"] == 3
            assert e["mean"] == pytest.approx(b + 0.01)  # tasks 0, 1, 2
            # Every task differs from the paper's rule by the same amount: a zero-width CI.
            assert e["diff"] == pytest.approx(b - per[paper])
            assert e["diff_ci_low"] == pytest.approx(b - per[paper])
            assert e["diff_ci_high"] == pytest.approx(b - per[paper])
            # Signed-rank test: no difference gives 1; three equal differences of one
            # sign are the most extreme of the 2**3 sign patterns, two-sided 2/8.
            assert e["p_value"] == pytest.approx(1.0 if rule == paper else 0.25)
            assert table[(method, rule, "auc")]["mean"] == pytest.approx(0.8)
            assert table[(method, rule, "cross_entropy")]["n"] == 0  # null is not counted
    md = (d / "summary.md").read_text()
    assert "## The fused maps under every fusion rule" in md
    assert "Bayes `logodds`, DS `discounted`" in md


def test_bench_resumes_a_folder_from_before_the_fusion_settings(cli, tmp_path, no_workers):
    # Such a folder ran the paper's pipeline: resumed with it, it is taken as
    # it is; with the presets' defaults now (measured models, log-odds) it is
    # refused, naming what differs.
    paper = dataclasses.replace(get_preset("tiny"), **PAPER_PIPELINE)
    d = _folder(tmp_path, "old", paper, old=True)
    before = snapshot(d)
    rc, _, err = _bench(cli, d)
    _one_run_error(rc, err, "other settings", "bayes_fusion")
    assert snapshot(d) == before
    rc, out, err = _bench(cli, d, "--sonar-model", "paper", "--sift-model", "paper",
                          "--bayes-fusion", "t_o", "--low-band", "off")
    assert rc == 0, err
    assert "0 tasks run, 3 already done" in out
    summary = json.loads((d / "summary.json").read_text())
    assert summary["fusion"]["bayes"] == "t_o"
    assert summary["fusion_rules"]
    assert all(r["n"] == 0 and r["mean"] is None for r in summary["fusion_rules"])
    # Other rules than the ones it was run with: refused, nothing changed.
    before = snapshot(d)
    rc, _, err = _bench(cli, d, "--sonar-model", "paper", "--sift-model", "paper",
                        "--bayes-fusion", "logodds", "--low-band", "off")
    _one_run_error(rc, err, "other settings", "bayes_fusion")
    assert snapshot(d) == before


def test_bench_refuses_a_task_of_other_rules_or_with_bad_rule_scores(cli, tmp_path,
                                                                     no_workers):
    other = {"bayes_fusion": "t_o", "ds_fusion": "discounted", "t_o": 0.9,
             "reliability": [0.8, 0.8]}
    d = _folder(tmp_path, "mixed", RULES, fusion_of_task=other)
    before = snapshot(d)
    rc, _, err = _bench(cli, d, *FLAGS)
    _one_run_error(rc, err, "scene000_seed000.json", "fusion")
    assert snapshot(d) == before

    d = _folder(tmp_path, "bad", RULES)
    path = d / "tasks" / "scene001_seed000.json"
    data = json.loads(path.read_text())
    data["info"]["fusion_rules"]["bayes"]["mean"] = {"brier": 0.1}
    path.write_text(json.dumps(data))
    rc, _, err = _bench(cli, d, *FLAGS)
    _one_run_error(rc, err, "scene001_seed000.json", "unknown rule 'mean'")

    data["info"]["fusion_rules"]["bayes"] = {"t_o": {"brier": "low"}}
    path.write_text(json.dumps(data))
    rc, _, err = _bench(cli, d, *FLAGS)
    _one_run_error(rc, err, "scene001_seed000.json", "fusion_rules.bayes.t_o.brier")


def test_compare_names_the_rules_that_differ(cli, tmp_path):
    base = _folder(tmp_path, "paper", get_preset("tiny", bayes_fusion="t_o"))
    new = _folder(tmp_path, "rules", RULES)
    rc, out, err = cli("compare", str(base), str(new))
    assert rc == 0, err  # the rows are the same here: nothing got worse
    assert "preset.bayes_fusion: 't_o' -> 'logodds'" in out
    assert "preset.ds_fusion: 'dempster' -> 'discounted'" in out
