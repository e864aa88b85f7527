"""Recordings and replay: round trips, hand-written files, refusals, event order."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import numpy as np
import pytest
from _format_helpers import only_files, rewrite_npz

import sonarsift.fusion.recording as frec
from sonarsift.fusion import (
    GridSpec,
    Landmarks,
    Recording,
    SonarScan,
    StereoFrame,
    load_recording,
    replay,
    save_recording,
)

# ------------------------------------------------------------ recordings --


def _scan(rng, n, t) -> SonarScan:
    ranges = rng.uniform(0.3, 5.0, n)
    no_echo = rng.random(n) < 0.2
    ranges[no_echo] = 5.0
    poses = np.column_stack([rng.uniform(1, 3, n), rng.uniform(1, 3, n), rng.uniform(-3, 3, n)])
    return SonarScan(ranges=ranges, poses=poses, aperture=np.radians(25), min_range=0.1,
                     max_range=5.0, no_echo=no_echo, time=t)


def _landmarks(rng, n, t) -> Landmarks:
    pts = np.column_stack([rng.uniform(0.5, 3.5, n), rng.uniform(0.5, 3.5, n),
                           rng.uniform(0.1, 0.9, n)])
    cov = np.broadcast_to(np.diag([0.01, 0.01, 0.01]), (n, 3, 3)).copy()
    return Landmarks(points=pts, cov=cov, camera=np.array([2.0, 2.0, 0.3]), time=t)


def _frame(rng, t) -> StereoFrame:
    pose = np.eye(4)
    pose[:3, 3] = rng.random(3)
    right = pose.copy()
    right[:3, 3] += pose[:3, 0] * 0.12
    img = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    return StereoFrame(left=img, right=img[:, ::-1].copy(), intrinsics=(100.0, 100.0, 4.0, 3.0),
                       baseline=0.12, left_pose=pose, right_pose=right, time=t)


def _recording(seed=0, frames=True) -> Recording:
    rng = np.random.default_rng(seed)
    times = [0.0, 0.1, 0.2, 0.2, 0.35]
    scans = [_scan(rng, n, t) for n, t in zip([8, 16, 8, 1, 8], times, strict=True)]
    lms = [_landmarks(rng, n, t) for n, t in zip([5, 0, 3, 7], [0.0, 0.1, 0.2, 0.3],
                                                   strict=True)]
    fr = [_frame(rng, t) for t in (0.0, 0.2)] if frames else []
    poses = np.column_stack([np.linspace(0, 0.4, 9), rng.random((9, 3))])
    return Recording(scans=scans, landmarks=lms, frames=fr, poses=poses,
                     settings={"scene": "office", "seed": seed, "world": {"sonar_rays": 5}})


def _assert_same_recording(a: Recording, b: Recording) -> None:
    assert a.settings == b.settings
    np.testing.assert_array_equal(a.poses, b.poses)
    assert b.poses.dtype == np.float64
    assert len(a.scans) == len(b.scans)
    for s, t in zip(a.scans, b.scans, strict=True):
        np.testing.assert_array_equal(s.ranges, t.ranges)
        np.testing.assert_array_equal(s.poses, t.poses)
        np.testing.assert_array_equal(s.no_echo, t.no_echo)
        assert (s.aperture, s.min_range, s.max_range, s.time) == (
            t.aperture, t.min_range, t.max_range, t.time)
    assert len(a.landmarks) == len(b.landmarks)
    for s, t in zip(a.landmarks, b.landmarks, strict=True):
        np.testing.assert_array_equal(s.points, t.points)
        np.testing.assert_array_equal(s.cov, t.cov)
        np.testing.assert_array_equal(s.camera, t.camera)
        assert s.time == t.time
    assert len(a.frames) == len(b.frames)
    for s, t in zip(a.frames, b.frames, strict=True):
        np.testing.assert_array_equal(s.left, t.left)
        np.testing.assert_array_equal(s.right, t.right)
        assert t.left.dtype == np.uint8
        np.testing.assert_array_equal(s.left_pose, t.left_pose)
        np.testing.assert_array_equal(s.right_pose, t.right_pose)
        assert (s.intrinsics, s.baseline, s.time) == (t.intrinsics, t.baseline, t.time)


@pytest.mark.parametrize("frames", [True, False])
def test_recording_round_trip(tmp_path, frames):
    rec = _recording(frames=frames)
    save_recording(tmp_path / "run.npz", rec)
    _assert_same_recording(rec, load_recording(tmp_path / "run.npz"))
    assert only_files(tmp_path) == ["run.npz"]


def test_recording_empty_round_trip(tmp_path):
    save_recording(tmp_path / "e.npz", Recording())
    got = load_recording(tmp_path / "e.npz")
    assert (got.scans, got.landmarks, got.frames, got.settings) == ([], [], [], {})
    assert got.poses.shape == (0, 4)


def test_recording_written_by_hand_per_docs(tmp_path):
    # What docs/formats.md tells a user to write for a sonar + landmarks log
    # (no images): two scans of 2 and 3 sonars, one landmark set.
    path = tmp_path / "mine.npz"
    np.savez(
        path,
        format=np.asarray("sonarsift-recording"),
        version=np.asarray(1),
        settings_json=np.frombuffer(b'{"robot": "mine"}', np.uint8),
        poses=np.array([[0.0, 1.0, 2.0, 0.0], [0.5, 1.1, 2.0, 0.1]]),
        scan_time=np.array([0.0, 0.5]),
        scan_aperture=np.radians([25.0, 25.0]),
        scan_min_range=np.array([0.1, 0.1]),
        scan_max_range=np.array([5.0, 5.0]),
        scan_offsets=np.array([0, 2, 5]),
        scan_ranges=np.array([1.0, 5.0, 2.0, 2.5, 3.0]),
        scan_poses=np.tile([1.0, 2.0, 0.0], (5, 1)),
        scan_no_echo=np.array([False, True, False, False, False]),
        landmark_time=np.array([0.5]),
        landmark_camera=np.array([[1.1, 2.0, 0.3]]),
        landmark_offsets=np.array([0, 1]),
        landmark_points=np.array([[2.0, 2.0, 0.5]]),
        landmark_cov=np.eye(3)[None] * 1e-3,
    )
    rec = load_recording(path)
    assert rec.settings == {"robot": "mine"}
    assert [len(s) for s in rec.scans] == [2, 3]
    np.testing.assert_array_equal(rec.scans[1].ranges, [2.0, 2.5, 3.0])
    assert rec.scans[0].no_echo.tolist() == [False, True]
    assert len(rec.landmarks) == 1
    assert rec.landmarks[0].time == 0.5
    assert rec.frames == []


def _saved_rec(tmp_path) -> Path:
    return save_recording(tmp_path / "run.npz", _recording(), compress=False)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"scan_time": np.array([0.0, 0.3, 0.2, 0.2, 0.35])}, "scan timestamps are not monotonic"),
        ({"landmark_time": np.array([0.0, 0.1, np.nan, 0.3])}, "NaN"),
        ({"poses": np.full((3, 4), np.nan)}, "NaN"),
        ({"poses": np.array([[1.0, 0, 0, 0], [0.5, 0, 0, 0]])}, "pose timestamps"),
        ({"poses": np.zeros((3, 3))}, "poses"),
        ({"scan_offsets": np.array([0, 8, 24, 32, 33, 40])}, "mismatched"),
        ({"scan_offsets": np.array([0, 8, 24, 32, 41])}, "mismatched"),
        ({"scan_poses": np.zeros((40, 3))}, "mismatched"),
        ({"scan_aperture": np.ones(4)}, "mismatched"),
        ({"landmark_cov": np.zeros((14, 3, 3))}, "mismatched"),
        ({"frame_left": np.zeros((3, 6, 8, 3), np.uint8)}, "mismatched"),
        ({"version": np.asarray(99)}, "version 99"),
        ({"format": np.asarray("sonarsift-maps")}, "not a sonarsift-recording"),
    ],
)
def test_load_recording_refuses_bad_files(tmp_path, changes, message):
    path = _saved_rec(tmp_path)
    rewrite_npz(path, **changes)
    with pytest.raises(ValueError, match=message):
        load_recording(path)


def test_load_recording_partial_group_and_truncation(tmp_path):
    path = _saved_rec(tmp_path)
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files if k != "scan_no_echo"}
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(ValueError, match="scan_no_echo"):
        load_recording(path)
    path = _saved_rec(tmp_path)
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        load_recording(path)


def test_recording_validation():
    rng = np.random.default_rng(1)
    with pytest.raises(ValueError, match="scan timestamps are not monotonic"):
        Recording(scans=[_scan(rng, 3, 1.0), _scan(rng, 3, 0.5)])
    with pytest.raises(ValueError, match="landmark timestamps"):
        Recording(landmarks=[_landmarks(rng, 2, 1.0), _landmarks(rng, 2, 0.0)])
    with pytest.raises(ValueError, match="NaN"):
        Recording(poses=np.array([[0.0, np.nan, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="NaN"):
        Recording(scans=[_scan(rng, 2, np.nan)])
    bad = _scan(rng, 3, 0.0)
    with pytest.raises(ValueError, match=r"scans\[0\] has negative ranges"):
        Recording(scans=[SonarScan(ranges=[1.0, -0.5, 2.0], poses=bad.poses, aperture=0.4,
                                   min_range=0.1, max_range=5.0)])
    with pytest.raises(ValueError, match="not SonarScan"):
        Recording(scans=[_landmarks(rng, 2, 0.0)])
    with pytest.raises(ValueError, match="JSON"):
        Recording(settings={"x": {1, 2}})
    f1, f2 = _frame(rng, 0.0), _frame(rng, 1.0)
    small = StereoFrame(left=f2.left[:4], right=f2.right[:4], intrinsics=f2.intrinsics,
                        baseline=0.12, left_pose=f2.left_pose, right_pose=f2.right_pose, time=1.0)
    with pytest.raises(ValueError, match="every image"):
        Recording(frames=[f1, small])


def test_save_recording_revalidates_and_writes_nothing(tmp_path):
    rec = _recording()
    rec.scans.append(_scan(np.random.default_rng(2), 4, -1.0))  # mutated after construction
    with pytest.raises(ValueError, match="not monotonic"):
        save_recording(tmp_path / "run.npz", rec)
    assert only_files(tmp_path) == []
    with pytest.raises(ValueError, match="Recording"):
        save_recording(tmp_path / "run.npz", {"scans": []})


# ---------------------------------------------------------------- replay --


class _LogMapper:
    def __init__(self, spec, **kwargs):
        self.spec, self.kwargs, self.log = spec, kwargs, []

    def add_scan(self, scan):
        self.log.append(("scan", scan.time, len(scan)))

    def add_landmarks(self, lm):
        self.log.append(("lm", lm.time, len(lm)))

    def add_stereo(self, frame):
        self.log.append(("frame", frame.time, None))


def test_replay_event_order(monkeypatch):
    fake = types.ModuleType("sonarsift.fusion.mapper")
    fake.Mapper = _LogMapper
    monkeypatch.setitem(sys.modules, "sonarsift.fusion.mapper", fake)
    rec = _recording()
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(40, 40))
    m = replay(rec, spec, t_o=0.7)
    assert m.kwargs == {"t_o": 0.7}
    # scans at 0, .1, .2, .2(1 beam), .35; landmarks at 0, .1, .2, .3:
    # equal times put the scans first, equal scans keep recorded order.
    assert m.log == [
        ("scan", 0.0, 8), ("lm", 0.0, 5), ("scan", 0.1, 16), ("lm", 0.1, 0),
        ("scan", 0.2, 8), ("scan", 0.2, 1), ("lm", 0.2, 3), ("lm", 0.3, 7), ("scan", 0.35, 8),
    ]
    m = replay(rec, spec, stereo_from_frames=True)
    assert [e[0] for e in m.log] == ["scan", "frame", "scan", "scan", "scan", "frame", "scan"]
    with pytest.raises(ValueError, match="no frames"):
        replay(_recording(frames=False), spec, stereo_from_frames=True)


def test_replay_equals_live_mapping(tmp_path):
    if not Path(frec.__file__).with_name("mapper.py").exists():
        pytest.skip("fusion/mapper.py not written yet")
    from sonarsift.fusion import Mapper

    rng = np.random.default_rng(11)
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(40, 40))
    live = Mapper(spec, t_o=0.7)
    scans, lms, poses = [], [], []
    for k in range(6):  # a short drive: the live loop's add_scan then add_landmarks
        t = 0.5 * k
        x, y, th = 1.0 + 0.3 * k, 2.0, 0.2 * k
        angles = th + np.linspace(-np.pi / 2, np.pi / 2, 8)
        beam = np.column_stack([np.full(8, x), np.full(8, y), angles])
        ranges = rng.uniform(0.4, 2.5, 8)
        ranges[0] = 5.0
        scan = SonarScan(ranges=ranges, poses=beam, aperture=np.radians(25), min_range=0.1,
                         max_range=5.0, no_echo=ranges >= 5.0, time=t)
        pts = np.column_stack([rng.uniform(0.5, 3.5, 6), rng.uniform(0.5, 3.5, 6),
                               np.full(6, 0.5)])
        lm = Landmarks(points=pts, cov=np.broadcast_to(np.eye(3) * 4e-3, (6, 3, 3)),
                       camera=np.array([x, y, 0.3]), time=t)
        live.add_scan(scan)
        live.add_landmarks(lm)
        scans.append(scan)
        lms.append(lm)
        poses.append([t, x, y, th])
    rec = Recording(scans=scans, landmarks=lms, poses=np.array(poses), settings={"t_o": 0.7})
    save_recording(tmp_path / "drive.npz", rec)
    again = replay(load_recording(tmp_path / "drive.npz"), spec, t_o=0.7)
    want, got = live.maps(), again.maps()
    assert set(want) == set(got)
    for name in want:
        assert got[name].tobytes() == want[name].tobytes(), name
    for sensors in ("sonar", "sift", "fused"):
        np.testing.assert_array_equal(again.observed(sensors), live.observed(sensors))
    assert live.observed("sift").any()
    assert live.observed("sonar").any()


def test_recording_minimal_hand_file(tmp_path):
    # Bytes format name, no settings and only poses: the smallest valid file.
    path = tmp_path / "min.npz"
    np.savez(path, format=np.asarray(b"sonarsift-recording"), version=np.asarray(1, np.int32),
             poses=np.array([[0.0, 0.0, 0.0, 0.0]], np.float32))
    rec = load_recording(path)
    assert rec.settings == {}
    assert (rec.scans, rec.landmarks, rec.frames) == ([], [], [])
    assert rec.poses.dtype == np.float64
