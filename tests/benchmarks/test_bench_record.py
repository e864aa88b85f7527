"""``sonarsift record`` and ``sonarsift map``: replay equals live, and no MuJoCo on the map path."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
from _bench_helpers import needs_world, snapshot

pytestmark = [pytest.mark.slow, pytest.mark.gl, needs_world]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    from sonarsift.experiment.record import record

    d = tmp_path_factory.mktemp("rec")
    path = d / "run.npz"
    res = record(str(path), scene="office", preset="tiny", images=True, progress=False)
    return path, res["survey"]


def test_replay_equals_live_mapping(recorded):
    from sonarsift import fusion
    from sonarsift.experiment.record import (
        footprint_from_settings,
        mapper_kwargs_from_settings,
        spec_from_settings,
    )

    path, survey = recorded
    rec = fusion.load_recording(path)
    assert len(rec.scans) == survey.n_scans
    assert len(rec.landmarks) == survey.n_frames
    assert len(rec.frames) == survey.n_frames  # --images kept the stereo pairs
    spec = spec_from_settings(rec.settings)
    assert spec == survey.spec
    footprint = footprint_from_settings(rec.settings)
    assert footprint is not None  # the survey marked its track free: replay must too
    kwargs = mapper_kwargs_from_settings(rec.settings)
    assert kwargs["low_band"] == survey.mapper.low_band  # the band's grids are rebuilt too
    replayed = fusion.replay(rec, spec, footprint=footprint, **kwargs)
    live = survey.mapper.maps()
    again = replayed.maps()
    assert set(live) == set(again)
    for key in live:
        np.testing.assert_array_equal(again[key], live[key], err_msg=key)
    for s in ("sonar", "sift", "fused", "footprint"):
        np.testing.assert_array_equal(replayed.observed(s), survey.mapper.observed(s))


def test_map_subcommand_never_imports_mujoco(recorded, tmp_path):
    path, survey = recorded
    out = tmp_path / "maps"
    code = (
        "import sys\n"
        "from sonarsift.cli import main\n"
        f"rc = main(['map', {str(path)!r}, '--out', {str(out)!r}])\n"
        "bad = [m for m in ('sonarsift.sim', 'mujoco') if m in sys.modules]\n"
        "print('LOADED', bad)\n"
        "sys.exit(rc or (3 if bad else 0))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "LOADED []" in res.stdout
    for name in ("maps.npz", "maps_overview.png", "fig5_bayes_fused.png", "map_info.json",
                 "nav2/bayes_fused.pgm", "nav2/bayes_fused.yaml", "nav2/ds_fused.yaml"):
        assert (out / name).is_file(), name
    from sonarsift import fusion

    saved = fusion.load_maps(out / "maps.npz")
    np.testing.assert_array_equal(saved.layers["ds_fused"], survey.mapper.maps()["ds_fused"])
    info = json.loads((out / "map_info.json").read_text())
    assert info["n_scans"] == survey.n_scans


def test_record_cli_and_bad_recording(cli, tmp_path):
    out = tmp_path / "r.npz"
    rc, stdout, err = cli("record", "--scene", "office", "--preset", "tiny", "--out", str(out))
    assert rc == 0, err
    assert out.is_file()
    assert "scans" in stdout
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    rc, _, err = cli("map", str(junk), "--out", str(tmp_path / "m"))
    assert rc == 1
    assert err.startswith("sonarsift: error:")
    assert len(err.strip().splitlines()) == 1
    rc, _, err = cli("map", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "m"))
    assert rc == 1
    assert err.startswith("sonarsift: error:")


def _one_line(rc, err, *needles):
    assert rc == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sonarsift: error:")
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_map_refuses_bad_input_and_keeps_the_earlier_maps(recorded, cli, tmp_path):
    from sonarsift import fusion

    path, _ = recorded
    out = tmp_path / "maps"
    rc, _, err = cli("map", str(path), "--out", str(out))
    assert rc == 0, err
    before = snapshot(out)
    assert "maps.npz" in before
    # A valid number, but some 10^11 cells for the office: refused, naming the recording.
    rc, _, err = cli("map", str(path), "--resolution", "1e-5", "--out", str(out))
    _one_line(rc, err, str(path))
    assert snapshot(out) == before
    rec = fusion.load_recording(path)
    for key, value, needle in (("spec", [1, 2, 3], "settings 'spec'"),
                               ("spec", dict(rec.settings["spec"], shape=[200000, 200000]),
                                "200000"),
                               ("mapper", None, "settings 'mapper'")):
        bad = tmp_path / f"bad_{key}.npz"
        fusion.save_recording(bad, dataclasses.replace(rec, settings={**rec.settings,
                                                                      key: value}))
        rc, _, err = cli("map", str(bad), "--out", str(out))
        _one_line(rc, err, str(bad), needle)
        assert snapshot(out) == before
