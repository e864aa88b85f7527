"""ROS bags: bags written by rosbags' own writers (ROS 2 and ROS 1) map to the truth; refusals.

Every bag here is written message by message with ``rosbags``' writers and
Humble / Noetic message types, not with ``fusion.write_bag``, and the
expected readings are computed by hand from a known trajectory in a plain
rectangular room.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from sonarsift import fusion
from sonarsift.fusion.rosbag import BAG_SONAR_GEOMETRY_KEY

ROOM = (0.0, 0.0, 6.0, 4.0)  # xmin, ymin, xmax, ymax
APERTURE, RMIN, RMAX = math.radians(25.0), 0.1, 5.0
RING_DEG = (90, 50, 30, 10, -10, -30, -50, -90, -90, -130, -150, -170, 170, 150, 130, 90)
ODOM_DT = 0.05
FIRE_DT = 0.004  # a sequentially fired ring: transducer k fires k * 4 ms into its round
ROUND_DT = 0.1
T_END = 20.0
SPEC = fusion.GridSpec.from_bounds(-0.5, -0.5, 6.5, 4.5, 0.05)
NS = 1_000_000_000


def wrap(a):
    return np.angle(np.exp(1j * np.asarray(a, float)))


# ------------------------------------------------------- the known drive --

ODOM_T = np.arange(0.0, T_END + 1e-9, ODOM_DT)
# One lap of an ellipse, heading along it: yaw runs through ±pi twice' worth of wraps.
_W = 2 * math.pi / T_END
ODOM_X = 3.0 + 1.6 * np.cos(_W * ODOM_T)
ODOM_Y = 2.0 + 0.9 * np.sin(_W * ODOM_T)
ODOM_YAW = _W * ODOM_T + math.pi / 2  # unwrapped


def truth(t):
    """Base pose at t: the odometry knots joined linearly (yaw unwrapped), as read_bag must."""
    t = np.asarray(t, float)
    return (np.interp(t, ODOM_T, ODOM_X), np.interp(t, ODOM_T, ODOM_Y),
            wrap(np.interp(t, ODOM_T, ODOM_YAW)))


def mounts():
    """(x, y, z, yaw) of each transducer in base_link."""
    out = []
    for i, deg in enumerate(RING_DEG):
        a = math.radians(deg)
        x0 = 0.1 if i < 8 else -0.15
        out.append((x0 + 0.12 * math.cos(a), 0.12 * math.sin(a), 0.2, a))
    return out


MOUNTS = mounts()


def sensor_world(t, k):
    bx, by, byaw = truth(t)
    mx, my, _, myaw = MOUNTS[k]
    c, s = np.cos(byaw), np.sin(byaw)
    return bx + c * mx - s * my, by + s * mx + c * my, wrap(byaw + myaw)


def first_echo(x, y, theta, rays=61):
    """Nearest wall inside the cone: cast a dense fan and keep the shortest hit."""
    xmin, ymin, xmax, ymax = ROOM
    best = math.inf
    for a in theta + np.linspace(-APERTURE / 2, APERTURE / 2, rays):
        dx, dy = math.cos(a), math.sin(a)
        hits = []
        if dx:
            hits.append(((xmax if dx > 0 else xmin) - x) / dx)
        if dy:
            hits.append(((ymax if dy > 0 else ymin) - y) / dy)
        best = min(best, min(h for h in hits if h > 0))
    return best


def firing_plan(t_end=T_END - 0.2):
    """(stamp_ns, transducer, true range) of every reading, rounds of 16."""
    plan = []
    for r0 in np.arange(0.0, t_end, ROUND_DT):
        for k in range(16):
            st = round((r0 + k * FIRE_DT) * 1e9)
            x, y, th = sensor_world(st / 1e9, k)
            plan.append((st, k, first_echo(float(x), float(y), float(th))))
    return plan


PLAN = firing_plan()


# ------------------------------------------------------- message factory --


class Msgs:
    """Message constructors of one ROS distribution (Noetic for ROS 1, Humble for ROS 2)."""

    def __init__(self, ros1: bool) -> None:
        self.ros1 = ros1
        self.ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if ros1:  # rosbags' Noetic store leaves tf2_msgs out
            self.ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                                "tf2_msgs/msg/TFMessage"))
        self.T = self.ts.types

    def header(self, st, frame):
        stamp = self.T["builtin_interfaces/msg/Time"](sec=st // NS, nanosec=st % NS)
        if self.ros1:
            return self.T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def quat(self, yaw, roll=0.0):
        from scipy.spatial.transform import Rotation

        x, y, z, w = Rotation.from_euler("xz", [roll, yaw]).as_quat()
        return self.T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)

    def range(self, st, frame, r, fov=APERTURE, rmin=RMIN, rmax=RMAX):
        return self.T["sensor_msgs/msg/Range"](
            header=self.header(st, frame), radiation_type=0, field_of_view=fov,
            min_range=rmin, max_range=rmax, range=r)

    def odom(self, st, x, y, yaw, frame="odom", child="base_link", quat=None):
        T = self.T
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=quat if quat is not None else self.quat(yaw))
        twist = T["geometry_msgs/msg/Twist"](
            linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
        return T["nav_msgs/msg/Odometry"](
            header=self.header(st, frame), child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                             covariance=np.zeros(36)))

    def transform(self, st, parent, child, xyz, yaw=0.0, roll=0.0):
        T = self.T
        return T["geometry_msgs/msg/TransformStamped"](
            header=self.header(st, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                rotation=self.quat(yaw, roll)))

    def tf(self, transforms):
        return self.T["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def image(self, st, frame, img, encoding):
        h, w = img.shape[:2]
        ch = 1 if img.ndim == 2 else img.shape[2]
        return self.T["sensor_msgs/msg/Image"](
            header=self.header(st, frame), height=h, width=w, encoding=encoding,
            is_bigendian=0, step=w * ch, data=np.ascontiguousarray(img).reshape(-1))

    def info(self, st, frame, w, h, fx, fy, cx, cy, tx):
        T = self.T
        k = np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], float)
        p = np.array([fx, 0, cx, tx, 0, fy, cy, 0, 0, 0, 1, 0], float)
        names = ("D", "K", "R", "P") if self.ros1 else ("d", "k", "r", "p")
        arrays = dict(zip(names, (np.zeros(5), k, np.eye(3).reshape(-1), p), strict=True))
        return T["sensor_msgs/msg/CameraInfo"](
            header=self.header(st, frame), height=h, width=w, distortion_model="plumb_bob",
            binning_x=0, binning_y=0,
            roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0,
                                                      width=0, do_rectify=False),
            **arrays)

    def string(self, text):
        return self.T["std_msgs/msg/String"](data=text)


TYPES = {"range": "sensor_msgs/msg/Range", "odom": "nav_msgs/msg/Odometry",
         "tf": "tf2_msgs/msg/TFMessage", "image": "sensor_msgs/msg/Image",
         "info": "sensor_msgs/msg/CameraInfo", "string": "std_msgs/msg/String"}


def write(path: Path, events, ros1=False, storage="mcap", empty_topics=()) -> Path:
    """Write ``events`` [(topic, kind, stamp_ns, message)] with rosbags' own writer."""
    m = Msgs(ros1)
    if ros1:
        w = Writer1(path)
    else:
        plug = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        w = Writer2(path, version=9, storage_plugin=plug)
    conns = {}
    with w:
        for topic, kind in [(e[0], e[1]) for e in events] + list(empty_topics):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, TYPES[kind], typestore=m.ts)
        for topic, kind, st, msg in sorted(events, key=lambda e: e[2]):
            ser = m.ts.serialize_ros1 if ros1 else m.ts.serialize_cdr
            w.write(conns[topic], st, ser(msg, TYPES[kind]))
    return path


def room_events(m: Msgs, *, shared_topic=False, plan=PLAN, odom=True, static=True):
    ev = []
    if static:
        ev.append(("/tf_static", "tf", 0, m.tf([
            m.transform(0, "base_link", f"sonar_{k:02d}", MOUNTS[k][:3], MOUNTS[k][3])
            for k in range(16)])))
    if odom:
        for t, x, y, yaw in zip(ODOM_T, ODOM_X, ODOM_Y, ODOM_YAW, strict=True):
            st = round(t * 1e9)
            ev.append(("/odom", "odom", st, m.odom(st, x, y, float(wrap(yaw)))))
    for st, k, r in plan:
        topic = "/sonar" if shared_topic else f"/sonar/s{k:02d}"
        ev.append((topic, "range", st, m.range(st, f"sonar_{k:02d}", r if r < RMAX else math.inf)))
    return ev


@pytest.fixture(scope="module")
def room_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp("room")
    return write(d / "room", room_events(Msgs(False)))


@pytest.fixture(scope="module")
def room_rec(room_bag):
    return fusion.read_bag(room_bag)


# ------------------------------------------------------------- reading --


def expected_readings():
    """(stamp_ns, k, range (float32-rounded), no_echo, world pose) per reading, in firing order."""
    out = []
    for st, k, r in PLAN:
        x, y, th = sensor_world(st / 1e9, k)
        no = r >= RMAX
        rr = RMAX if no else float(np.float32(r))
        out.append((st, k, rr, no, (float(x), float(y), float(th))))
    return out


def flat(rec):
    ranges = np.concatenate([s.ranges for s in rec.scans])
    poses = np.concatenate([s.poses for s in rec.scans])
    no_echo = np.concatenate([s.no_echo for s in rec.scans])
    return ranges, poses, no_echo


def test_readings_get_the_interpolated_pose_at_their_own_stamp(room_rec):
    exp = expected_readings()
    ranges, poses, no_echo = flat(room_rec)
    assert len(ranges) == len(exp)
    np.testing.assert_allclose(ranges, [e[2] for e in exp], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(no_echo, [e[3] for e in exp])
    want = np.array([e[4] for e in exp])
    np.testing.assert_allclose(poses[:, :2], want[:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(wrap(poses[:, 2] - want[:, 2]), 0.0, atol=1e-9)


def test_a_sequentially_fired_ring_groups_into_one_scan_per_round(room_rec):
    assert len(room_rec.scans) == len(PLAN) // 16
    for i, scan in enumerate(room_rec.scans):
        assert len(scan) == 16
        # A scan's time is its last reading's stamp.
        assert scan.time == pytest.approx(i * ROUND_DT + 15 * FIRE_DT, abs=1e-9)
        assert scan.aperture == pytest.approx(APERTURE, abs=1e-7)
        assert (scan.min_range, scan.max_range) == pytest.approx((RMIN, RMAX), abs=1e-7)


def test_a_ring_stamped_at_once_is_one_scan_in_transducer_order(tmp_path):
    m = Msgs(False)
    st = round(2.5e9)
    plan = [(st, k, 1.0 + 0.1 * k) for k in reversed(range(16))]  # logged back to front
    rec = fusion.read_bag(write(tmp_path / "b", room_events(m, plan=plan)))
    assert len(rec.scans) == 1
    scan = rec.scans[0]
    np.testing.assert_allclose(scan.ranges, [np.float32(1.0 + 0.1 * k) for k in range(16)])
    want = np.array([sensor_world(2.5, k) for k in range(16)])
    np.testing.assert_allclose(scan.poses, want, atol=1e-9)


def test_trajectory_and_settings(room_rec):
    p = room_rec.poses
    np.testing.assert_allclose(p[:, 0], ODOM_T, atol=1e-9)
    np.testing.assert_allclose(p[:, 1], ODOM_X, atol=1e-12)
    np.testing.assert_allclose(p[:, 2], ODOM_Y, atol=1e-12)
    np.testing.assert_allclose(wrap(p[:, 3] - ODOM_YAW), 0.0, atol=1e-12)
    s = room_rec.settings
    # The Range messages' geometry lives on the scans (checked above), not in the settings.
    assert "mapper" not in s
    assert s["bag"]["pose_source"] == "/odom"
    assert s["bag"]["base_frame"] == "base_link"
    assert s["bag"]["world_frame"] == "odom"
    assert len(s["bag"]["sonar_topics"]) == 16


EXACT = {"aperture": APERTURE, "min_range": RMIN, "max_range": RMAX}


@pytest.mark.parametrize(("settings", "exact"), [
    ({BAG_SONAR_GEOMETRY_KEY: EXACT}, True),  # what write_bag adds
    ({"mapper": {"sonar_model": {**EXACT, "no_echo": "skip"}}}, True),  # older recordings
    ({BAG_SONAR_GEOMETRY_KEY: {**EXACT, "aperture": APERTURE + 1e-3}}, False),
    ({BAG_SONAR_GEOMETRY_KEY: {"aperture": "wide"}}, False),
    ({}, False),
])
def test_a_written_full_precision_sonar_geometry_replaces_the_float32_one(tmp_path, settings,
                                                                          exact):
    """Range holds float32; the writer's exact values win where they round to the messages'."""
    assert float(np.float32(APERTURE)) != APERTURE  # else there is nothing to tell apart
    assert float(np.float32(RMIN)) != RMIN
    m = Msgs(False)
    events = room_events(m, plan=PLAN[:32])
    if settings:
        events.append(("/sonarsift/settings", "string", 0, m.string(json.dumps(settings))))
    rec = fusion.read_bag(write(tmp_path / "b", events))
    want = tuple(EXACT.values()) if exact else tuple(float(np.float32(v)) for v in EXACT.values())
    assert len(rec.scans) == 2
    for scan in rec.scans:
        assert (scan.aperture, scan.min_range, scan.max_range) == want
    assert BAG_SONAR_GEOMETRY_KEY not in rec.settings
    if "mapper" in settings:
        assert rec.settings["mapper"] == settings["mapper"]


def wall_distance(x, y):
    xmin, ymin, xmax, ymax = ROOM
    inside = (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)
    d_in = np.minimum.reduce([x - xmin, xmax - x, y - ymin, ymax - y])
    d_out = np.hypot(np.maximum(0, np.maximum(xmin - x, x - xmax)),
                     np.maximum(0, np.maximum(ymin - y, y - ymax)))
    return np.where(inside, d_in, d_out), inside


def test_room_bag_maps_to_walls_where_the_room_walls_are(room_rec):
    mapper = fusion.replay(room_rec, SPEC)
    p = mapper.maps()["bayes_sonar"]
    observed = mapper.observed("sonar")
    X, Y = SPEC.cell_centres()
    d, inside = wall_distance(X, Y)
    occ = (p > 0.7) & observed
    assert occ.sum() > 100
    # Occupied cells hug the walls: none beyond a wall by more than the occupied band
    # (ε = 0.1 m and a cell), and inside only the band a cone's arc leaves where the
    # first echo came in obliquely (the robot keeps over a metre from the walls, so
    # nothing clears it again).
    assert np.all(d[occ & ~inside] <= 0.2)
    assert np.mean(d[occ & inside] <= 0.5) >= 0.98
    # Every wall is found along its length (sampled every 0.1 m, corners left out).
    xmin, ymin, xmax, ymax = ROOM
    ox, oy = X[occ], Y[occ]
    walls = [(np.full(50, xmin), np.linspace(0.5, 3.5, 50)),
             (np.full(50, xmax), np.linspace(0.5, 3.5, 50)),
             (np.linspace(0.5, 5.5, 50), np.full(50, ymin)),
             (np.linspace(0.5, 5.5, 50), np.full(50, ymax))]
    for wx, wy in walls:
        near = np.hypot(wx[:, None] - ox[None], wy[:, None] - oy[None]).min(axis=1)
        assert np.mean(near <= 0.15) >= 0.9
    # The inside of the room, away from the walls, is free.
    deep = inside & (d > 0.5) & observed
    assert deep.sum() > 1000
    assert np.mean(p[deep] < 0.5) >= 0.98


def test_one_shared_sonar_topic_told_apart_by_frame_id(room_rec, tmp_path):
    bag = write(tmp_path / "shared", room_events(Msgs(False), shared_topic=True))
    rec = fusion.read_bag(bag)
    a, b = flat(rec), flat(room_rec)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert [s.time for s in rec.scans] == [s.time for s in room_rec.scans]


@pytest.mark.parametrize("storage", ["ros1", "sqlite3"])
def test_ros1_bag_and_sqlite3_bag_read_the_same(room_rec, tmp_path, storage):
    ros1 = storage == "ros1"
    path = tmp_path / ("room.bag" if ros1 else "room")
    bag = write(path, room_events(Msgs(ros1)), ros1=ros1, storage=storage)
    rec = fusion.read_bag(bag)
    assert rec.settings["bag"]["format"] == ("rosbag1" if ros1 else "rosbag2")
    for x, y in zip(flat(rec), flat(room_rec), strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(rec.poses, room_rec.poses)


def test_a_bare_mcap_file_reads_like_its_folder(room_bag, room_rec, tmp_path):
    lone = tmp_path / "lone.mcap"
    lone.write_bytes((room_bag / "room.mcap").read_bytes())
    rec = fusion.read_bag(lone)
    for x, y in zip(flat(rec), flat(room_rec), strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    ("value", "kept", "no_echo", "reads"),
    [
        (math.inf, True, True, RMAX),  # REP 117: no detection
        (-math.inf, False, None, None),  # too close to measure
        (math.nan, False, None, None),
        (0.05, False, None, None),  # below min_range: invalid
        (5.5, False, None, None),  # above max_range: invalid
        (RMAX, True, True, RMAX),  # at max_range: no echo, as SonarScan counts it
        (2.0, True, False, 2.0),
        (RMIN, True, False, float(np.float32(RMIN))),
    ],
)
def test_rep117_range_values(tmp_path, value, kept, no_echo, reads):
    m = Msgs(False)
    plan = [(round(1e9 * (1.0 + 0.1 * i)), 0, 2.0) for i in range(3)]
    ev = room_events(m, plan=plan)
    st = round(1.05e9)
    ev.append(("/sonar/s00", "range", st, m.range(st, "sonar_00", value)))
    rec = fusion.read_bag(write(tmp_path / "b", ev))
    ranges, _, _ = flat(rec)
    assert len(ranges) == (4 if kept else 3)
    if kept:
        i = [round(s.time * 1e9) for s in rec.scans].index(st)
        assert rec.scans[i].ranges[0] == pytest.approx(reads)
        assert bool(rec.scans[i].no_echo[0]) is no_echo
    else:
        d = rec.settings["bag"]["dropped"]
        assert d["sonar_too_close"] + d["sonar_invalid"] == 1


def test_readings_outside_the_poses_are_dropped_and_counted(tmp_path):
    m = Msgs(False)
    plan = [(round(1e9 * t), 0, 2.0) for t in (1.0, T_END + 1.0, T_END + 2.0)]
    rec = fusion.read_bag(write(tmp_path / "b", room_events(m, plan=plan)))
    assert len(rec.scans) == 1
    assert rec.settings["bag"]["dropped"]["sonar_outside_poses"] == 2


def test_tf_chain_as_pose_source_with_a_moving_map_to_odom(tmp_path):
    """No Odometry: map -> odom (1 Hz, a fixed 1 m, 0.3 rad offset) then odom -> base_link."""
    m = Msgs(False)
    ev = room_events(m, odom=False, plan=PLAN[:64])
    off = (1.0, -0.5, 0.3)
    c, s = math.cos(off[2]), math.sin(off[2])
    for t in np.arange(0.0, T_END + 1e-9, 1.0):
        st = round(t * 1e9)
        ev.append(("/tf", "tf", st, m.tf([m.transform(st, "map", "odom", (off[0], off[1], 0.0),
                                                     off[2])])))
    for t, x, y, yaw in zip(ODOM_T, ODOM_X, ODOM_Y, ODOM_YAW, strict=True):
        st = round(t * 1e9)
        ev.append(("/tf", "tf", st, m.tf([m.transform(st, "odom", "base_link", (x, y, 0.0),
                                                     float(wrap(yaw)))])))
    rec = fusion.read_bag(write(tmp_path / "tf", ev))
    assert rec.settings["bag"]["pose_source"] == "/tf"
    assert rec.settings["bag"]["world_frame"] == "map"
    _, poses, _ = flat(rec)
    for (st, k, _), got in zip(PLAN[:64], poses, strict=True):
        x, y, th = sensor_world(st / 1e9, k)
        want = (off[0] + c * x - s * y, off[1] + s * x + c * y, th + off[2])
        np.testing.assert_allclose(got[:2], want[:2], atol=1e-9)
        assert abs(wrap(got[2] - want[2])) < 1e-9


def test_base_frame_flag_and_a_mount_chain(tmp_path):
    """Sonars hang off a ring frame below base_link; odometry is of base_footprint."""
    m = Msgs(False)
    ev = [e for e in room_events(m, plan=PLAN[:32], static=False)]
    ev = [(t, k, st, m.odom(st, msg.pose.pose.position.x, msg.pose.pose.position.y, 0.0,
                            child="base_footprint", quat=msg.pose.pose.orientation))
          if k == "odom" else (t, k, st, msg) for t, k, st, msg in ev]
    ring = [m.transform(0, "sonar_ring", f"sonar_{k:02d}", (MOUNTS[k][0] - 0.05, MOUNTS[k][1],
                                                              0.0), MOUNTS[k][3])
            for k in range(16)]
    ev.append(("/tf_static", "tf", 0, m.tf([
        m.transform(0, "base_footprint", "base_link", (0.0, 0.0, 0.1)),
        m.transform(0, "base_link", "sonar_ring", (0.05, 0.0, 0.1)), *ring])))
    bag = write(tmp_path / "chain", ev)
    rec = fusion.read_bag(bag)
    _, poses, _ = flat(rec)
    for (st, k, _), got in zip(PLAN[:32], poses, strict=True):
        np.testing.assert_allclose(got, _norm(sensor_world(st / 1e9, k)), atol=1e-9)
    rec2 = fusion.read_bag(bag, base_frame="base_link")
    assert rec2.settings["bag"]["base_frame"] == "base_link"
    np.testing.assert_allclose(rec2.poses, rec.poses, atol=1e-12)  # base_link is above it


def _norm(p):
    return np.array([p[0], p[1], wrap(p[2])], float)


# --------------------------------------------------------------- stereo --

FX, FY, CX, CY, BASE = 50.0, 52.0, 19.5, 14.5, 0.12
# The left optical frame (z forward, x right, y down) 0.15 m ahead of the axle, 0.4 m up.
CAM_XYZ = (0.15, 0.06, 0.4)


def optical_mount():
    """base_link-from-left-optical rotation: z_opt = x_base, x_opt = -y_base, y_opt = -z_base."""
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    from scipy.spatial.transform import Rotation

    return R, Rotation.from_matrix(R).as_quat()


def stereo_events(m: Msgs, encoding="rgb8", drop_right=None, info_tx=-FX * BASE,
                  stamps=(1.0, 2.0, 3.0)):
    _, q = optical_mount()
    T = m.T
    quat = T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])
    mount = []
    for frame, dy in (("left_optical", 0.0), ("right_optical", -BASE)):
        tr = m.transform(0, "base_link", frame, (CAM_XYZ[0], CAM_XYZ[1] + dy, CAM_XYZ[2]))
        tr.transform.rotation = quat
        mount.append(tr)
    ev = [("/tf_static", "tf", 0, m.tf(mount))]
    for t, x, y, yaw in zip(ODOM_T, ODOM_X, ODOM_Y, ODOM_YAW, strict=True):
        st = round(t * 1e9)
        ev.append(("/odom", "odom", st, m.odom(st, x, y, float(wrap(yaw)))))
    rng = np.random.default_rng(7)
    images = {}
    for t in stamps:
        st = round(t * 1e9)
        for side in ("left", "right"):
            rgb = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
            images[(st, side)] = rgb
            img = {"rgb8": rgb, "bgr8": rgb[..., ::-1], "mono8": rgb[..., 0],
                   "rgba8": np.dstack([rgb, np.full((30, 40), 255, np.uint8)])}.get(encoding, rgb)
            if not (side == "right" and drop_right == t):
                ev.append((f"/cam/{side}/image_rect", "image", st,
                           m.image(st, f"{side}_optical", img, encoding)))
            tx = 0.0 if side == "left" else info_tx
            ev.append((f"/cam/{side}/camera_info", "info", st,
                       m.info(st, f"{side}_optical", 40, 30, FX, FY, CX, CY, tx)))
    return ev, images


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "mono8", "rgba8"])
def test_stereo_pair_intrinsics_baseline_pose_and_pixels(tmp_path, encoding):
    m = Msgs(False)
    ev, images = stereo_events(m, encoding=encoding, drop_right=2.0)
    rec = fusion.read_bag(write(tmp_path / "st", ev))
    assert not rec.scans
    assert [f.time for f in rec.frames] == [1.0, 3.0]  # the pair missing its right image: out
    assert rec.settings["bag"]["dropped"]["stereo_unpaired"] == 1
    assert rec.settings["bag"]["stereo"][0] == ["/cam/left/image_rect", "/cam/left/camera_info"]
    R, _ = optical_mount()
    for f in rec.frames:
        st = round(f.time * 1e9)
        assert f.intrinsics == (FX, FY, CX, CY)
        assert f.baseline == pytest.approx(BASE, abs=1e-12)
        want = images[(st, "left")]
        np.testing.assert_array_equal(f.left, want[..., 0] if encoding == "mono8" else want)
        bx, by, byaw = truth(f.time)
        c, s = math.cos(byaw), math.sin(byaw)
        Rb = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        np.testing.assert_allclose(f.left_pose[:3, :3], Rb @ R, atol=1e-12)
        np.testing.assert_allclose(f.left_pose[:3, 3],
                                   np.array([bx, by, 0]) + Rb @ np.array(CAM_XYZ), atol=1e-9)
        # The right camera is +B along the left camera's x axis (image right).
        np.testing.assert_allclose(f.right_pose[:3, 3] - f.left_pose[:3, 3],
                                   BASE * f.left_pose[:3, 0], atol=1e-12)
    with pytest.raises(ValueError, match="no sonar or stereo data"):
        fusion.read_bag(write(tmp_path / "none", ev), stereo=False)


# ------------------------------------------------- malformed / incomplete --


def _bag_from(events, **kw):
    def make(tmp):
        return write(tmp / "b", events(Msgs(False)), **kw)

    return make


def _truncated(tmp):
    bag = write(tmp / "b", room_events(Msgs(False), plan=PLAN[:160]))
    f = bag / "b.mcap"
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    return bag


def _truncated_ros1(tmp):
    bag = write(tmp / "b.bag", room_events(Msgs(True), plan=PLAN[:160]), ros1=True)
    bag.write_bytes(bag.read_bytes()[: bag.stat().st_size // 2])
    return bag


def _garbage_metadata(tmp):
    bag = write(tmp / "b", room_events(Msgs(False), plan=PLAN[:16]))
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed")
    return bag


def _junk_bag(tmp):
    p = tmp / "junk.bag"
    p.write_bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    return p


def _empty_folder(tmp):
    (tmp / "b").mkdir()
    return tmp / "b"


def _replace(events, kind, fn):
    return [(t, k, st, fn(st, msg)) if k == kind else (t, k, st, msg)
            for t, k, st, msg in events]


def _odom_backwards(m):
    ev = room_events(m, plan=PLAN[:16])
    odom = [e for e in ev if e[0] == "/odom"]
    a, b = odom[3], odom[4]
    # Swap two headers: the log times stay in order, the stamps go back.
    out = []
    for e in ev:
        if e is a:
            out.append((e[0], e[1], e[2], b[3]))
        elif e is b:
            out.append((e[0], e[1], e[2], a[3]))
        else:
            out.append(e)
    return out


def _range_backwards(m):
    ev = room_events(m, plan=[])
    for i, st in enumerate((NS, NS // 2)):
        ev.append(("/sonar/s00", "range", NS + i, m.range(st, "sonar_00", 2.0)))
    return ev


def _two_odoms(m):
    ev = room_events(m, plan=PLAN[:16])
    return ev + [("/odom2", "odom", e[2], e[3]) for e in ev if e[0] == "/odom"]


def _unmounted(m):
    ev = room_events(m, plan=[])
    return [*ev, ("/sonar/x", "range", NS, m.range(NS, "sonar_99", 2.0))]


def _no_frame_id(m):
    ev = room_events(m, plan=[])
    return [*ev, ("/sonar/x", "range", NS, m.range(NS, "", 2.0))]


def _mixed_sonars(m):
    ev = room_events(m, plan=PLAN[:16])
    return [*ev, ("/ir", "range", NS, m.range(NS, "sonar_00", 1.0, fov=0.05))]


def _zero_fov(m):
    ev = room_events(m, plan=[])
    return [*ev, ("/s", "range", NS, m.range(NS, "sonar_00", 1.0, fov=0.0))]


def _zero_quat(m):
    q = m.T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0)
    return _replace(room_events(m, plan=PLAN[:16]), "odom",
                    lambda st, msg: m.odom(st, 1.0, 1.0, 0.0, quat=q))


def _frames_change(m):
    return _replace(room_events(m, plan=PLAN[:16]), "odom",
                    lambda st, msg: m.odom(st, 1.0, 1.0, 0.0, child="base_link" if st < 5e9
                                           else "base_footprint"))


def _all_outside(m):
    return room_events(m, plan=[(round((T_END + 5) * 1e9), 0, 2.0)])


def _no_sensors(m):
    return room_events(m, plan=[])


def _no_poses(m):
    return room_events(m, plan=PLAN[:16], odom=False)


def _bad_settings(m):
    return [*room_events(m, plan=PLAN[:16]),
            ("/sonarsift/settings", "string", 0, m.string("{not json"))]


def _bad_encoding(m):
    ev, _ = stereo_events(m)
    return _replace(ev, "image", lambda st, msg: m.image(
        st, msg.header.frame_id, np.zeros((30, 160), np.uint8), "32FC1"))


def _short_image(m):
    ev, _ = stereo_events(m)

    def cut(st, msg):
        msg.data = msg.data[:100]
        return msg

    return _replace(ev, "image", cut)


def _zero_baseline(m):
    return stereo_events(m, info_tx=0.0)[0]


def _three_cameras(m):
    ev, _ = stereo_events(m)
    return [(t.replace("/left/", "/a/").replace("/right/", "/b/"), k, st, msg)
            for t, k, st, msg in ev] + [
        (t.replace("/left/", "/c/"), k, st, msg) for t, k, st, msg in ev if "/left/" in t]


def _no_messages(tmp):
    return write(tmp / "b", [], empty_topics=[("/odom", "odom")])


MALFORMED = [
    ("missing", lambda tmp: tmp / "nothing_here", {}, "does not exist"),
    ("empty folder", _empty_folder, {}, "without metadata.yaml"),
    ("garbage metadata", _garbage_metadata, {}, "cannot read bag"),
    ("truncated mcap", _truncated, {}, r"(cannot read|truncated or corrupt)"),
    ("truncated ros1", _truncated_ros1, {}, r"(cannot read|truncated or corrupt)"),
    ("junk .bag", _junk_bag, {}, "neither a ROS 1 .bag"),
    ("no messages", _no_messages, {}, "holds no messages"),
    ("no sensors", _bag_from(_no_sensors), {}, "no sonar or stereo data"),
    ("no poses", _bag_from(_no_poses), {}, "no poses"),
    ("two odometry topics", _bag_from(_two_odoms), {}, "several nav_msgs/Odometry"),
    ("unmounted sonar", _bag_from(_unmounted), {}, "'sonar_99' are not connected"),
    ("no frame_id", _bag_from(_no_frame_id), {}, "no header.frame_id"),
    ("odom stamps backwards", _bag_from(_odom_backwards), {}, "go backwards on /odom"),
    ("range stamps backwards", _bag_from(_range_backwards), {}, "go backwards on /sonar/s00"),
    ("all readings outside the poses", _bag_from(_all_outside), {}, "outside the poses"),
    ("two kinds of range sensor", _bag_from(_mixed_sonars), {}, "disagree on their sonar"),
    ("zero field of view", _bag_from(_zero_fov), {}, "field_of_view"),
    ("zero quaternion", _bag_from(_zero_quat), {}, "not a rotation"),
    ("odometry frames change", _bag_from(_frames_change), {}, "changes frames"),
    ("settings not JSON", _bag_from(_bad_settings), {}, "not valid JSON"),
    ("unsupported encoding", _bag_from(_bad_encoding), {}, "encoding '32FC1'"),
    ("truncated image", _bag_from(_short_image), {}, "truncated or inconsistent"),
    ("zero baseline", _bag_from(_zero_baseline), {}, "baseline"),
    ("no left/right pair", _bag_from(_three_cameras), {}, "cannot tell the stereo pair"),
    ("stereo namespace lacks info", _bag_from(lambda m: stereo_events(m)[0]),
     {"stereo": ("/cam/left", "/cam")}, "must hold one sensor_msgs/Image"),
    ("sonar topic missing", _bag_from(lambda m: room_events(m, plan=PLAN[:16])),
     {"sonar_topics": ["/nope"]}, "no topic '/nope'"),
    ("sonar topic wrong type", _bag_from(lambda m: room_events(m, plan=PLAN[:16])),
     {"sonar_topics": ["/odom"]}, "is nav_msgs/msg/Odometry, not sensor_msgs/Range"),
    ("odom topic wrong type", _bag_from(lambda m: room_events(m, plan=PLAN[:16])),
     {"odom_topic": "/sonar/s00"}, "not nav_msgs/Odometry"),
    ("unknown base frame", _bag_from(lambda m: room_events(m, plan=PLAN[:16])),
     {"base_frame": "nowhere"}, "'nowhere' are not connected in /tf_static"),
    ("tf never moves the base", _bag_from(lambda m: [
        e for e in room_events(m, plan=PLAN[:16]) if e[0] != "/odom"] + [
        ("/tf", "tf", 0, m.tf([m.transform(0, "map", "odom", (0.0, 0.0, 0.0))]))]),
     {}, "never moves 'base_link'"),
]


@pytest.mark.parametrize(("name", "make", "kwargs", "needle"), MALFORMED,
                         ids=[c[0] for c in MALFORMED])
def test_malformed_or_incomplete_bags_give_one_named_error(tmp_path, name, make, kwargs,
                                                           needle):
    path = make(tmp_path)
    with pytest.raises(ValueError, match=needle) as err:
        fusion.read_bag(path, **kwargs)
    msg = str(err.value)
    assert str(path) in msg  # names the bag
    assert "\n" not in msg.strip()


def test_is_bag():
    assert not fusion.is_bag("run.npz")
    assert fusion.is_bag("run.bag")
    assert fusion.is_bag(Path(__file__).parent)


# -------------------------------------------------------------- writing --


def _drive_with_frames(n_scans=30):
    from sonarsift.benchmarks.bench_bag import synthetic_drive

    rec, mounts, (times, base) = synthetic_drive(n_scans, seed=3)
    R, _ = optical_mount()
    cams = np.zeros((2, 4, 4))
    for i, dy in enumerate((0.0, -BASE)):
        cams[i, :3, :3] = R
        cams[i, :3, 3] = (CAM_XYZ[0], CAM_XYZ[1] + dy, CAM_XYZ[2])
        cams[i, 3, 3] = 1.0
    rng = np.random.default_rng(5)
    frames = []
    for k in range(0, n_scans, 10):
        W = base[k]
        frames.append(fusion.StereoFrame(
            left=rng.integers(0, 256, (30, 40, 3), dtype=np.uint8),
            right=rng.integers(0, 256, (30, 40, 3), dtype=np.uint8),
            intrinsics=(FX, FY, CX, CY), baseline=BASE, left_pose=W @ cams[0],
            right_pose=W @ cams[1], time=times[k]))
    rec = fusion.Recording(scans=rec.scans, frames=frames, poses=rec.poses,
                           settings={**rec.settings, "note": "synthetic"})
    return rec, mounts, cams, (times, base)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_write_bag_reads_back(tmp_path, storage):
    rec, mounts, cams, track = _drive_with_frames()
    bag = fusion.write_bag(tmp_path / "out", rec, sonar_mounts=mounts, camera_mounts=cams,
                           base_track=track, storage=storage)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left
    back = fusion.read_bag(bag)
    assert back.settings["note"] == "synthetic"
    assert back.settings["bag"]["pose_source"] == "/odom"
    assert set(back.settings) == {*rec.settings, "bag"}
    assert len(back.scans) == len(rec.scans)
    for a, b in zip(back.scans, rec.scans, strict=True):
        np.testing.assert_array_equal(a.ranges, b.ranges)  # already float32 values
        # The geometry exactly, though Range holds it in float32.
        assert (a.aperture, a.min_range, a.max_range) == (b.aperture, b.min_range, b.max_range)
        np.testing.assert_array_equal(a.no_echo, b.no_echo)
        np.testing.assert_allclose(a.poses, b.poses, atol=1e-12)
        assert a.time == pytest.approx(b.time, abs=1e-9)
    assert len(back.frames) == len(rec.frames)
    for a, b in zip(back.frames, rec.frames, strict=True):
        np.testing.assert_array_equal(a.left, b.left)
        np.testing.assert_array_equal(a.right, b.right)
        assert a.intrinsics == b.intrinsics
        assert a.baseline == pytest.approx(b.baseline, abs=1e-12)
        np.testing.assert_allclose(a.left_pose, b.left_pose, atol=1e-12)
        np.testing.assert_allclose(a.right_pose, b.right_pose, atol=1e-12)
    np.testing.assert_allclose(back.poses, rec.poses, atol=1e-9)


def test_write_bag_refuses_mounts_that_do_not_fit_and_writes_nothing(tmp_path):
    rec, mounts, cams, track = _drive_with_frames()
    bad = mounts.copy()
    bad[3, 0, 3] += 0.01
    with pytest.raises(ValueError, match="mounts or the track are wrong"):
        fusion.write_bag(tmp_path / "out", rec, sonar_mounts=bad, camera_mounts=cams,
                         base_track=track)
    with pytest.raises(ValueError, match="camera_mounts"):
        fusion.write_bag(tmp_path / "out", rec, sonar_mounts=mounts, base_track=track)
    with pytest.raises(ValueError, match="rigid"):
        fusion.write_bag(tmp_path / "out", rec, sonar_mounts=mounts * 2, camera_mounts=cams,
                         base_track=track)
    assert list(tmp_path.iterdir()) == []


def test_write_bag_never_overwrites_and_leaves_no_half_bag(tmp_path, monkeypatch):
    rec, mounts, cams, track = _drive_with_frames()
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    with pytest.raises(ValueError, match="exists"):
        fusion.write_bag(tmp_path / "out", rec, sonar_mounts=mounts, camera_mounts=cams,
                         base_track=track)
    assert (tmp_path / "out" / "keep.txt").read_text() == "mine"

    import sonarsift.fusion.rosbag as rb

    def fail(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rb.os, "rename", fail)
    with pytest.raises(ValueError, match="No space left"):
        fusion.write_bag(tmp_path / "new", rec, sonar_mounts=mounts, camera_mounts=cams,
                         base_track=track)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
