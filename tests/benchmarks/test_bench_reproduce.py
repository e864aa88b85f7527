"""``sonarsift reproduce --preset fast`` end to end (what CI runs), and its bad inputs."""

import json

import pytest
from _bench_helpers import needs_world, snapshot

pytestmark = [pytest.mark.slow, pytest.mark.gl, needs_world]

MAP_KEYS = {"brier", "cross_entropy", "auc", "balanced_accuracy", "iou_occupied", "coverage"}
PATH_KEYS = {"status", "reached", "collision", "length_m", "length_ratio"}
FILES = ("ground_truth.png", "world_overview.png", "fig5_bayes_fused.png", "fig6_ds_m_o.png",
         "fig7_ds_m_e.png", "fig8_ds_m_oe.png", "fig9_ds_pignistic.png", "maps_overview.png",
         "metrics.json", "report.md", "maps.npz", "nav2/bayes_fused.pgm", "nav2/bayes_fused.yaml",
         "nav2/ds_fused.pgm", "nav2/ds_fused.yaml")


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory):
    from sonarsift.cli import main

    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--preset", "fast", "--out", str(out)]) == 0
    return out, json.loads((out / "metrics.json").read_text())


def test_every_file_exists(fast_run):
    out, _ = fast_run
    for name in FILES:
        p = out / name
        assert p.is_file(), name
        assert p.stat().st_size > 0, name
    assert (out / "fig5_bayes_fused.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (out / "report.md").read_text()
    for name in FILES:
        if name.endswith(".png"):
            assert f"]({name})" in report


def test_metrics_schema_is_complete(fast_run):
    _, m = fast_run
    assert set(m["maps"]) == {f"{a}_{b}" for a in ("bayes", "ds")
                              for b in ("sonar", "sift", "fused")}
    for key, entry in m["maps"].items():
        assert MAP_KEYS <= set(entry), key
        assert 0.0 <= entry["brier"] <= 1.0
        assert 0.0 <= entry["coverage"] <= 1.0
    assert set(m["paths"]) == {"bayes_fused", "ds_fused", "ds_m_o", "ds_m_e", "ds_m_oe"}
    # The planning inflation is a named setting, recorded with the run.
    from sonarsift import sim
    from sonarsift.experiment.survey import get_preset

    # Derived from the robot's MJCF: its half-width plus half a map cell.
    geometry = sim.robot_geometry()
    assert get_preset("fast").plan_robot_radius is None
    assert m["run"]["plan_robot_radius"] == pytest.approx(
        geometry.half_width + 0.5 * get_preset("fast").resolution)
    assert m["run"]["truth_robot_radius"] == pytest.approx(geometry.half_width)
    for key, entry in m["paths"].items():
        assert PATH_KEYS <= set(entry), key
        assert isinstance(entry["reached"], bool)
        assert isinstance(entry["collision"], bool)
        assert entry["length_m"] >= 0.0


def test_saved_maps_and_nav2_match_the_metrics(fast_run):
    import numpy as np

    from sonarsift import fusion

    out, _ = fast_run
    saved = fusion.load_maps(out / "maps.npz")
    prob, spec = fusion.import_nav2(out / "nav2" / "bayes_fused.yaml")
    assert spec.shape == saved.spec.shape
    truth = saved.layers["ground_truth"] > 0.5
    # nav2 trinary: occupied cells of the export are where the fused map is >= 0.65
    assert np.array_equal(prob >= 0.65 - 1e-6, saved.layers["bayes_fused"] >= 0.65)
    assert truth.any()
    assert (~truth).any()


def test_ds_fused_map_beats_sonar_only_on_brier(fast_run):
    # The paper's claim, with the paper's pipeline (reported beside the
    # presets' calibrated models).
    _, m = fast_run
    assert m["run"]["sonar_model"] == "calibrated"
    paper = m["paper_model"]
    assert (paper["sonar_model"], paper["sift_model"], paper["bayes_fusion"]) == (
        "paper", "paper", "t_o")
    assert paper["maps"]["ds_fused"]["brier"] < paper["maps"]["ds_sonar"]["brier"]


def test_a_paper_pipeline_run_reports_nothing_beside_it(cli, tmp_path):
    rc, _, err = cli("reproduce", "--preset", "tiny", "--sonar-model", "paper",
                     "--sift-model", "paper", "--bayes-fusion", "t_o", "--low-band", "off",
                     "--out", str(tmp_path))
    assert rc == 0, err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["paper_model"] is None
    assert "side by side" not in (tmp_path / "report.md").read_text()


def test_a_calibrated_run_reports_the_paper_models_beside_it(cli, tmp_path):
    rc, _, err = cli("reproduce", "--preset", "tiny", "--sonar-model", "calibrated",
                     "--sift-model", "paper", "--bayes-fusion", "t_o", "--out", str(tmp_path))
    assert rc == 0, err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["run"]["sonar_model"] == "calibrated"
    paper = m["paper_model"]
    assert paper["sonar_model"] == "paper"
    assert set(paper["maps"]) == set(m["maps"]) == set(paper["maps_visible"])
    # Only the sonar model differs: the SIFT-only maps are the same maps, the sonar
    # maps are not.
    for k in ("bayes_sift", "ds_sift"):
        assert paper["maps"][k] == m["maps"][k]
    assert paper["maps"]["bayes_sonar"] != m["maps"]["bayes_sonar"]
    assert "The paper's inverse models, side by side" in (tmp_path / "report.md").read_text()


@pytest.mark.xfail(strict=True, reason=(
    "measured, not loosened: the paper's Bayes rule (eqs. 4-5, rule 1; T_o = 0.9) sets P = 1 "
    "wherever either grid passes T_o and stretches [1/2, T_o] towards 1, so the fused Bayes map "
    "is over-confident and scores a worse Brier than sonar alone on the office (fast preset, "
    "seed 0, the paper's pipeline replayed beside the default run; `sonarsift reproduce` "
    "prints both in report.md)"))
def test_bayes_fused_map_beats_sonar_only_on_brier(fast_run):
    _, m = fast_run
    paper = m["paper_model"]["maps"]
    assert paper["bayes_fused"]["brier"] < paper["bayes_sonar"]["brier"]


def test_unknown_scene_is_one_line_error_and_nothing_lost(cli, fast_run):
    out, _ = fast_run
    before = snapshot(out)
    rc, _, err = cli("reproduce", "--scene", "no_such_scene.xml", "--out", str(out))
    assert rc == 1
    assert err.startswith("sonarsift: error:")
    assert len(err.strip().splitlines()) == 1
    assert "no_such_scene" in err
    assert snapshot(out) == before


def test_unwritable_out_is_one_line_error(cli, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, _, err = cli("reproduce", "--preset", "tiny", "--out", str(blocker / "out"))
    assert rc == 1
    assert err.startswith("sonarsift: error:")
    assert len(err.strip().splitlines()) == 1
    assert blocker.read_text() == "x"


def test_no_echo_rule_reaches_the_sonar_model(tmp_path):
    """--no-echo skip: recorded in metrics.json and the saved maps, and it changes the sonar map.

    With skip, a reading with no echo adds no evidence at all, so the sonar grid
    observes a subset of the cells the default rule (free) observes.
    """
    import numpy as np

    from sonarsift import fusion
    from sonarsift.cli import main

    runs = {}
    for rule in ("free", "skip"):
        out = tmp_path / rule
        assert main(["reproduce", "--preset", "tiny", "--no-echo", rule, "--out", str(out)]) == 0
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["run"]["no_echo"] == rule
        saved = fusion.load_maps(out / "maps.npz")
        assert json.dumps(saved.settings).count(f'"no_echo": "{rule}"') >= 1
        runs[rule] = saved.layers["bayes_sonar"]
    seen_free = runs["free"] != 0.5
    seen_skip = runs["skip"] != 0.5
    assert not np.any(seen_skip & ~seen_free)
    assert seen_skip.sum() < seen_free.sum()


def test_bad_no_echo_rule_is_a_one_line_error(cli, tmp_path):
    rc, _, err = cli("reproduce", "--no-echo", "maybe", "--out", str(tmp_path / "o"))
    assert rc == 2
    assert err.startswith("sonarsift: error:")
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
