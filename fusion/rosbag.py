"""ROS bags in and out: map a robot's ROS 1 or ROS 2 log, and write a drive as a ROS 2 bag.

:func:`read_bag` turns a ROS 1 ``.bag`` file or a ROS 2 bag folder (sqlite3
or MCAP storage) into a :class:`~fusion.recording.Recording`, so a real robot's log
maps through :func:`fusion.replay` like a recording of the simulator;
:func:`write_bag` writes a recording as a ROS 2 bag in exactly the
conventions :func:`read_bag` reads. Both use the ``rosbags`` package (pure
Python, no ROS installation), imported inside the functions so that
``import fusion`` stays fast. The conventions, topic by topic, are in
``docs/formats.md`` ("ROS bags").

What is read
------------
- **Sonar**: ``sensor_msgs/Range``, one topic per transducer or one shared
  topic told apart by ``header.frame_id``. REP 117: ``+inf`` is no detection
  (a no-echo reading at ``max_range``), ``-inf`` a detection too close to
  measure, and other values outside ``[min_range, max_range]`` (or NaN) are
  invalid; both of the latter carry nothing the inverse model could use
  (it skips readings below the blind zone), so they are dropped. The
  aperture is ``field_of_view``. Readings are sorted by stamp (transducers
  in name order at equal stamps) and grouped into scans: a scan collects
  consecutive readings until a transducer fires again, which gives one scan
  per firing round of a sequentially fired ring and one per stamp when the
  ring is stamped at once. Each reading keeps the pose at its own stamp, so
  the grouping only sets a scan's time (its last reading's stamp).
- **Stereo**: ``sensor_msgs/Image`` and ``CameraInfo`` of a rectified left
  and right camera; intrinsics from the left projection matrix ``P``, the
  baseline from the right one (``P[0,3] = -fx·B``).
- **Poses**: ``nav_msgs/Odometry``, or else the ``/tf`` chain (REP 105:
  ``map`` or ``odom`` to the base frame); sensor mounts from ``/tf_static``.
  Every message is paired with the pose at its header stamp, interpolated
  between the two nearest poses: position linearly, orientation by slerp,
  which for a planar robot is the yaw along the shorter arc. Messages
  outside the poses' time span are dropped (and counted).

Topics are found by message type when that is unambiguous; the keyword
arguments (the ``sonarsift map`` flags) override.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .recording import Recording
from .types import SonarScan, StereoFrame

__all__ = [
    "BAG_BASE_FRAME",
    "BAG_GROUND_TRUTH_TOPIC",
    "BAG_ODOM_FRAME",
    "BAG_ODOM_TOPIC",
    "BAG_SETTINGS_TOPIC",
    "BAG_SONAR_GEOMETRY_KEY",
    "BAG_STEREO_NAMESPACES",
    "BAG_WORLD_FRAME",
    "is_bag",
    "read_bag",
    "sonar_frame",
    "write_bag",
]

#: Frames and topics :func:`write_bag` writes (REP 105 names).
BAG_WORLD_FRAME = "map"
BAG_ODOM_FRAME = "odom"
BAG_BASE_FRAME = "base_link"
BAG_ODOM_TOPIC = "/odom"
BAG_GROUND_TRUTH_TOPIC = "/ground_truth/pose"
#: JSON settings of the run (``std_msgs/String``), read back into ``Recording.settings``.
BAG_SETTINGS_TOPIC = "/sonarsift/settings"
#: Key under which :func:`write_bag` adds the scans' sonar geometry, in full
#: precision, to the settings it writes: ``Range`` holds it in float32, and
#: :func:`read_bag` gives the scans the written values back (and drops the key).
BAG_SONAR_GEOMETRY_KEY = "sonar_geometry"
#: Namespaces of the left and right cameras: ``NS/image_rect`` and ``NS/camera_info``.
BAG_STEREO_NAMESPACES = ("/stereo/left", "/stereo/right")
_CAMERA_FRAMES = ("left_camera_optical_frame", "right_camera_optical_frame")
_SONAR_NS = "/sonar"

_RANGE = "sensor_msgs/msg/Range"
_IMAGE = "sensor_msgs/msg/Image"
_INFO = "sensor_msgs/msg/CameraInfo"
_ODOM = "nav_msgs/msg/Odometry"
_STRING = "std_msgs/msg/String"
_POSE = "geometry_msgs/msg/PoseStamped"
_TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
_ENCODINGS = {"mono8": 1, "8uc1": 1, "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}


def sonar_frame(i: int) -> str:
    """Frame (and topic leaf) of transducer ``i`` in a bag :func:`write_bag` writes."""
    return f"sonar_{i:02d}"


# --------------------------------------------------------------------------- #
# Poses: rigid transforms, tracks interpolated at stamps, the static tf tree
# --------------------------------------------------------------------------- #


def _rot(quats: np.ndarray):
    """Return scipy Rotations of ``(n, 4)`` ROS quaternions ``(x, y, z, w)``."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(quats)


def _matrix(t: Sequence[float], q: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _rot(np.asarray(q, float)[None]).as_matrix()[0]
    T[:3, 3] = t
    return T


def _check_quat(q: np.ndarray, what: str) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    norm = np.linalg.norm(q, axis=1)
    bad = ~(np.isfinite(norm) & (norm > 1e-9))
    if bad.any():
        raise ValueError(f"{what}: quaternion {q[int(np.flatnonzero(bad)[0])].tolist()} "
                         "is not a rotation (zero or non-finite)")
    return q / norm[:, None]


@dataclass
class _Track:
    """Poses of one frame in a fixed frame at stamps (ns), interpolated in between."""

    stamps: np.ndarray  # (n,) int64, non-decreasing
    pos: np.ndarray  # (n, 3)
    quat: np.ndarray  # (n, 4) x, y, z, w

    def at(self, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(inside (m,), positions (k, 3), rotation matrices (k, 3, 3))`` at ``ts``.

        Only stamps inside ``[stamps[0], stamps[-1]]`` get a pose (``inside``).
        A stamp equal to a pose's gets that pose exactly.
        """
        ts = np.asarray(ts, dtype=np.int64)
        s = self.stamps
        inside = (ts >= s[0]) & (ts <= s[-1])
        q = ts[inside]
        i = np.clip(np.searchsorted(s, q, side="right") - 1, 0, len(s) - 1)
        exact = s[i] == q
        pos = self.pos[i].copy()
        rot = _rot(self.quat[i])
        if not exact.all():
            j = np.flatnonzero(~exact)
            a, b = i[j], i[j] + 1
            w = (q[j] - s[a]).astype(np.float64) / (s[b] - s[a]).astype(np.float64)
            pos[j] = self.pos[a] + w[:, None] * (self.pos[b] - self.pos[a])
            r0, r1 = _rot(self.quat[a]), _rot(self.quat[b])
            # Slerp: the relative rotation's rotation vector is its shorter arc.
            step = (r0.inv() * r1).as_rotvec()
            mid = (r0 * _rot_from_rotvec(w[:, None] * step)).as_quat()
            quat = rot.as_quat()
            quat[j] = mid
            rot = _rot(quat)
        return inside, pos, rot.as_matrix()


def _rot_from_rotvec(v: np.ndarray):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(v)


def _compose(pos: np.ndarray, mat: np.ndarray, mount: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World pose of a frame ``mount`` (4x4, in the tracked frame) at tracked poses."""
    p = pos + mat @ mount[:3, 3]
    return p, mat @ mount[:3, :3]


def _planar(pos: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """``(x, y, θ)`` rows: position and the heading of each frame's x axis."""
    return np.column_stack([pos[:, 0], pos[:, 1], np.arctan2(mat[:, 1, 0], mat[:, 0, 0])])


class _StaticTree:
    """The ``/tf_static`` transforms: each child frame's pose in its parent."""

    def __init__(self, where: str) -> None:
        self.where = where
        self.parent: dict[str, tuple[str, np.ndarray]] = {}

    def add(self, parent: str, child: str, T: np.ndarray) -> None:
        self.parent[child] = (parent, T)

    def _chain(self, frame: str) -> dict[str, np.ndarray]:
        """Every ancestor of ``frame`` (itself included) with the pose of ``frame`` in it."""
        out = {frame: np.eye(4)}
        cur, T = frame, np.eye(4)
        while cur in self.parent:
            par, T_pc = self.parent[cur]
            T = T_pc @ T
            if par in out:
                raise ValueError(f"{self.where}: /tf_static has a cycle through frame {par!r}")
            out[par] = T
            cur = par
        return out

    def transform(self, target: str, source: str) -> np.ndarray:
        """Pose of frame ``source`` in frame ``target`` (4x4)."""
        if target == source:
            return np.eye(4)
        up_s, up_t = self._chain(source), self._chain(target)
        for anc, T_as in up_s.items():
            if anc in up_t:
                return np.linalg.solve(up_t[anc], T_as)
        known = sorted(set(self.parent) | {p for p, _ in self.parent.values()})
        raise ValueError(
            f"{self.where}: frames {target!r} and {source!r} are not connected in /tf_static "
            f"(frames there: {_some(known)}); pass --base-frame or add the mount"
        )


# --------------------------------------------------------------------------- #
# Reading
# --------------------------------------------------------------------------- #


def is_bag(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a ROS bag: a ``.bag`` file, a bag folder, or an ``.mcap``/``.db3``."""
    p = Path(path)
    if p.is_dir():
        return True
    if p.suffix.lower() in (".bag", ".mcap", ".db3"):
        return True
    if p.is_file():
        with p.open("rb") as fh:
            head = fh.read(16)
        return head.startswith((b"#ROSBAG", b"\x89MCAP", b"SQLite format 3\x00"))
    return False


def _bag_path(path: Path) -> tuple[Path, str]:
    """Return the path rosbags opens and ``"rosbag1"``/``"rosbag2"`` (ValueError if neither)."""
    if not path.exists():
        raise ValueError(f"bag {path} does not exist")
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise ValueError(f"bag {path} is a folder without metadata.yaml: not a ROS 2 bag")
        return path, "rosbag2"
    with path.open("rb") as fh:
        head = fh.read(16)
    if head.startswith(b"#ROSBAG V2.0"):
        return path, "rosbag1"
    if head.startswith(b"#ROSBAG"):
        version = head.split(b"\n")[0].decode("ascii", "replace")
        raise ValueError(f"bag {path}: {version} is not ROS 1 bag format 2.0, the only one "
                         "rosbags reads")
    if head.startswith((b"\x89MCAP", b"SQLite format 3\x00")):
        if (path.parent / "metadata.yaml").is_file():
            return path.parent, "rosbag2"
        return path, "rosbag2"
    raise ValueError(f"bag {path} is neither a ROS 1 .bag, an MCAP file nor a ROS 2 bag folder")


def _some(names: list[str], n: int = 10) -> str:
    """At most ``n`` names for a message, and how many more there are."""
    if not names:
        return "none"
    more = f" and {len(names) - n} more" if len(names) > n else ""
    return ", ".join(names[:n]) + more


def _stamp(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _frame_id(name: str) -> str:
    # tf2 frame ids carry no leading slash; ROS 1 bags often do.
    return str(name).lstrip("/")


def _field(msg, *names):
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    raise AttributeError(names[0])


def _namespace(topic: str) -> str:
    return topic.rsplit("/", 1)[0] if "/" in topic.strip("/") else ""


def _decode_image(msg, where: str) -> np.ndarray:
    enc = str(msg.encoding).lower()
    if enc not in _ENCODINGS:
        raise ValueError(f"{where}: image encoding {msg.encoding!r} is not supported "
                         f"(supported: {', '.join(_ENCODINGS)})")
    ch = _ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if h < 1 or w < 1 or step < w * ch or data.size < h * step:
        raise ValueError(f"{where}: image of {w}x{h} {enc} with step {step} holds "
                         f"{data.size} bytes: truncated or inconsistent")
    img = data[: h * step].reshape(h, step)[:, : w * ch].reshape(h, w, ch)
    if enc in ("mono8", "8uc1"):
        return img[..., 0].copy()
    if enc.startswith("bgr"):
        return np.ascontiguousarray(img[..., 2::-1])
    return np.ascontiguousarray(img[..., :3])


@dataclass
class _Camera:
    image_topic: str
    info_topic: str
    images: list = field(default_factory=list)  # (stamp, frame_id, array)
    infos: list = field(default_factory=list)  # (stamp, P (12,), width, height)


class _Monotonic:
    """Refuse header stamps that go backwards within one stream."""

    def __init__(self, where: str) -> None:
        self.where = where
        self.last: dict[str, int] = {}

    def check(self, key: str, stamp: int) -> None:
        prev = self.last.get(key)
        if prev is not None and stamp < prev:
            raise ValueError(
                f"{self.where}: header stamps go backwards on {key}: {stamp / 1e9:.9f} s after "
                f"{prev / 1e9:.9f} s"
            )
        self.last[key] = stamp


def _select_topics(topics: dict[str, str | None], where: str, sonar_topics, odom_topic, stereo):
    """Choose the sonar, pose and stereo topics by type, or check the ones given."""

    def typed(names, want: tuple[str, ...], what: str) -> list[str]:
        out = []
        for t in names:
            if t not in topics:
                raise ValueError(f"{where}: no topic {t!r} in the bag (topics: "
                                 f"{_some(sorted(topics))})")
            if topics[t] not in want:
                raise ValueError(f"{where}: topic {t!r} is {topics[t]}, not {what}")
            out.append(t)
        return out

    by_type: dict[str, list[str]] = {}
    for t, ty in sorted(topics.items()):
        by_type.setdefault(str(ty), []).append(t)

    if sonar_topics is not None:
        sonar = typed(list(sonar_topics), (_RANGE,), "sensor_msgs/Range")
    else:
        sonar = by_type.get(_RANGE, [])

    tf = [t for ty in _TF_TYPES for t in by_type.get(ty, []) if t.rsplit("/", 1)[-1] == "tf"]
    tf_static = [t for ty in _TF_TYPES for t in by_type.get(ty, [])
                 if t.rsplit("/", 1)[-1] == "tf_static"]
    if odom_topic is not None:
        odom = typed([odom_topic], (_ODOM,), "nav_msgs/Odometry")[0]
    else:
        cands = by_type.get(_ODOM, [])
        if len(cands) > 1:
            raise ValueError(f"{where}: several nav_msgs/Odometry topics ({', '.join(cands)}); "
                             "pick one with --odom-topic")
        odom = cands[0] if cands else None
    if odom is None and not tf:
        raise ValueError(f"{where}: no poses: the bag has neither a nav_msgs/Odometry topic "
                         "nor /tf")

    cams = None
    if stereo is False:
        pass
    elif stereo is not None:
        left_ns, right_ns = stereo
        cams = (_camera_in(by_type, left_ns, where, required=True),
                _camera_in(by_type, right_ns, where, required=True))
    elif by_type.get(_IMAGE):
        found = {}
        for side in ("left", "right"):
            nss = sorted({ns for t in by_type[_IMAGE]
                          if side in (ns := _namespace(t)).lower()})
            got = [c for ns in nss if (c := _camera_in(by_type, ns, where, required=False))]
            if len(got) == 1:
                found[side] = got[0]
        if len(found) != 2:
            raise ValueError(
                f"{where}: cannot tell the stereo pair among the image topics "
                f"({', '.join(by_type[_IMAGE])}); pass --stereo LEFT_NS,RIGHT_NS (the namespaces "
                "holding each camera's image and camera_info) or --stereo none"
            )
        cams = (found["left"], found["right"])
    settings = BAG_SETTINGS_TOPIC if topics.get(BAG_SETTINGS_TOPIC) == _STRING else None
    return sonar, odom, tf, tf_static, cams, settings


def _camera_in(by_type, ns: str, where: str, *, required: bool) -> _Camera | None:
    """Find the one image (a rectified one if several) and camera_info topic in ``ns``."""
    ns = "/" + ns.strip("/")
    imgs = [t for t in by_type.get(_IMAGE, []) if _namespace(t) == ns]
    if len(imgs) > 1:
        imgs = [t for t in imgs if "rect" in t.rsplit("/", 1)[-1]] or imgs
    infos = [t for t in by_type.get(_INFO, []) if _namespace(t) == ns]
    if len(imgs) == 1 and len(infos) == 1:
        return _Camera(imgs[0], infos[0])
    if not required:
        return None
    raise ValueError(f"{where}: namespace {ns!r} must hold one sensor_msgs/Image (found "
                     f"{len(imgs)}) and one sensor_msgs/CameraInfo topic (found {len(infos)})")


def _iter_messages(reader, conns, where: str, progress: bool) -> Iterator[tuple[str, Any]]:
    """(topic, message) in log-time order; any rosbags failure becomes one ValueError."""
    from tqdm import tqdm

    total = sum(int(c.msgcount) for c in conns)
    bar = tqdm(total=total, desc="reading bag", unit="msg", leave=False,
               disable=None if progress else True)
    try:
        it = reader.messages(connections=conns)
        while True:
            try:
                item = next(it)
                conn, _, raw = item
                msg = reader.deserialize(raw, conn.msgtype)
            except StopIteration:
                return
            except Exception as exc:  # rosbags' storage back ends raise many kinds
                raise ValueError(f"{where}: truncated or corrupt message data "
                                 f"({type(exc).__name__}: {exc})") from exc
            bar.update(1)
            yield conn.topic, msg
    finally:
        bar.close()


def read_bag(
    path: str | os.PathLike,
    *,
    sonar_topics: Sequence[str] | None = None,
    odom_topic: str | None = None,
    stereo: tuple[str, str] | bool | None = None,
    base_frame: str | None = None,
    progress: bool = False,
) -> Recording:
    """Read a ROS 1 ``.bag`` or a ROS 2 bag (sqlite3 or MCAP) into a :class:`Recording`.

    Parameters
    ----------
    path : path-like
        A ROS 1 ``.bag`` file, a ROS 2 bag folder (holding ``metadata.yaml``)
        or a bare ``.mcap`` file.
    sonar_topics : sequence of str, optional
        ``sensor_msgs/Range`` topics of the sonar ring; default every Range
        topic in the bag.
    odom_topic : str, optional
        The ``nav_msgs/Odometry`` topic; default the only one, else ``/tf``.
    stereo : (left_ns, right_ns), False or None
        Namespaces of the left and right camera, each holding one
        ``sensor_msgs/Image`` (the rectified one if several) and one
        ``sensor_msgs/CameraInfo`` topic; ``False`` ignores the cameras; by
        default the pair is found by the words "left" and "right" in the
        namespaces.
    base_frame : str, optional
        The robot frame the trajectory is of; default the odometry's
        ``child_frame_id``, or ``base_link`` with ``/tf``.
    progress : bool
        Show a progress bar (on a terminal).

    Returns
    -------
    Recording
        Scans with world transducer poses, stereo frames (images, intrinsics,
        baseline, world camera poses) and the base frame's trajectory ``[t, x,
        y, θ]`` (times in seconds of the bag's clock); each scan carries the
        Range messages' aperture and ranges. ``settings`` holds the bag's
        ``/sonarsift/settings`` if present, and ``"bag"``: what was read and
        how many messages were dropped.

    Raises
    ------
    ValueError
        Naming the bag and the problem: missing, truncated or corrupt bag,
        no poses, no sonar or stereo data, ambiguous topics, frames not
        connected in ``/tf_static``, header stamps going backwards,
        inconsistent sonar parameters, unsupported image encodings, a
        camera without camera_info, a baseline that is not positive.
    """
    path = Path(path)
    if sonar_topics is not None and (isinstance(sonar_topics, str) or not all(
            isinstance(t, str) and t for t in sonar_topics)):
        raise ValueError(f"sonar_topics must be a sequence of topic names, got {sonar_topics!r}")
    bag, kind = _bag_path(path)
    where = f"bag {path}"
    if stereo is not None and stereo is not False:
        if (not isinstance(stereo, (tuple, list)) or len(stereo) != 2
                or not all(isinstance(s, str) and s.strip("/") for s in stereo)):
            raise ValueError(f"stereo must be (left_namespace, right_namespace), got {stereo!r}")
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    try:
        # Only bags recorded before ROS 2 Iron lack their message definitions, and
        # Humble's are the ones those used (sensor_msgs/Range without Jazzy's variance).
        reader = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own, OSError, yaml, sqlite, mcap errors
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise ValueError(f"cannot read {where} (truncated, corrupt or not a bag): {msg}") from exc
    try:
        topics = {name: info.msgtype for name, info in reader.topics.items()}
        if not topics or reader.message_count == 0:
            raise ValueError(f"{where} holds no messages")
        sonar, odom, tf, tf_static, cams, settings_topic = _select_topics(
            topics, where, sonar_topics, odom_topic, stereo)
        return _read(reader, where, kind, sonar, odom, tf, tf_static, cams, settings_topic,
                     base_frame, progress)
    finally:
        with contextlib.suppress(Exception):
            reader.close()


def _read(reader, where, kind, sonar, odom, tf, tf_static, cams, settings_topic, base_frame,
          progress) -> Recording:
    if odom:
        tf = []  # the odometry gives the poses; /tf would only repeat them
    wanted = set(sonar) | set(tf) | set(tf_static)
    if odom:
        wanted.add(odom)
    if cams:
        wanted |= {cams[0].image_topic, cams[0].info_topic, cams[1].image_topic,
                   cams[1].info_topic}
    if settings_topic:
        wanted.add(settings_topic)
    conns = [c for c in reader.connections if c.topic in wanted]
    sonar_set = set(sonar)
    cam_of = {}
    for side, cam in enumerate(cams or ()):
        cam_of[cam.image_topic] = (side, "image")
        cam_of[cam.info_topic] = (side, "info")
    mono = _Monotonic(where)
    static = _StaticTree(where)
    ranges: list[tuple] = []  # (stamp, topic, frame, fov, rmin, rmax, r)
    odoms: list[tuple] = []  # (stamp, frame, child, pos, quat)
    dyn: dict[tuple[str, str], list] = {}  # (parent, child) -> [(stamp, t, q)]
    settings: dict = {}
    for topic, msg in _iter_messages(reader, conns, where, progress):
        if topic in sonar_set:
            st = _stamp(msg.header)
            mono.check(topic, st)
            ranges.append((st, topic, _frame_id(msg.header.frame_id), float(msg.field_of_view),
                           float(msg.min_range), float(msg.max_range), float(msg.range)))
        elif topic == odom:
            st = _stamp(msg.header)
            mono.check(topic, st)
            p, o = msg.pose.pose.position, msg.pose.pose.orientation
            odoms.append((st, _frame_id(msg.header.frame_id), _frame_id(msg.child_frame_id),
                          (p.x, p.y, p.z), (o.x, o.y, o.z, o.w)))
        elif topic in cam_of:
            side, what = cam_of[topic]
            st = _stamp(msg.header)
            mono.check(topic, st)
            cam = cams[side]
            if what == "image":
                cam.images.append((st, _frame_id(msg.header.frame_id),
                                   _decode_image(msg, f"{where}: {topic}")))
            else:
                p = np.asarray(_field(msg, "p", "P"), dtype=np.float64).reshape(-1)
                cam.infos.append((st, p, int(msg.width), int(msg.height)))
        elif topic in tf or topic in tf_static:
            is_static = topic in tf_static
            for tr in msg.transforms:
                parent, child = _frame_id(tr.header.frame_id), _frame_id(tr.child_frame_id)
                tt, rq = tr.transform.translation, tr.transform.rotation
                t3, q4 = (tt.x, tt.y, tt.z), (rq.x, rq.y, rq.z, rq.w)
                q4 = tuple(_check_quat(np.array(q4), f"{where}: {topic} {parent}->{child}")[0])
                if is_static:
                    static.add(parent, child, _matrix(t3, q4))
                else:
                    st = _stamp(tr.header)
                    mono.check(f"{topic} {parent}->{child}", st)
                    dyn.setdefault((parent, child), []).append((st, t3, q4))
        elif topic == settings_topic:
            try:
                got = json.loads(msg.data)
            except ValueError as exc:
                raise ValueError(f"{where}: {topic} is not valid JSON ({exc})") from exc
            if not isinstance(got, dict):
                raise ValueError(f"{where}: {topic} must hold a JSON object")
            settings = got

    track, pose_frame, world_frame, source = _pose_track(where, odom, odoms, dyn, base_frame)
    base = base_frame or pose_frame
    T_pb = static.transform(pose_frame, base)
    _, pos, mat = track.at(track.stamps)
    bpos, bmat = _compose(pos, mat, T_pb)
    times = track.stamps / 1e9
    poses = np.column_stack([times, _planar(bpos, bmat)])
    dropped: dict[str, int] = {}
    scans = _scans(where, ranges, track, static, pose_frame, dropped, _written_geometry(settings))
    frames = _frames(where, cams, track, static, pose_frame, dropped) if cams else []
    if not scans and not frames:
        why = ("its sonar readings all fall outside the poses' time span "
               f"({times[0]:.3f}-{times[-1]:.3f} s) or are invalid"
               if ranges else "no sensor_msgs/Range topic and no stereo pair")
        if cams and not frames:
            why += "; no stereo pair lies in the poses' time span"
        raise ValueError(f"{where}: no sonar or stereo data to map: {why}")
    settings["bag"] = {
        "path": os.path.abspath(os.fspath(reader.paths[0])),
        "format": kind,
        "sonar_topics": sorted(sonar),
        "pose_source": source,
        "world_frame": world_frame,
        "base_frame": base,
        "stereo": [[c.image_topic, c.info_topic] for c in cams] if cams else None,
        "dropped": dropped,
    }
    try:
        return Recording(scans=scans, frames=frames, poses=poses, settings=settings)
    except ValueError as exc:  # e.g. a camera whose image size changes mid-bag
        raise ValueError(f"{where}: {exc}") from None


def _pose_track(where, odom, odoms, dyn, base_frame) -> tuple[_Track, str, str, str]:
    """Build the pose frame's track: the odometry's child, or ``base_frame`` through ``/tf``."""
    if odom is not None:
        if not odoms:
            raise ValueError(f"{where}: odometry topic {odom} holds no messages")
        frames = {o[1] for o in odoms}
        childs = {o[2] for o in odoms}
        if len(frames) != 1 or len(childs) != 1:
            raise ValueError(f"{where}: {odom} changes frames mid-bag (frame_id "
                             f"{sorted(frames)}, child_frame_id {sorted(childs)})")
        stamps = np.array([o[0] for o in odoms], dtype=np.int64)
        pos = np.array([o[3] for o in odoms], dtype=np.float64)
        quat = _check_quat(np.array([o[4] for o in odoms]), f"{where}: {odom}")
        if not np.all(np.isfinite(pos)):
            raise ValueError(f"{where}: {odom} holds NaN or infinite positions")
        return _Track(stamps, pos, quat), childs.pop(), frames.pop(), odom
    base = base_frame or BAG_BASE_FRAME
    parent_of = {c: p for (p, c) in dyn}
    chain = []
    cur = base
    while cur in parent_of:
        par = parent_of[cur]
        chain.append((par, cur))
        cur = par
        if len(chain) > len(parent_of):
            raise ValueError(f"{where}: /tf has a cycle through frame {cur!r}")
    if not chain:
        raise ValueError(f"{where}: no poses: no nav_msgs/Odometry topic and /tf never moves "
                         f"{base!r} (moving frames: {', '.join(sorted(parent_of)) or 'none'}); "
                         "pass --odom-topic or --base-frame")
    tracks = []
    for edge in chain:
        rows = dyn[edge]
        tracks.append(_Track(np.array([r[0] for r in rows], np.int64),
                             np.array([r[1] for r in rows], np.float64),
                             np.array([r[2] for r in rows], np.float64)))
    lo = max(t.stamps[0] for t in tracks)
    hi = min(t.stamps[-1] for t in tracks)
    stamps = np.unique(np.concatenate([t.stamps for t in tracks]))
    stamps = stamps[(stamps >= lo) & (stamps <= hi)]
    if stamps.size == 0:
        raise ValueError(f"{where}: the /tf transforms from {cur!r} to {base!r} never overlap "
                         "in time")
    # Compose root -> ... -> base at every stamp (chain is listed from the base up).
    pos = np.zeros((stamps.size, 3))
    mat = np.broadcast_to(np.eye(3), (stamps.size, 3, 3)).copy()
    for tr in reversed(tracks):
        _, p, m = tr.at(stamps)
        pos = pos + np.einsum("nij,nj->ni", mat, p)
        mat = mat @ m
    quat = _quat_from_matrix(mat)
    return _Track(stamps, pos, quat), base, cur, "/tf"


def _quat_from_matrix(mat: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(mat).as_quat()


def _written_geometry(settings: dict) -> tuple[float, float, float] | None:
    """Return the full-precision ``(aperture, min_range, max_range)`` a writer left, or None.

    :func:`write_bag` writes it under :data:`BAG_SONAR_GEOMETRY_KEY` (taken
    out of ``settings`` here: it describes the bag's messages, not the run);
    recordings from before the geometry moved to the scans carry it in
    ``mapper.sonar_model``, which stays as it is.
    """
    got = settings.pop(BAG_SONAR_GEOMETRY_KEY, None)
    if got is None:
        mapper = settings.get("mapper")
        got = mapper.get("sonar_model") if isinstance(mapper, dict) else None
    if not isinstance(got, dict):
        return None
    try:
        return tuple(float(got[k]) for k in ("aperture", "min_range", "max_range"))
    except (KeyError, TypeError, ValueError):
        return None


def _scans(where, ranges, track, static, pose_frame, dropped, written=None) -> list[SonarScan]:
    """Group Range readings into scans with world transducer poses (module docstring).

    ``written`` is the writer's full-precision geometry (:func:`_written_geometry`):
    the scans take it where it rounds to the messages' float32 values, so a
    bag maps exactly like the recording it was written from.
    """
    if not ranges:
        return []
    params = {(r[3], r[4], r[5]) for r in ranges}
    if len(params) > 1:
        desc = "; ".join(f"field_of_view {a:.6g}, min_range {b:.6g}, max_range {c:.6g}"
                         for a, b, c in sorted(params))
        raise ValueError(f"{where}: the Range messages disagree on their sonar ({desc}); "
                         "sonarsift maps with one sonar model: pick one kind with --sonar-topics")
    fov, rmin, rmax = params.pop()
    if not 0.0 < fov < math.pi:
        raise ValueError(f"{where}: Range field_of_view {fov} is not in (0, pi) radians")
    if not (math.isfinite(rmin) and math.isfinite(rmax) and 0.0 <= rmin < rmax):
        raise ValueError(f"{where}: Range needs 0 <= min_range < max_range, got {rmin}, {rmax}")
    empty = sorted({r[1] for r in ranges if not r[2]})
    if empty:
        raise ValueError(f"{where}: Range messages on {', '.join(empty)} have no "
                         "header.frame_id, so their mount is unknown")
    keys = sorted({(r[1], r[2]) for r in ranges})
    mounts = np.stack([static.transform(pose_frame, k[1]) for k in keys])
    kidx = {k: i for i, k in enumerate(keys)}
    stamp = np.array([r[0] for r in ranges], np.int64)
    key = np.array([kidx[(r[1], r[2])] for r in ranges], np.int64)
    val = np.array([r[6] for r in ranges], np.float64)
    no_echo = val == np.inf
    valid = no_echo | (np.isfinite(val) & (val >= rmin) & (val <= rmax))
    dropped["sonar_too_close"] = int(np.sum(val == -np.inf))
    dropped["sonar_invalid"] = int(np.sum(~valid)) - dropped["sonar_too_close"]
    inside, pos, mat = track.at(stamp)
    dropped["sonar_outside_poses"] = int(np.sum(valid & ~inside))
    # Pose every reading inside the track, then keep the valid ones.
    world = np.zeros((stamp.size, 3))
    sel = np.flatnonzero(inside)
    m = mounts[key[sel]]
    wp = pos + np.einsum("nij,nj->ni", mat, m[:, :3, 3])
    wm = mat @ m[:, :3, :3]
    world[sel] = _planar(wp, wm)
    keep = np.flatnonzero(valid & inside)
    keep = keep[np.lexsort((key[keep], stamp[keep]))]
    scans: list[SonarScan] = []
    start = 0
    seen: set[int] = set()
    order = keep.tolist()
    bounds = []
    for n, i in enumerate(order):
        k = int(key[i])
        if k in seen:
            bounds.append((start, n))
            start, seen = n, set()
        seen.add(k)
    if order:
        bounds.append((start, len(order)))
    r_out = np.where(no_echo, rmax, val)
    geometry = (fov, rmin, rmax)
    if written is not None and all(np.float32(w) == np.float32(g)
                                   for w, g in zip(written, geometry, strict=True)):
        geometry = written
    for a, b in bounds:
        idx = np.asarray(order[a:b])
        scans.append(SonarScan(ranges=r_out[idx], poses=world[idx], aperture=geometry[0],
                               min_range=geometry[1], max_range=geometry[2],
                               no_echo=no_echo[idx] | (r_out[idx] >= rmax),
                               time=stamp[idx[-1]] / 1e9))
    return scans


def _info_at(cam: _Camera, stamp: int, where: str):
    if not cam.infos:
        raise ValueError(f"{where}: camera_info topic {cam.info_topic} holds no messages")
    st = [i[0] for i in cam.infos]
    k = max(0, int(np.searchsorted(st, stamp, side="right")) - 1)
    return cam.infos[k]


def _frames(where, cams, track, static, pose_frame, dropped) -> list[StereoFrame]:
    left, right = cams
    rights = {st: (fid, img) for st, fid, img in right.images}
    pairs = [(st, fid, img, rights[st]) for st, fid, img in left.images if st in rights]
    dropped["stereo_unpaired"] = len(left.images) + len(right.images) - 2 * len(pairs)
    if not pairs:
        return []
    stamps = np.array([p[0] for p in pairs], np.int64)
    inside, pos, mat = track.at(stamps)
    dropped["stereo_outside_poses"] = int(np.sum(~inside))
    frames = []
    mounts: dict[str, np.ndarray] = {}
    for j, n in enumerate(np.flatnonzero(inside)):
        st, lfid, limg, (_, rimg) = pairs[n]
        if limg.shape != rimg.shape:
            raise ValueError(f"{where}: left and right images at {st / 1e9:.9f} s differ in "
                             f"size ({limg.shape} vs {rimg.shape})")
        pl, lw, lh = _info_at(left, st, where)[1:]
        pr = _info_at(right, st, where)[1]
        for p, topic in ((pl, left.info_topic), (pr, right.info_topic)):
            if p.size != 12 or not np.all(np.isfinite(p)) or not p[0] > 0 or not p[5] > 0:
                raise ValueError(f"{where}: {topic} has no valid projection matrix P "
                                 "(rectified images are needed)")
        if (lw, lh) != (limg.shape[1], limg.shape[0]):
            raise ValueError(f"{where}: {left.info_topic} is for {lw}x{lh} images but "
                             f"{left.image_topic} holds {limg.shape[1]}x{limg.shape[0]}")
        intr = (pl[0], pl[5], pl[2], pl[6])
        if not np.allclose(intr, (pr[0], pr[5], pr[2], pr[6]), rtol=1e-6, atol=1e-6):
            raise ValueError(f"{where}: left and right projection matrices differ in fx, fy, "
                             "cx, cy: the images are not a rectified pair")
        baseline = -pr[3] / pr[0]
        if not baseline > 0:
            raise ValueError(f"{where}: {right.info_topic} P[0,3] = {pr[3]:g} gives baseline "
                             f"{baseline + 0.0:g} m; the right camera needs P[0,3] = -fx*B < 0")
        if lfid not in mounts:
            mounts[lfid] = static.transform(pose_frame, lfid)
        T = np.eye(4)
        T[:3, :3] = mat[j] @ mounts[lfid][:3, :3]
        T[:3, 3] = pos[j] + mat[j] @ mounts[lfid][:3, 3]
        # right_pose: the right camera is +B along the left camera's x axis.
        Tr = T.copy()
        Tr[:3, 3] = T[:3, 3] + baseline * T[:3, 0]
        frames.append(StereoFrame(left=limg, right=rimg, intrinsics=intr, baseline=baseline,
                                  left_pose=T, right_pose=Tr, time=st / 1e9))
    return frames


# --------------------------------------------------------------------------- #
# Writing
# --------------------------------------------------------------------------- #


def _ns(t: float) -> int:
    return round(float(t) * 1e9)


def _check_rigid(T: np.ndarray, what: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"write_bag: {what} must be finite (n, 4, 4) transforms, got "
                         f"shape {T.shape}")
    R = T[:, :3, :3]
    if not np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-9) or not np.allclose(
            np.linalg.det(R), 1.0, atol=1e-9):
        raise ValueError(f"write_bag: {what} must be rigid transforms (rotation parts "
                         "orthonormal with determinant 1)")
    return T


def _fsync_tree(folder: Path) -> None:
    for root, _, files in os.walk(folder):
        for name in files:
            fd = os.open(os.path.join(root, name), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def write_bag(
    path: str | os.PathLike,
    rec: Recording,
    *,
    sonar_mounts: np.ndarray,
    camera_mounts: np.ndarray | None = None,
    base_track: tuple[np.ndarray, np.ndarray] | None = None,
    storage: str = "mcap",
    tolerance: float = 1e-6,
) -> Path:
    """Write a recording as a ROS 2 bag folder that :func:`read_bag` maps back.

    Topics (docs/formats.md, "ROS bags"): ``/sonar/sonar_NN`` (``sensor_msgs/Range``,
    frame ``sonar_NN``; ``+inf`` for no echo, ``-inf`` below ``min_range``),
    ``/stereo/{left,right}/image_rect`` (``rgb8`` or ``mono8``) and
    ``.../camera_info`` (``P[0,3] = -fx·B`` on the right), ``/odom``
    (``nav_msgs/Odometry`` ``odom`` -> ``base_link``) and the same transform on
    ``/tf``, ``/tf_static`` (every mount, and ``map`` -> ``odom`` as identity),
    ``/ground_truth/pose`` (``geometry_msgs/PoseStamped`` in ``map``, the
    recording's poses) and ``/sonarsift/settings`` (the settings as JSON, plus
    the scans' sonar geometry in full precision under
    :data:`BAG_SONAR_GEOMETRY_KEY`, which ``Range``'s float32 fields round).
    Stamps are the recording's times in nanoseconds. Landmarks are not
    written: ROS has no message for them, and the images they came from are.

    Parameters
    ----------
    path : path-like
        The bag folder to create; it must not exist (ROS 2 bags are never
        overwritten), its parent must. The bag is written into a temporary
        folder beside it and renamed into place at the end, so a failure
        leaves no half bag.
    rec : Recording
        Every scan must hold one reading per mount, in mount order.
    sonar_mounts : (n, 4, 4)
        Pose of each transducer (x its acoustic axis) in ``base_link``.
    camera_mounts : (2, 4, 4), optional
        Pose of the left and right optical frames (x right, y down, z
        forward) in ``base_link``; needed when ``rec`` has frames.
    base_track : (times (T,), world_from_base (T, 4, 4)), optional
        The robot's full pose for ``/odom`` and ``/tf``; default the planar
        ``rec.poses``.
    storage : {"mcap", "sqlite3"}
        rosbag2 storage plugin.
    tolerance : float
        Largest allowed gap, metres and radians, between each recorded
        transducer and camera pose and the one the bag implies (base pose
        at the stamp composed with the mount); larger means the mounts or
        the track do not describe the recording, and nothing is written.

    Returns
    -------
    Path
        ``path``.
    """
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
    from rosbags.interfaces import QosTime as QT
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    if not isinstance(rec, Recording):
        raise ValueError(f"write_bag: rec must be a Recording, got {type(rec).__name__}")
    plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise ValueError(f"write_bag: storage must be one of {sorted(plugins)}, got {storage!r}")
    target = Path(path)
    if not target.name:
        raise ValueError(f"write_bag: {target} has no folder name")
    if os.path.lexists(target):
        raise ValueError(f"cannot write bag {target}: it exists (ROS 2 bags are folders and "
                         "are never overwritten); remove it or choose another name")
    if not target.parent.is_dir():
        raise ValueError(f"cannot write bag {target}: folder {target.parent} does not exist")
    mounts = _check_rigid(sonar_mounts, "sonar_mounts")
    if rec.frames:
        if camera_mounts is None:
            raise ValueError("write_bag: the recording has stereo frames; pass camera_mounts")
        cmounts = _check_rigid(camera_mounts, "camera_mounts")
        if cmounts.shape[0] != 2:
            raise ValueError("write_bag: camera_mounts must hold the left and right camera")
    if base_track is None:
        p = rec.poses
        times = p[:, 0]
        Tb = np.zeros((len(p), 4, 4))
        c, s = np.cos(p[:, 3]), np.sin(p[:, 3])
        Tb[:, 0, 0], Tb[:, 0, 1], Tb[:, 1, 0], Tb[:, 1, 1] = c, -s, s, c
        Tb[:, 2, 2] = Tb[:, 3, 3] = 1.0
        Tb[:, 0, 3], Tb[:, 1, 3] = p[:, 1], p[:, 2]
    else:
        times = np.asarray(base_track[0], dtype=np.float64).reshape(-1)
        Tb = _check_rigid(base_track[1], "base_track poses")
        if Tb.shape[0] != times.shape[0]:
            raise ValueError("write_bag: base_track times and poses differ in length")
    if times.size == 0:
        raise ValueError("write_bag: no base poses to write (rec.poses is empty)")
    stamps = np.array([_ns(t) for t in times], np.int64)
    if np.any(np.diff(stamps) < 0):
        raise ValueError("write_bag: base_track times go backwards")
    track = _Track(stamps, Tb[:, :3, 3].copy(), _quat_from_matrix(Tb[:, :3, :3]))
    n = mounts.shape[0]
    for i, scan in enumerate(rec.scans):
        if len(scan) != n:
            raise ValueError(f"write_bag: scans[{i}] has {len(scan)} readings, the ring "
                             f"{n} mounts")
    _check_implied(rec, track, mounts, cmounts if rec.frames else None, tolerance)

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Vec, Quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Point, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Pose"]

    def header(st: int, frame: str):
        return Header(stamp=Time(sec=st // 1_000_000_000, nanosec=st % 1_000_000_000),
                      frame_id=frame)

    def quat(M: np.ndarray):
        x, y, z, w = _quat_from_matrix(M[None, :3, :3])[0]
        return Quat(x=float(x), y=float(y), z=float(z), w=float(w))

    def tstamped(st: int, parent: str, child: str, M: np.ndarray):
        t = M[:3, 3]
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(st, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=Vec(x=float(t[0]), y=float(t[1]), z=float(t[2])), rotation=quat(M)))

    latched = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                  QosDurability.TRANSIENT_LOCAL, QT(0, 0), QT(0, 0), QosLiveliness.AUTOMATIC,
                  QT(0, 0), False)
    t0 = int(min([stamps[0]] + [_ns(s.time) for s in rec.scans[:1]]
                 + [_ns(f.time) for f in rec.frames[:1]]))
    events: list[tuple[int, int, str, Any, str]] = []  # (stamp, order, topic, msg, type)

    static = [tstamped(t0, BAG_WORLD_FRAME, BAG_ODOM_FRAME, np.eye(4))]
    static += [tstamped(t0, BAG_BASE_FRAME, sonar_frame(i), M) for i, M in enumerate(mounts)]
    if rec.frames:
        static += [tstamped(t0, BAG_BASE_FRAME, f, M)
                   for f, M in zip(_CAMERA_FRAMES, cmounts, strict=True)]
    events.append((t0, 0, "/tf_static", T["tf2_msgs/msg/TFMessage"](transforms=static),
                   "tf2_msgs/msg/TFMessage"))
    settings = dict(rec.settings)
    geometries = {(s.aperture, s.min_range, s.max_range) for s in rec.scans}
    if len(geometries) == 1:
        settings[BAG_SONAR_GEOMETRY_KEY] = dict(zip(("aperture", "min_range", "max_range"),
                                                    geometries.pop(), strict=True))
    events.append((t0, 0, BAG_SETTINGS_TOPIC,
                   T[_STRING](data=json.dumps(settings, sort_keys=True)), _STRING))
    cov = np.zeros(36)
    zero_twist = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](linear=Vec(x=0.0, y=0.0, z=0.0),
                                           angular=Vec(x=0.0, y=0.0, z=0.0)), covariance=cov)
    for st, M in zip(stamps.tolist(), Tb, strict=True):
        pose = Pose(position=Point(x=float(M[0, 3]), y=float(M[1, 3]), z=float(M[2, 3])),
                    orientation=quat(M))
        events.append((st, 1, BAG_ODOM_TOPIC, T[_ODOM](
            header=header(st, BAG_ODOM_FRAME), child_frame_id=BAG_BASE_FRAME,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
            twist=zero_twist), _ODOM))
        events.append((st, 1, "/tf", T["tf2_msgs/msg/TFMessage"](
            transforms=[tstamped(st, BAG_ODOM_FRAME, BAG_BASE_FRAME, M)]),
            "tf2_msgs/msg/TFMessage"))
    for row in rec.poses:
        st = _ns(row[0])
        M = np.eye(4)
        M[:3, :3] = _rot_from_rotvec(np.array([[0.0, 0.0, row[3]]])).as_matrix()[0]
        M[0, 3], M[1, 3] = row[1], row[2]
        events.append((st, 1, BAG_GROUND_TRUTH_TOPIC, T[_POSE](
            header=header(st, BAG_WORLD_FRAME),
            pose=Pose(position=Point(x=float(row[1]), y=float(row[2]), z=0.0),
                      orientation=quat(M))), _POSE))
    Range = T[_RANGE]
    for scan in rec.scans:
        st = _ns(scan.time)
        for i in range(n):
            r = float(scan.ranges[i])
            if scan.no_echo[i] or r > scan.max_range:
                r = math.inf
            elif r < scan.min_range:
                r = -math.inf
            events.append((st, 2, f"{_SONAR_NS}/{sonar_frame(i)}", Range(
                header=header(st, sonar_frame(i)), radiation_type=Range.ULTRASOUND,
                field_of_view=scan.aperture, min_range=scan.min_range,
                max_range=scan.max_range, range=r, variance=0.0), _RANGE))
    for f in rec.frames:
        st = _ns(f.time)
        fx, fy, cx, cy = f.intrinsics
        for side, (ns, frame, img) in enumerate(zip(
                BAG_STEREO_NAMESPACES, _CAMERA_FRAMES, (f.left, f.right), strict=True)):
            img = np.ascontiguousarray(img, dtype=np.uint8)
            h, w = img.shape[:2]
            ch = 1 if img.ndim == 2 else img.shape[2]
            events.append((st, 3, f"{ns}/image_rect", T[_IMAGE](
                header=header(st, frame), height=h, width=w,
                encoding="mono8" if ch == 1 else "rgb8", is_bigendian=0, step=w * ch,
                data=img.reshape(-1)), _IMAGE))
            tx = 0.0 if side == 0 else -fx * f.baseline
            events.append((st, 3, f"{ns}/camera_info", T[_INFO](
                header=header(st, frame), height=h, width=w, distortion_model="plumb_bob",
                d=np.zeros(5), k=np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], float),
                r=np.eye(3).reshape(-1),
                p=np.array([fx, 0, cx, tx, 0, fy, cy, 0, 0, 0, 1, 0], float),
                binning_x=0, binning_y=0,
                roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0,
                                                          width=0, do_rectify=False)), _INFO))
    events.sort(key=lambda e: (e[0], e[1]))

    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"))
    try:
        inner = tmp / target.name
        with Writer(inner, version=9, storage_plugin=plugins[storage]) as w:
            conns: dict[str, Any] = {}
            for _, _, topic, _, mtype in events:
                if topic not in conns:
                    qos = [latched] if topic == "/tf_static" else []
                    conns[topic] = w.add_connection(topic, mtype, typestore=ts,
                                                    offered_qos_profiles=qos)
            for st, _, topic, msg, mtype in events:
                w.write(conns[topic], st, ts.serialize_cdr(msg, mtype))
        _fsync_tree(inner)
        try:
            os.rename(inner, target)
        except OSError as exc:
            raise ValueError(f"cannot write bag {target}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def _check_implied(rec: Recording, track: _Track, mounts, cmounts, tol: float) -> None:
    """Refuse mounts and a base track that do not reproduce the recorded sensor poses."""
    for i, scan in enumerate(rec.scans):
        inside, pos, mat = track.at(np.array([_ns(scan.time)]))
        if not inside[0]:
            raise ValueError(f"write_bag: scans[{i}] at {scan.time} s lies outside the base "
                             "poses' time span")
        wp = pos[0] + np.einsum("ij,nj->ni", mat[0], mounts[:, :3, 3])
        wm = mat[0] @ mounts[:, :3, :3]
        got = _planar(wp, wm)
        gap = np.abs(got - scan.poses)
        gap[:, 2] = np.abs(np.angle(np.exp(1j * (got[:, 2] - scan.poses[:, 2]))))
        if gap.max() > tol:
            raise ValueError(f"write_bag: base pose and sonar mounts put scans[{i}]'s "
                             f"transducers {gap.max():.3g} m/rad from the recorded poses "
                             f"(tolerance {tol}): the mounts or the track are wrong")
    for i, f in enumerate(rec.frames):
        inside, pos, mat = track.at(np.array([_ns(f.time)]))
        if not inside[0]:
            raise ValueError(f"write_bag: frames[{i}] at {f.time} s lies outside the base "
                             "poses' time span")
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = mat[0], pos[0]
        for side, mount, want in (("left", cmounts[0], f.left_pose),
                                  ("right", cmounts[1], f.right_pose)):
            gap = np.abs(M @ mount - want).max()
            if gap > tol:
                raise ValueError(f"write_bag: base pose and camera mount put frames[{i}]'s "
                                 f"{side} camera {gap:.3g} from the recorded pose "
                                 f"(tolerance {tol})")
