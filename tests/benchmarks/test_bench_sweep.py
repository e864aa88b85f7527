"""``sonarsift bench`` end to end on the tiny preset: resumable, every row exactly once."""

import csv
import os
import signal
import subprocess
import sys
import time

import pytest
from _bench_helpers import needs_world, snapshot

pytestmark = [pytest.mark.slow, pytest.mark.gl, needs_world]

KEYS = ("scene", "seed", "method", "sensors")


def _rows(folder):
    with open(os.path.join(folder, "results.csv"), newline="") as fh:
        return list(csv.DictReader(fh))


def _bench(out, *extra):
    return [sys.executable, "-m", "sonarsift", "bench", "--scenes", "2", "--seeds", "1",
            "--preset", "tiny", "--out", str(out), *extra]


def test_killed_part_way_then_resumed_gives_every_row_once(tmp_path):
    out = tmp_path / "res"
    proc = subprocess.Popen(_bench(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    tasks = out / "tasks"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if tasks.is_dir() and any(p.suffix == ".json" for p in tasks.iterdir()):
                break
            time.sleep(0.02)
        assert tasks.is_dir(), proc.communicate()[1]
        assert any(p.suffix == ".json" for p in tasks.iterdir())
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the run's own process group: parent + workers
        proc.wait()
    first = snapshot(tasks)
    assert len(first) >= 1
    assert not (out / "results.csv").exists() or proc.returncode == 0
    res = subprocess.run(_bench(out), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"{len(first)} already done" in res.stdout
    # Finished task files were kept as they were, not recomputed.
    after = snapshot(tasks)
    assert all(after[name] == data for name, data in first.items())
    rows = _rows(out)
    keys = [tuple(r[k] for k in KEYS) for r in rows]
    assert len(keys) == len(set(keys)) == 2 * 1 * 2 * 3
    assert {(k[0], k[1]) for k in keys} == {("0", "0"), ("1", "0")}
    assert {(k[2], k[3]) for k in keys} == {(m, s) for m in ("bayes", "ds")
                                           for s in ("sonar", "sift", "fused")}
    for r in rows:
        assert 0.0 <= float(r["brier"]) <= 1.0
        assert r["status"]
        if r["method"] == "ds":
            assert 0.0 <= float(r["mean_ignorance"]) <= 1.0
        else:
            assert r["mean_ignorance"] == ""
    for name in ("results.json", "summary.json", "summary.md", "map_metrics.png",
                 "plan_metrics.png", "manifest.json"):
        assert (out / name).is_file(), name
    # A third run finds everything done and changes no task file.
    res = subprocess.run(_bench(out), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0
    assert "0 tasks run, 2 already done" in res.stdout
    assert snapshot(tasks) == after


def test_ray_backend_gives_the_same_rows(tmp_path):
    pytest.importorskip("ray")
    local, remote = tmp_path / "local", tmp_path / "ray"
    for out, extra in ((local, ()), (remote, ("--backend", "ray", "--workers", "2"))):
        res = subprocess.run(_bench(out, *extra), capture_output=True, text=True, timeout=600)
        assert res.returncode == 0, res.stderr

    def strip(rows):
        return sorted(tuple((k, v) for k, v in r.items() if k != "planning_time_s")
                      for r in rows)

    assert strip(_rows(local)) == strip(_rows(remote))
