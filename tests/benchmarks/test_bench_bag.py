"""ROS 2 bags on the command line: record one, map it like the .npz, refuse bad ones; bench_bag."""

import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from _bench_helpers import needs_world
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation

from sonarsift import fusion
from sonarsift.benchmarks.bench_bag import bench, synthetic_drive

ROOT = Path(__file__).resolve().parents[2]

# ------------------------------------------------- record -> map round trip --


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The same tiny survey (seeded, deterministic) recorded as .npz and as a ROS 2 bag."""
    from sonarsift.experiment.record import record

    d = tmp_path_factory.mktemp("bagrec")
    npz = record(str(d / "run.npz"), scene="office", preset="tiny", images=True,
                 progress=False)
    bag = record(str(d / "run"), scene="office", preset="tiny", format="rosbag2",
                 progress=False)
    return d, npz, bag


@pytest.mark.slow
@pytest.mark.gl
@needs_world
def test_record_rosbag2_writes_the_documented_topics(recorded):
    d, npz, bag = recorded
    n_scans, n_frames = npz["n_scans"], npz["n_frames"]
    assert (bag["n_scans"], bag["n_frames"]) == (n_scans, n_frames)
    with AnyReader([d / "run"]) as r:
        topics = {name: (info.msgtype, info.msgcount) for name, info in r.topics.items()}
        assert r.message_count == bag["n_messages"]
        static = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages(
            [c for c in r.connections if c.topic == "/tf_static"])]
    for k in range(16):
        assert topics[f"/sonar/sonar_{k:02d}"] == ("sensor_msgs/msg/Range", n_scans)
    for side in ("left", "right"):
        assert topics[f"/stereo/{side}/image_rect"] == ("sensor_msgs/msg/Image", n_frames)
        assert topics[f"/stereo/{side}/camera_info"] == ("sensor_msgs/msg/CameraInfo",
                                                         n_frames)
    assert topics["/odom"][0] == "nav_msgs/msg/Odometry"
    assert topics["/tf"][0] == "tf2_msgs/msg/TFMessage"
    assert topics["/ground_truth/pose"] == ("geometry_msgs/msg/PoseStamped",
                                            len(npz["survey"].recording.poses))
    assert topics["/sonarsift/settings"] == ("std_msgs/msg/String", 1)
    (msg,) = static
    mounts = {(t.header.frame_id, t.child_frame_id): t.transform for t in msg.transforms}
    want = {("map", "odom")} | {("base_link", f"sonar_{k:02d}") for k in range(16)}
    want |= {("base_link", f"{s}_camera_optical_frame") for s in ("left", "right")}
    assert set(mounts) == want
    # The mounts are the robot model's: sites and cameras of assets/pioneer.xml, at the
    # heights and baseline of the world's config.
    cfg = npz["survey"].settings["world_config"]
    root = ET.fromstring((ROOT / "assets" / "pioneer.xml").read_text())
    for k in range(16):
        site = root.find(f".//site[@name='sonar_{k:02d}']")
        x, y, _ = (float(v) for v in site.get("pos").split())
        qw, _, _, qz = (float(v) for v in site.get("quat").split())
        tr = mounts[("base_link", f"sonar_{k:02d}")]
        np.testing.assert_allclose([tr.translation.x, tr.translation.y, tr.translation.z],
                                   [x, y, cfg["sonar_height"]], atol=1e-9)
        q = tr.rotation
        np.testing.assert_allclose(abs(q.w * qw + q.z * qz), 1.0, atol=1e-6)  # same yaw
        assert abs(q.x) < 1e-9
        assert abs(q.y) < 1e-9
    # Optical frames: x right (-y of the robot), y down, z forward (+x of the robot).
    optical = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    for side, sign in (("left", 1.0), ("right", -1.0)):
        cam = root.find(f".//camera[@name='{side}_cam']")
        tr = mounts[("base_link", f"{side}_camera_optical_frame")]
        np.testing.assert_allclose(
            [tr.translation.x, tr.translation.y, tr.translation.z],
            [float(cam.get("pos").split()[0]), sign * cfg["stereo_baseline"] / 2,
             cfg["camera_mount_height"]], atol=1e-9)
        q = tr.rotation
        R = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
        np.testing.assert_allclose(R, optical, atol=1e-9)


@pytest.mark.slow
@pytest.mark.gl
@needs_world
def test_map_of_the_bag_equals_map_of_the_npz(recorded, cli):
    """Same maps: exactly those of the .npz with its ranges rounded to float32 (Range.range)."""
    from sonarsift.experiment.record import (
        footprint_from_settings,
        mapper_kwargs_from_settings,
        spec_from_settings,
    )

    d, _npz, _ = recorded
    for src, out in (("run.npz", "m_npz"), ("run", "m_bag")):
        rc, _, err = cli("map", str(d / src), "--out", str(d / out))
        assert rc == 0, err
    a, b = fusion.load_maps(d / "m_bag" / "maps.npz"), fusion.load_maps(d / "m_npz" / "maps.npz")
    assert a.spec == b.spec
    assert set(a.layers) == set(b.layers)
    for k in a.layers:
        # float32 rounding moves a range by ~1e-7 of itself; a reading that lands
        # on a bin edge of the calibrated tables changes bin, so a few cells may
        # differ by a bin's step, never most of the map.
        differs = np.abs(a.layers[k] - b.layers[k]) > 1e-5
        assert differs.mean() < 1e-3, (k, int(differs.sum()))
    # The whole difference is the float32 range: round the .npz's and the maps agree exactly.
    rec = fusion.load_recording(d / "run.npz")
    scans = [fusion.SonarScan(ranges=s.ranges.astype(np.float32).astype(np.float64),
                              poses=s.poses, aperture=s.aperture, min_range=s.min_range,
                              max_range=s.max_range, no_echo=s.no_echo, time=s.time)
             for s in rec.scans]
    rounded = fusion.Recording(scans=scans, landmarks=rec.landmarks, poses=rec.poses,
                               settings=rec.settings)
    maps = fusion.replay(rounded, spec_from_settings(rec.settings),
                         footprint=footprint_from_settings(rec.settings),
                         **mapper_kwargs_from_settings(rec.settings)).maps()
    for k in a.layers:
        np.testing.assert_array_equal(a.layers[k], maps[k], err_msg=k)


@pytest.mark.slow
@pytest.mark.gl
@needs_world
def test_record_rosbag2_refuses_an_existing_folder(recorded, cli):
    d, _, _ = recorded
    before = sorted(p.name for p in (d / "run").iterdir())
    rc, _, err = cli("record", "--format", "rosbag2", "--preset", "tiny", "--out", str(d / "run"))
    assert rc == 1
    assert err.count("\n") == 1
    assert err.startswith("sonarsift: error:")
    assert "exists" in err
    assert sorted(p.name for p in (d / "run").iterdir()) == before


# ------------------------------------------- bad bags on the command line --


@pytest.fixture
def small_bag(tmp_path):
    rec, mounts, track = synthetic_drive(20)
    return fusion.write_bag(tmp_path / "small", rec, sonar_mounts=mounts, base_track=track)


def _truncate(bag):
    f = bag / "small.mcap"
    f.write_bytes(f.read_bytes()[:2000])
    return bag


def _garble_metadata(bag):
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed")
    return bag


def _no_metadata(bag):
    (bag / "metadata.yaml").unlink()
    return bag


def _lone_storage_file(bag):
    # A .db3 named on the command line: not something rosbags can open without its folder.
    f = bag.parent / "lone.db3"
    f.write_bytes(b"SQLite format 3\x00" + bytes(100))
    return f


@pytest.mark.parametrize(("damage", "needle"), [
    (_truncate, "small"),
    (_garble_metadata, "cannot read bag"),
    (_no_metadata, "without metadata.yaml"),
    (_lone_storage_file, "cannot read bag"),
])
def test_map_of_a_bad_bag_is_one_error_line(small_bag, cli, tmp_path, damage, needle):
    target = damage(small_bag)
    rc, _out, err = cli("map", str(target), "--out", str(tmp_path / "maps"))
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sonarsift: error:")
    assert needle in lines[0]
    assert str(target) in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "maps" / "maps.npz").exists()


def test_mapping_a_bag_never_imports_mujoco(small_bag, tmp_path):
    out = tmp_path / "maps"
    code = (
        "import sys\n"
        "from sonarsift.cli import main\n"
        f"rc = main(['map', {str(small_bag)!r}, '--out', {str(out)!r}])\n"
        "bad = [m for m in ('sonarsift.sim', 'mujoco') if m in sys.modules]\n"
        "print('LOADED', bad)\n"
        "sys.exit(rc or (3 if bad else 0))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "LOADED []" in res.stdout
    saved = fusion.load_maps(out / "maps.npz")
    assert saved.settings["bag"]["format"] == "rosbag2"
    assert (out / "nav2" / "bayes_fused.yaml").is_file()


def test_map_bag_flags(small_bag, cli, tmp_path):
    rc, _, err = cli("map", str(small_bag), "--out", str(tmp_path / "m"),
                     "--sonar-topics", "/sonar/sonar_00,/sonar/sonar_08", "--stereo", "none")
    assert rc == 0, err
    info = fusion.load_maps(tmp_path / "m" / "maps.npz").settings["bag"]
    assert info["sonar_topics"] == ["/sonar/sonar_00", "/sonar/sonar_08"]
    rc, _, err = cli("map", str(small_bag), "--out", str(tmp_path / "m2"), "--odom-topic", "/x")
    assert rc == 1
    assert "no topic '/x'" in err
    assert err.count("\n") == 1
    rec, _, _ = synthetic_drive(5)
    fusion.save_recording(tmp_path / "r.npz", rec)
    rc, _, err = cli("map", str(tmp_path / "r.npz"), "--out", str(tmp_path / "m3"),
                     "--base-frame", "base_link")
    assert rc == 1
    assert "--base-frame applies to ROS bags only" in err
    rc, _, err = cli("map", str(small_bag), "--out", str(tmp_path / "m4"), "--stereo", "/a")
    assert rc == 2
    assert err.count("\n") == 1
    assert "--stereo" in err


# ----------------------------------------------------------------- bench --


def test_bench_bag_rows():
    rows = bench(40, 1)  # raises itself if the bag and .npz maps differ
    assert [r["unit"] for r in rows] == ["msg/s", "msg/s"]
    for r in rows:
        assert {"what", "value", "unit", "reference", "ratio", "target"} <= set(r)
        assert math.isfinite(r["value"])
        assert r["value"] > 0
        assert math.isfinite(r["reference"])
        assert r["reference"] > 0
        assert r["ratio"] == pytest.approx(r["value"] / r["reference"])
