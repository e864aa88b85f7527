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


@pytest.fixture(scope="module")
def resumed(tmp_path_factory):
    """A bench killed once its first task file is written, then run again to the end.

    Returns the folder, the task files left by the killed run, the task
    files after the resumed one, the resumed run's stdout and the kill's
    return code.
    """
    out = tmp_path_factory.mktemp("bench") / "res"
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
    killed_csv = (out / "results.csv").exists()
    res = subprocess.run(_bench(out), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return out, first, snapshot(tasks), res.stdout, proc.returncode, killed_csv


def test_killed_part_way_then_resumed_gives_every_row_once(resumed):
    out, first, after, stdout, killed_rc, killed_csv = resumed
    assert len(first) >= 1
    assert not killed_csv or killed_rc == 0
    assert f"{len(first)} already done" in stdout
    # Finished task files were kept as they were, not recomputed.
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
    assert snapshot(out / "tasks") == after


def test_ray_backend_gives_the_same_rows(resumed, tmp_path):
    # The local rows are the resumed run's: every task file there was written
    # by the local pool, the killed run's and the resumed run's alike.
    pytest.importorskip("ray")
    local, remote = resumed[0], tmp_path / "ray"
    res = subprocess.run(_bench(remote, "--backend", "ray", "--workers", "2"),
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr

    def strip(rows):
        return sorted(tuple((k, v) for k, v in r.items() if k != "planning_time_s")
                      for r in rows)

    assert strip(_rows(local)) == strip(_rows(remote))


def _stat(pid):
    """``(state, ppid)`` of a process from /proc, or None when it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            stat = fh.read()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()  # the name in () may hold spaces
    return fields[0], int(fields[1])


def _running(pid) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")  # a zombie has ended


def _pool_workers(parent):
    """Pids of the running multiprocessing spawn workers whose parent is ``parent``."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        st = _stat(entry)
        if st is None or st[1] != parent or st[0] in ("Z", "X"):
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmd = fh.read()
        except OSError:
            continue
        if b"spawn_main" in cmd:
            out.append(int(entry))
    return out


def _threads(pid) -> int:
    try:
        return len(os.listdir(f"/proc/{pid}/task"))
    except OSError:
        return 0


@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="finds the workers through /proc; PR_SET_PDEATHSIG is Linux-only")
def test_workers_end_when_the_parent_is_killed(tmp_path):
    out = tmp_path / "res"
    cmd = [sys.executable, "-m", "sonarsift", "bench", "--workers", "2", "--scenes", "4",
           "--seeds", "1", "--preset", "tiny", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    workers = []
    try:
        deadline = time.monotonic() + 120
        # Both workers started and past their initializer (its watching thread runs).
        while time.monotonic() < deadline and proc.poll() is None:
            workers = _pool_workers(proc.pid)
            if len(workers) == 2 and all(_threads(w) >= 2 for w in workers):
                break
            time.sleep(0.05)
        assert len(workers) == 2, proc.stderr.read().decode() if proc.poll() is not None else ""
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 10
        while any(_running(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [w for w in workers if _running(w)], "workers outlived the killed bench"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the run's session: parent and any survivor
        except ProcessLookupError:
            pass
        proc.wait()
        proc.stderr.close()
