"""``sonarsift calibrate``: a real (tiny) calibration run, what it writes, and its bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _bench_helpers import needs_world

from sonarsift import fusion
from sonarsift.cli import main
from sonarsift.experiment.calibrate import CALIBRATION_SEED0, DISCOUNTS, SIFT_DISCOUNTS
from sonarsift.fusion.calibration import SonarCalibration
from sonarsift.fusion.stereo_calibration import SiftCalibration


def _one_error(capsys, rc, *needles):
    err = capsys.readouterr().err
    assert rc != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sonarsift: error:"), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


@pytest.mark.slow
@needs_world
def test_a_tiny_calibration_measures_the_sonar_and_fits_its_reliability(tmp_path, capsys):
    out = tmp_path / "sonar.json"
    rc = main(["calibrate", "--families", "corridor", "--seeds", "1", "--preset", "tiny",
               "--workers", "1", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    table = SonarCalibration.load(out)
    prov = table.provenance
    assert prov["families"] == ["corridor"]
    assert prov["layout_seeds"] == [CALIBRATION_SEED0, CALIBRATION_SEED0]
    # The fitted reliability is one of the candidates, and the best of them on the fit's
    # own scores.
    fit = prov["discount_fit"]["brier"]
    assert set(map(float, fit)) == set(DISCOUNTS)
    assert table.discount == min(map(float, fit), key=lambda a: fit[str(a)])
    # Physics the table must show: well before the echo the cells are free far more
    # often than the base rate, at the echo occupied more often.
    p = table.occupied / np.maximum(table.counts, 1)
    u = 0.5 * (table.bins.offset_edges[:-1] + table.bins.offset_edges[1:])
    echo = table.counts[:-1].sum(axis=(0, 1))
    before = (u < -0.3) & (echo > 0)
    at = (u > 0.0) & (u < 0.1)
    share = lambda m: table.occupied[:-1][..., m].sum() / table.counts[:-1][..., m].sum()  # noqa: E731
    assert share(before) < 0.5 * table.prior < share(at)
    assert p.max() <= 1.0
    # The table maps: a model built on it runs on the same sonar.
    model = fusion.SonarModel(inverse="calibrated", calibration=table)
    assert model.table() is table
    # The SIFT table of the same surveys, next to the sonar's by default.
    sift = SiftCalibration.load(tmp_path / "sift_calibration.json")
    sprov = sift.provenance
    assert sprov["families"] == ["corridor"]
    assert sprov["n_frames"] > 0
    assert sprov["n_landmarks"] > 0
    assert sift.hit_counts.sum() + sift.ray_counts.sum() > 0
    sfit = sprov["discount_fit"]["brier"]
    assert set(map(float, sfit)) == set(SIFT_DISCOUNTS)
    assert sift.discount == min(map(float, sfit), key=lambda a: sfit[str(a)])
    # The SIFT factor is fitted on the fused maps; the SIFT-only scores are kept beside.
    assert "fused maps" in sprov["discount_fit"]["criterion"]
    assert set(map(float, sprov["discount_fit"]["sift_only_brier"])) == set(SIFT_DISCOUNTS)
    # A landmark's own cell is occupied more often than a cell a metre before it.
    near = sift.hit_occupied[:, 0].sum() / sift.hit_counts[:, 0].sum()
    far = sift.bins.offset_edges[:-1] >= 1.0
    assert sift.ray_occupied[:, far].sum() / sift.ray_counts[:, far].sum() < near


@pytest.mark.parametrize(("argv", "needles"), [
    (["--families", "castle"], ("family must be one of", "castle")),
    (["--seeds", "0"], ("seeds must be",)),
    (["--workers", "0"], ("--workers must be >= 1",)),
])
def test_bad_input_is_one_line(tmp_path, capsys, argv, needles):
    rc = main(["calibrate", *argv, "--out", str(tmp_path / "x.json")])
    _one_error(capsys, rc, *needles)


def test_out_that_is_a_folder_is_refused_before_any_survey(tmp_path, capsys):
    rc = main(["calibrate", "--seeds", "1", "--out", str(tmp_path)])
    _one_error(capsys, rc, "is a folder")
    rc = main(["calibrate", "--seeds", "1", "--out", str(tmp_path / "s.json"),
               "--out-sift", str(tmp_path)])
    _one_error(capsys, rc, "SIFT calibration path", "is a folder")
    rc = main(["calibrate", "--seeds", "1", "--out", str(tmp_path / "s.json"),
               "--out-sift", str(tmp_path / "s.json")])
    _one_error(capsys, rc, "both be written to")


def test_the_shipped_table_is_valid_and_says_where_it_came_from():
    table = fusion.calibration.default_sonar_calibration()
    prov = table.provenance
    assert prov["command"] == "sonarsift calibrate"
    assert prov["layout_seeds"][0] >= CALIBRATION_SEED0
    assert 0 < table.discount <= 1
    assert json.loads(json.dumps(table.to_dict()))["version"] == 1


def test_a_task_without_model_settings_means_the_paper_pipeline():
    # A task file written without some of these keys predates them and ran
    # the paper's pipeline; every key must be a preset field, and the preset
    # with the paper pipeline's settings must hold exactly these values.
    import dataclasses

    from sonarsift.experiment import sweep
    from sonarsift.experiment.reproduce import PAPER_PIPELINE
    from sonarsift.experiment.survey import Preset

    fields = {f.name for f in dataclasses.fields(Preset)}
    assert set(sweep.TASK_DEFAULTS) <= fields
    paper = Preset("x", **PAPER_PIPELINE)
    for key, value in sweep.TASK_DEFAULTS.items():
        have = getattr(paper, key)
        assert (list(have) if isinstance(have, tuple) else have) == value, key


def test_a_new_task_names_every_model_setting():
    # So the fallback above never decides what a task written now ran with.
    from sonarsift.experiment import sweep
    from sonarsift.experiment.survey import get_preset

    for pre in (get_preset("tiny"), get_preset("fast", sonar_model="paper",
                                               bayes_fusion="t_o")):
        got = sweep.task_fusion(pre)
        assert set(got) == set(sweep.TASK_DEFAULTS)
        assert got["sonar_inverse"] == pre.sonar_inverse
        assert got["bayes_fusion"] == pre.bayes_fusion
        assert got["reliability"] == list(pre.reliability)
