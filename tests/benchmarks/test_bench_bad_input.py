"""Bad input to ``sonarsift map`` / ``record`` / ``bench``: one error line, nothing lost.

No simulator is needed here: recordings and results folders are made by hand
(their formats are documented in docs/formats.md and docs/benchmarks.md), so
every case has a known answer.
"""

import concurrent.futures
import contextlib
import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from _bench_helpers import snapshot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sonarsift import fusion
from sonarsift.experiment.record import mapper_kwargs_from_settings, spec_from_settings
from sonarsift.experiment.survey import METHODS, SENSORS, get_preset
from sonarsift.experiment.sweep import BENCH_VERSION, METRICS, summarize, task_fusion
from sonarsift.fusion import types as fusion_types

SPEC = {"origin": [-2.0, -2.0], "resolution": 0.1, "shape": [50, 60]}


def _one_error_line(rc, out, err, *needles):
    """Assert the CLI failed with exactly one ``sonarsift: error:`` line holding ``needles``."""
    assert rc == 1, (rc, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sonarsift: error:"), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


# --- map: recordings made by hand ----------------------------------------------------


def _write_recording(path, settings):
    """A three-scan recording (16 beams, 1.5 m echoes) around (1.0-1.2, 1.0) with ``settings``."""
    scans = []
    for i in range(3):
        theta = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
        poses = np.column_stack([np.full(16, 1.0 + 0.1 * i), np.full(16, 1.0), theta])
        scans.append(fusion.SonarScan(ranges=np.full(16, 1.5), poses=poses, aperture=0.4,
                                      min_range=0.1, max_range=3.0, time=0.1 * i))
    poses = np.array([[0.1 * i, 1.0 + 0.1 * i, 1.0, 0.0] for i in range(3)])
    fusion.save_recording(path, fusion.Recording(scans=scans, poses=poses, settings=settings))
    return path


@pytest.fixture(scope="module")
def mapped(tmp_path_factory):
    """A good recording and the output folder of one successful ``map`` of it."""
    from sonarsift.cli import main

    d = tmp_path_factory.mktemp("map")
    rec = _write_recording(d / "good.npz", {"spec": SPEC, "mapper": {"t_o": 0.9}})
    out = d / "maps"
    assert main(["map", str(rec), "--out", str(out)]) == 0
    return d, rec, out


def _settings_with(**changes):
    s = {"spec": dict(SPEC), "mapper": {"t_o": 0.9}}
    for key, value in changes.items():
        if "." in key:
            top, sub = key.split(".")
            s[top] = dict(s[top], **{sub: value})
        else:
            s[key] = value
    return s


BAD_SETTINGS = [
    ({"spec": [1, 2, 3]}, "settings 'spec' must be an object"),
    ({"spec": None}, "settings 'spec' must be an object"),
    ({"spec": {"origin": [0, 0], "resolution": 0.1}}, "lacks 'shape'"),
    (_settings_with(**{"spec.shape": [200000, 200000]}), "200000"),
    (_settings_with(**{"spec.shape": [0, 5]}), "'spec.shape'"),
    (_settings_with(**{"spec.shape": [1.5, 3]}), "'spec.shape'"),
    (_settings_with(**{"spec.shape": [True, 3]}), "'spec.shape'"),
    (_settings_with(**{"spec.shape": "50x60"}), "'spec.shape'"),
    (_settings_with(**{"spec.origin": [0.0]}), "'spec.origin'"),
    (_settings_with(**{"spec.origin": [float("nan"), 0.0]}), "'spec.origin'"),
    (_settings_with(**{"spec.resolution": -0.1}), "'spec.resolution'"),
    (_settings_with(**{"spec.resolution": "0.1"}), "'spec.resolution'"),
    ({"spec": SPEC, "mapper": None}, "settings 'mapper' must be an object, got null"),
    ({"spec": SPEC, "mapper": [0.9]}, "settings 'mapper' must be an object, got a list"),
    (_settings_with(**{"mapper.t_o": None}), "'mapper.t_o'"),
    (_settings_with(**{"mapper.t_o": 0.2}), "t_o"),
    (_settings_with(**{"mapper.sonar_model": [1, 2]}), "'mapper.sonar_model' must be an object"),
    (_settings_with(**{"mapper.sonar_model": {"epsilon": -1.0}}), "epsilon"),
    (_settings_with(**{"mapper.sonar_model": {"no_echo_weight": None}}), "'mapper.sonar_model'"),
    (_settings_with(**{"mapper.stereo_config": {"ratio": "x"}}), "'mapper.stereo_config'"),
]


@pytest.mark.parametrize(("rec_settings", "needle"), BAD_SETTINGS)
def test_map_of_a_malformed_recording_is_one_line_naming_it(cli, mapped, rec_settings, needle):
    d, _, out = mapped
    before = snapshot(out)
    rec = _write_recording(d / "bad.npz", rec_settings)
    rc, stdout, err = cli("map", str(rec), "--out", str(out))
    _one_error_line(rc, stdout, err, str(rec), needle)
    assert snapshot(out) == before


def test_an_old_recordings_sonar_geometry_in_the_model_settings_is_ignored():
    """Settings written before the geometry moved to the scans still load, to the same model.

    The scans carry aperture and ranges, so the model's old copies of them are
    dropped, even values the scans would refuse.
    """
    inverse = {"epsilon": 0.2, "m_max": 0.9, "r_ref": 2.0, "no_echo": "free",
               "no_echo_weight": 0.25}
    for geometry in ({"aperture": 0.4363323, "min_range": 0.1, "max_range": 5.0},
                     {"aperture": 10.0, "max_range": None}):
        kwargs = mapper_kwargs_from_settings({"mapper": {"sonar_model": {**inverse, **geometry}}})
        assert kwargs == {"sonar_model": fusion.SonarModel(**inverse)}


@pytest.mark.parametrize("band", [[0.2, 0.1], ["low", 0.2], [0.1], 0.15, [0.1, None]])
def test_a_recorded_low_band_that_is_no_band_is_refused_naming_the_key(band):
    with pytest.raises(ValueError, match=r"rec\.npz: settings 'mapper\.low_band'"):
        mapper_kwargs_from_settings({"mapper": {"low_band": band}}, source="rec.npz")
    assert mapper_kwargs_from_settings({"mapper": {"low_band": [0.1, 0.2]}}) == {
        "low_band": (0.1, 0.2)}


@pytest.mark.parametrize("value", ["1e-5", "inf", "-1", "0", "nan"])
def test_map_with_an_impossible_resolution_is_one_line(cli, mapped, value):
    _, rec, out = mapped
    before = snapshot(out)
    rc, stdout, err = cli("map", str(rec), "--resolution", value, "--out", str(out))
    line = _one_error_line(rc, stdout, err)
    # 1e-5 m is a valid number but far too many cells: the recording is named.
    assert (str(rec) in line) if value == "1e-5" else ("--resolution" in line)
    assert snapshot(out) == before


def test_map_grid_over_the_limit_names_cells_and_the_file(cli, mapped, monkeypatch):
    _, rec, out = mapped
    before = snapshot(out)
    # SPEC is 50 x 60 = 3000 cells; a lower limit refuses it before any work.
    monkeypatch.setenv(fusion_types.MAX_GRID_CELLS_ENV, "2999")
    rc, stdout, err = cli("map", str(rec), "--out", str(out))
    _one_error_line(rc, stdout, err, str(rec), "3,000 cells")
    assert snapshot(out) == before


def test_map_into_an_output_path_taken_by_the_wrong_kind(cli, mapped, tmp_path):
    _, rec, _ = mapped
    a_file = tmp_path / "afile"
    a_file.write_text("keep")
    rc, stdout, err = cli("map", str(rec), "--out", str(a_file))
    _one_error_line(rc, stdout, err, str(a_file))
    assert a_file.read_text() == "keep"
    for blocker, make in (("nav2", "file"), ("maps.npz", "dir"), ("nav2/ds_fused.yaml", "dir")):
        out = tmp_path / f"out_{blocker.replace('/', '_')}"
        target = out / blocker
        target.parent.mkdir(parents=True)
        if make == "file":
            target.write_text("keep")
        else:
            target.mkdir()
        before = snapshot(out)
        rc, stdout, err = cli("map", str(rec), "--out", str(out))
        _one_error_line(rc, stdout, err, blocker)
        assert snapshot(out) == before
        assert not (out / "maps.npz").is_file()


def test_memory_error_is_one_line(cli, tmp_path, monkeypatch):
    import sonarsift.experiment.record as record_mod

    def too_big(*args, **kwargs):
        raise MemoryError("Unable to allocate 745. GiB for an array")

    monkeypatch.setattr(record_mod, "map_recording", too_big)
    rc, stdout, err = cli("map", str(tmp_path / "r.npz"), "--out", str(tmp_path / "m"))
    _one_error_line(rc, stdout, err, "out of memory", "745. GiB")


def test_record_refuses_bad_seed_and_a_folder_as_out_before_driving(cli, tmp_path):
    rc, stdout, err = cli("record", "--preset", "tiny", "--seed", "-3",
                          "--out", str(tmp_path / "r.npz"))
    _one_error_line(rc, stdout, err, "--seed")
    folder = tmp_path / "existing"
    folder.mkdir()
    (folder / "keep.txt").write_text("keep")
    rc, stdout, err = cli("record", "--preset", "tiny", "--out", str(folder))
    _one_error_line(rc, stdout, err, str(folder), "is a folder")
    assert sorted(p.name for p in folder.iterdir()) == ["keep.txt"]


def _json_values():
    leaves = (st.none() | st.booleans() | st.integers(-10**6, 10**30)
              | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=4))
    return st.recursive(leaves, lambda kids: st.lists(kids, max_size=3)
                        | st.dictionaries(st.text(max_size=6), kids, max_size=3), max_leaves=8)


_NUMBERS = st.integers(-10**6, 10**30) | st.floats() | st.booleans() | st.none()
_SPECS = st.one_of(
    _json_values(),
    st.fixed_dictionaries({"origin": st.lists(_NUMBERS, max_size=3) | _json_values(),
                           "resolution": _NUMBERS, "shape": st.lists(_NUMBERS, max_size=3)}),
)
_MAPPERS = st.one_of(
    _json_values(),
    st.fixed_dictionaries({}, optional={
        "t_o": _NUMBERS,
        "sonar_model": st.dictionaries(st.sampled_from(["aperture", "no_echo_weight", "no_echo",
                                                        "epsilon", "other"]), _json_values(),
                                       max_size=3) | _json_values(),
        "stereo_config": st.dictionaries(st.sampled_from(["ratio", "d_min", "n_features",
                                                          "z_lo"]), _json_values(),
                                         max_size=3) | _json_values()}),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=_SPECS, mapper=_MAPPERS,
       resolution=st.none() | st.floats() | st.integers(-3, 3))
def test_settings_readers_raise_only_value_errors_naming_the_source(spec, mapper, resolution):
    """Whatever JSON a recording's ``spec``/``mapper`` hold: a grid and kwargs, or ValueError."""
    grid, why = _outcome(spec_from_settings, {"spec": spec}, resolution=resolution,
                         source="rec.npz")
    if why is not None:
        assert why.startswith(("rec.npz: ", "resolution must be")), why
    else:
        assert isinstance(grid, fusion.GridSpec)
        assert resolution is None or grid.resolution == pytest.approx(float(resolution))
    kwargs, why = _outcome(mapper_kwargs_from_settings, {"mapper": mapper}, source="rec.npz")
    if why is not None:
        assert why.startswith("rec.npz: settings 'mapper"), why
    else:
        assert set(kwargs) <= {"t_o", "sonar_model", "stereo_config"}
        assert "t_o" not in kwargs or math.isfinite(kwargs["t_o"])


def _outcome(fn, *args, **kwargs):
    """``(result, None)``, or ``(None, message)`` when ``fn`` raises ValueError."""
    try:
        return fn(*args, **kwargs), None
    except ValueError as exc:
        return None, str(exc)


def test_a_good_spec_is_read_exactly():
    grid = spec_from_settings({"spec": SPEC})
    assert grid == fusion.GridSpec(origin=(-2.0, -2.0), resolution=0.1, shape=(50, 60))
    # Twice the cell size over the same 6 m x 5 m area.
    assert spec_from_settings({"spec": SPEC}, resolution=0.2).shape == (25, 30)


# --- bench: results folders made by hand ------------------------------------------


def _manifest(preset="tiny"):
    return {"format": "sonarsift-bench", "version": BENCH_VERSION,
            "settings": {"preset": dataclasses.asdict(get_preset(preset)), "scene": "random"}}


def _task(scene, seed, preset="tiny"):
    """A finished task whose Bayes Brier scores are 0.1 (scene + 1) and DS's twice that."""
    rows = []
    for method in METHODS:
        for sensors in SENSORS:
            row = {"scene": scene, "seed": seed, "method": method, "sensors": sensors}
            row.update({m: 0.5 for m in METRICS})
            row.update(brier=(0.1 if method == "bayes" else 0.2) * (scene + 1), success=True,
                       collision=False, mean_ignorance=None, status="reached")
            rows.append(row)
    return {"version": BENCH_VERSION,
            "task": {"scene": scene, "seed": seed, "preset": preset,
                     "no_echo": get_preset(preset).no_echo,
                     "fusion": task_fusion(get_preset(preset))},
            "rows": rows, "info": {"n_scans": 10 + scene}}


def _results(tmp_path, n_scenes=2):
    d = tmp_path / "res"
    (d / "tasks").mkdir(parents=True)
    (d / "manifest.json").write_text(json.dumps(_manifest(), indent=2))
    for i in range(n_scenes):
        (d / "tasks" / f"scene{i:03d}_seed000.json").write_text(json.dumps(_task(i, 0), indent=2))
    (d / "results.csv").write_text("earlier results\n")
    return d


def _bench(cli, d, scenes=2):
    return cli("bench", "--scenes", str(scenes), "--seeds", "1", "--preset", "tiny",
               "--out", str(d))


def test_a_good_hand_made_folder_resumes_without_running_anything(cli, tmp_path, no_workers):
    d = _results(tmp_path)
    tasks_before = snapshot(d / "tasks")
    rc, stdout, err = _bench(cli, d)
    assert rc == 0, err
    assert "0 tasks run, 2 already done" in stdout
    assert snapshot(d / "tasks") == tasks_before
    summary = json.loads((d / "summary.json").read_text())
    fused = {r["method"]: r for r in summary["means"]["brier"] if r["sensors"] == "fused"}
    assert fused["bayes"]["mean"] == pytest.approx(0.15)  # scenes 0, 1: 0.1 and 0.2
    assert fused["ds"]["mean"] == pytest.approx(0.30)
    rows = (d / "results.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 2 * len(METHODS) * len(SENSORS)


def _edit_task(name, fn):
    def edit(d):
        path = d / "tasks" / name
        data = json.loads(path.read_text())
        data = fn(data)
        path.write_text(json.dumps(data))
        return path
    return edit


def _set(data, path, value):
    obj = data
    for key in path[:-1]:
        obj = obj[key]
    obj[path[-1]] = value
    return data


def _raw(name, content: bytes):
    def edit(d):
        path = d / "tasks" / name
        path.write_bytes(content)
        return path
    return edit


def _truncate(d):
    path = d / "tasks" / "scene001_seed000.json"
    path.write_text(path.read_text()[:700])
    return path


def _task_dir(d):
    path = d / "tasks" / "scene001_seed000.json"
    path.unlink()
    path.mkdir()
    return path


def _drop_variant(data):
    data["rows"] = data["rows"][:-1]
    return data


def _duplicate_variant(data):
    data["rows"][-1] = dict(data["rows"][0])
    return data


def _delete(key):
    def fn(data):
        del data[key]
        return data
    return fn


T0 = "scene000_seed000.json"
BAD_TASKS = [
    (_raw(T0, b"[1, 2]"), "holds a list, not a JSON object"),
    (_raw(T0, b"\xff\xfe{}"), "UTF-8"),
    (_raw(T0, b"[" * 100_000), "JSON"),
    (_truncate, "not valid JSON"),
    (_task_dir, "cannot read task file"),
    (_edit_task(T0, lambda d: _set(d, ["rows"], "x")), "'rows' a string, not a list"),
    (_edit_task(T0, lambda d: _set(d, ["task", "preset"], "fast")), "preset 'fast'"),
    (_edit_task(T0, lambda d: _set(d, ["task", "no_echo"], "free")), "no_echo 'free'"),
    (_edit_task(T0, lambda d: _set(d, ["version"], BENCH_VERSION + 1)), "version"),
    (_edit_task(T0, lambda d: _set(d, ["version"], True)), "version"),
    (_edit_task(T0, lambda d: _set(d, ["task", "scene"], 1)), "whose file is"),
    (_edit_task(T0, lambda d: _set(d, ["task", "seed"], "0")), "'seed'"),
    (_edit_task(T0, lambda d: _set(d, ["task"], [0, 0])), "'task' a list"),
    (_edit_task(T0, lambda d: _set(d, ["rows", 2, "scene"], 5)), "not of its task"),
    (_edit_task(T0, lambda d: _set(d, ["rows", 2, "method"], "kalman")), "unknown variant"),
    (_edit_task(T0, lambda d: _set(d, ["rows", 2, "brier"], "low")), "'brier'"),
    (_edit_task(T0, lambda d: _set(d, ["rows", 2, "status"], 3)), "'status'"),
    (_edit_task(T0, lambda d: _set(d, ["rows", 2], 7)), "row 2 a number"),
    (_edit_task(T0, lambda d: _set(d, ["info"], None)), "'info' null"),
    (_edit_task(T0, _drop_variant), "lacks the rows of"),
    (_edit_task(T0, _duplicate_variant), "twice"),
    (_edit_task(T0, _delete("info")), "lacks 'info'"),
    (_edit_task(T0, lambda d: (d["rows"][0].pop("auc"), d)[1]), "without 'auc'"),
    (_raw("notes.json", b"{}"), "not named like a task file"),
]


@pytest.mark.parametrize(("edit", "needle"), BAD_TASKS)
def test_a_bad_task_file_is_refused_naming_it_and_nothing_changes(cli, tmp_path, no_workers,
                                                                   edit, needle):
    d = _results(tmp_path)
    bad = edit(d)
    before = snapshot(d)
    rc, stdout, err = _bench(cli, d)
    _one_error_line(rc, stdout, err, str(bad), needle)
    assert snapshot(d) == before


def _edit_manifest(fn):
    def edit(d):
        path = d / "manifest.json"
        path.write_text(json.dumps(fn(json.loads(path.read_text()))))
        return path
    return edit


def _raw_manifest(content: bytes):
    def edit(d):
        path = d / "manifest.json"
        path.write_bytes(content)
        return path
    return edit


def _replace_with_file(name):
    def edit(d):
        path = d / name
        shutil.rmtree(path)
        path.write_text("not a folder")
        return path
    return edit


def _replace_with_dir(name):
    def edit(d):
        path = d / name
        path.unlink()
        path.mkdir()
        (path / "inside.txt").write_text("keep")
        return path
    return edit


BAD_FOLDERS = [
    (_edit_manifest(lambda m: [m]), "not a sonarsift bench manifest"),
    (_edit_manifest(lambda m: _set(m, ["settings"], "x")), "'settings' must be an object"),
    (_edit_manifest(lambda m: _set(m, ["settings", "preset", "resolution"], 0.2)),
     "preset.resolution 0.2 there, 0.1 now"),
    (_edit_manifest(lambda m: _set(m, ["version"], True)), "version True"),
    (_raw_manifest(b'{"format": "sonarsift-bench", "vers'), "not valid JSON"),
    (_replace_with_file("tasks"), "is not a folder"),
    (_replace_with_dir("results.csv"), "is not a regular file"),
    (_replace_with_dir("manifest.json"), "is not a regular file"),
]


@pytest.mark.parametrize(("edit", "needle"), BAD_FOLDERS)
def test_a_bad_results_folder_is_refused_before_any_work(cli, tmp_path, no_workers, edit,
                                                         needle):
    d = _results(tmp_path)
    bad = edit(d)
    before = snapshot(d)
    rc, stdout, err = _bench(cli, d, scenes=3)  # scene 2 would have to run
    _one_error_line(rc, stdout, err, str(bad), needle)
    assert snapshot(d) == before


def test_a_file_as_the_results_folder_is_refused(cli, tmp_path, no_workers):
    f = tmp_path / "res"
    f.write_text("keep")
    rc, stdout, err = _bench(cli, f)
    _one_error_line(rc, stdout, err, str(f), "is a file, not a folder")
    assert f.read_text() == "keep"


def test_a_missing_tasks_folder_is_made_again_before_work(cli, tmp_path, monkeypatch):
    d = _results(tmp_path, n_scenes=0)
    (d / "tasks").rmdir()

    def pool(*args, **kwargs):
        assert (d / "tasks").is_dir()  # where the first finished task will be written
        raise RuntimeError("no workers in this test")

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", pool)
    rc, stdout, err = _bench(cli, d)
    _one_error_line(rc, stdout, err, "no workers in this test")


@pytest.mark.parametrize("rows", ["x", 3, [1], [{"method": "bayes"}], {"scene": 0},
                                  [{"scene": [0], "seed": 0, "method": "ds",
                                    "sensors": "sonar"}]])
def test_summarize_refuses_malformed_rows(rows):
    with pytest.raises(ValueError, match="summarize"):
        summarize(rows)


# --- workers end with their parent ----------------------------------------------------


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            stat = fh.read()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2:].split()[0] not in ("Z", "X")


_GRANDCHILD = (
    "import os, sys, time\n"
    "from sonarsift.experiment.pool import die_with_parent\n"
    "die_with_parent(os.getppid(), use_prctl={prctl}, poll_s={poll})\n"
    "print('ready', flush=True)\n"
    "time.sleep(120)\n"
)
_MIDDLE = (
    "import subprocess, sys, time\n"
    "child = subprocess.Popen([sys.executable, '-c', {code!r}])\n"
    "print(child.pid, flush=True)\n"
    "time.sleep(120)\n"
)


@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="finds processes through /proc and tests prctl, both Linux-only")
@pytest.mark.parametrize(("prctl", "poll"), [(True, 3600.0), (False, 0.05)],
                         ids=["prctl-alone", "thread-alone"])
def test_die_with_parent_ends_an_orphan(prctl, poll):
    """Each mechanism on its own: the kernel's death signal, and the watching thread."""
    code = _MIDDLE.format(code=_GRANDCHILD.format(prctl=prctl, poll=poll))
    middle = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        child = int(middle.stdout.readline())
        assert middle.stdout.readline().strip() == "ready"
        assert _alive(child)
        os.kill(middle.pid, signal.SIGKILL)
        middle.wait(timeout=30)
        deadline = time.monotonic() + 10
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(child), "the orphaned worker outlived its parent"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(middle.pid, signal.SIGKILL)  # its session: any survivor too
        middle.wait()
        middle.stdout.close()
