"""Recorded drives: timestamped sonar scans, stereo landmarks and images, robot poses.

A :class:`Recording` holds a drive; :func:`save_recording` writes it as a
versioned ``.npz`` of flat arrays (:mod:`fusion.npzfile`: written
atomically, never pickled), simple enough that a user can write a real
robot's logs into it with numpy alone (layout in ``docs/formats.md``);
:func:`load_recording` reads one back, checking every array's dtype and
shape, and the lengths that must agree, from the headers before any data is
read; :func:`replay` feeds it through a fresh :class:`fusion.Mapper`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .npzfile import (
    HEADER_KEYS,
    REAL,
    UINT8,
    NpzReader,
    check_dims,
    check_header,
    check_names,
    header_arrays,
    json_bytes,
    load_npz,
    settings_from,
    write_npz_atomic,
)
from .types import GridSpec, Landmarks, SonarScan, StereoFrame

__all__ = [
    "RECORDING_FORMAT",
    "RECORDING_VERSION",
    "Recording",
    "load_recording",
    "replay",
    "save_recording",
]

# The header's format name and version (docs/formats.md).
RECORDING_FORMAT = "sonarsift-recording"
RECORDING_VERSION = 1


def _check_times(times: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(times)):
        raise ValueError(f"recording: {what} timestamps contain NaN or infinite values")
    if times.size > 1:
        bad = np.flatnonzero(np.diff(times) < 0)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"recording: {what} timestamps are not monotonic: "
                f"t[{i}]={times[i]} > t[{i + 1}]={times[i + 1]}"
            )


@dataclass(frozen=True, eq=False)
class Recording:
    """A recorded drive: timestamped sensor data and the robot's trajectory.

    Parameters
    ----------
    scans : list of SonarScan
        Sonar ring readings, timestamps non-decreasing.
    landmarks : list of Landmarks
        Triangulated stereo landmarks per frame, timestamps non-decreasing.
    frames : list of StereoFrame
        The stereo images themselves (may be empty); all of one size, uint8.
    poses : (T, 4) float64
        Robot trajectory rows ``[t, x, y, θ]`` (s, m, m, rad, world frame),
        t non-decreasing.
    settings : dict
        JSON-serialisable settings of the run (world, sensors, scene, seed...).

    Raises
    ------
    ValueError
        Wrong types, NaN poses, non-monotonic timestamps, images of
        different sizes or not uint8, settings that are not JSON.
    """

    scans: list[SonarScan] = field(default_factory=list)
    landmarks: list[Landmarks] = field(default_factory=list)
    frames: list[StereoFrame] = field(default_factory=list)
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    settings: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "scans", list(self.scans))
        object.__setattr__(self, "landmarks", list(self.landmarks))
        object.__setattr__(self, "frames", list(self.frames))
        object.__setattr__(self, "settings", dict(self.settings))
        poses = np.asarray(self.poses, dtype=np.float64)
        if poses.size == 0:
            poses = poses.reshape(0, 4)
        object.__setattr__(self, "poses", poses)
        self.validate()

    def validate(self) -> None:
        """Check the recording; raise ``ValueError`` naming the first problem."""
        for name, items, kind in (
            ("scans", self.scans, SonarScan),
            ("landmarks", self.landmarks, Landmarks),
            ("frames", self.frames, StereoFrame),
        ):
            for i, item in enumerate(items):
                if not isinstance(item, kind):
                    raise ValueError(
                        f"recording: {name}[{i}] is a {type(item).__name__}, not {kind.__name__}"
                    )
        poses = np.asarray(self.poses)
        if poses.ndim != 2 or poses.shape[1] != 4:
            raise ValueError(f"recording: poses must have shape (T, 4) [t, x, y, theta], "
                             f"got {poses.shape}")
        if not np.all(np.isfinite(poses)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(poses), axis=1))[0])
            raise ValueError(f"recording: poses contain NaN or infinite values (row {bad})")
        _check_times(poses[:, 0], "pose")
        _check_times(np.array([s.time for s in self.scans], float), "scan")
        _check_times(np.array([lm.time for lm in self.landmarks], float), "landmark")
        _check_times(np.array([f.time for f in self.frames], float), "frame")
        for i, s in enumerate(self.scans):
            if not (np.all(np.isfinite(s.ranges)) and math.isfinite(s.aperture)
                    and math.isfinite(s.max_range)):
                raise ValueError(f"recording: scans[{i}] has NaN or infinite values")
            if np.any(s.ranges < 0):
                raise ValueError(f"recording: scans[{i}] has negative ranges")
        if self.frames:
            shape = np.shape(self.frames[0].left)
            for i, f in enumerate(self.frames):
                for side in ("left", "right"):
                    img = np.asarray(getattr(f, side))
                    if img.dtype != np.uint8:
                        raise ValueError(f"recording: frames[{i}].{side} is {img.dtype}, not uint8")
                    if img.shape != shape:
                        raise ValueError(
                            f"recording: frames[{i}].{side} is {img.shape}; every image must "
                            f"be {shape} like frames[0]"
                        )
        json_bytes(self.settings, "recording: settings")


def _offsets(counts: list[int]) -> np.ndarray:
    out = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=out[1:])
    return out


def save_recording(path: str | os.PathLike, rec: Recording, *, compress: bool = True) -> Path:
    """Save a :class:`Recording` as a versioned ``.npz`` of flat arrays (layout in docs/formats.md).

    Parameters
    ----------
    path : path-like
        Target file (written exactly there); its folder must exist.
    rec : Recording
        Validated again before anything is written.
    compress : bool, default True
        Deflate the arrays (lossless; images shrink several times).

    Returns
    -------
    Path
        ``path``, which appears only complete (temporary file + rename).
    """
    if not isinstance(rec, Recording):
        raise ValueError(f"save_recording: rec must be a Recording, got {type(rec).__name__}")
    rec.validate()
    scans, lms, frames = rec.scans, rec.landmarks, rec.frames
    arrays: dict[str, np.ndarray] = {
        **header_arrays(RECORDING_FORMAT, RECORDING_VERSION, rec.settings,
                        "save_recording: settings"),
        "poses": np.asarray(rec.poses, dtype=np.float64).reshape(-1, 4),
        "scan_time": np.array([s.time for s in scans], dtype=np.float64),
        "scan_aperture": np.array([s.aperture for s in scans], dtype=np.float64),
        "scan_min_range": np.array([s.min_range for s in scans], dtype=np.float64),
        "scan_max_range": np.array([s.max_range for s in scans], dtype=np.float64),
        "scan_offsets": _offsets([len(s) for s in scans]),
        "scan_ranges": np.concatenate([s.ranges for s in scans] or [np.zeros(0)]),
        "scan_poses": np.concatenate([s.poses for s in scans] or [np.zeros((0, 3))]),
        "scan_no_echo": np.concatenate([s.no_echo for s in scans] or [np.zeros(0, bool)]),
        "landmark_time": np.array([lm.time for lm in lms], dtype=np.float64),
        "landmark_camera": np.array([lm.camera for lm in lms], dtype=np.float64).reshape(-1, 3),
        "landmark_offsets": _offsets([len(lm) for lm in lms]),
        "landmark_points": np.concatenate([lm.points for lm in lms] or [np.zeros((0, 3))]),
        "landmark_cov": np.concatenate([lm.cov for lm in lms] or [np.zeros((0, 3, 3))]),
        "frame_time": np.array([f.time for f in frames], dtype=np.float64),
        "frame_intrinsics": np.array([f.intrinsics for f in frames], float).reshape(-1, 4),
        "frame_baseline": np.array([f.baseline for f in frames], dtype=np.float64),
        "frame_left_pose": np.array([f.left_pose for f in frames], float).reshape(-1, 4, 4),
        "frame_right_pose": np.array([f.right_pose for f in frames], float).reshape(-1, 4, 4),
        "frame_left": (np.stack([f.left for f in frames]) if frames
                       else np.zeros((0, 0, 0, 3), np.uint8)),
        "frame_right": (np.stack([f.right for f in frames]) if frames
                        else np.zeros((0, 0, 0, 3), np.uint8)),
    }
    path = Path(path)
    write_npz_atomic(path, arrays, compress=compress)
    return path


_SCAN_KEYS = ("scan_time", "scan_aperture", "scan_min_range", "scan_max_range", "scan_offsets",
              "scan_ranges", "scan_poses", "scan_no_echo")
_LANDMARK_KEYS = ("landmark_time", "landmark_camera", "landmark_offsets", "landmark_points",
                  "landmark_cov")
_FRAME_KEYS = ("frame_time", "frame_intrinsics", "frame_baseline", "frame_left_pose",
               "frame_right_pose", "frame_left", "frame_right")
_IMAGE_SHAPES = (("F", "H", "W"), ("F", "H", "W", 3))
# Every array of a recording but the header: (dtype kinds, shape patterns);
# named dimensions must agree across arrays ("S+1" is one more than S).
_RECORDING_SCHEMA: dict[str, tuple[str, tuple[tuple, ...]]] = {
    "poses": (REAL, (("T", 4),)),
    "scan_time": (REAL, (("S",),)),
    "scan_aperture": (REAL, (("S",),)),
    "scan_min_range": (REAL, (("S",),)),
    "scan_max_range": (REAL, (("S",),)),
    "scan_offsets": ("iu", (("S+1",),)),
    "scan_ranges": (REAL, (("N",),)),
    "scan_poses": (REAL, (("N", 3),)),
    "scan_no_echo": ("biu", (("N",),)),
    "landmark_time": (REAL, (("L",),)),
    "landmark_camera": (REAL, (("L", 3),)),
    "landmark_offsets": ("iu", (("L+1",),)),
    "landmark_points": (REAL, (("M", 3),)),
    "landmark_cov": (REAL, (("M", 3, 3),)),
    "frame_time": (REAL, (("F",),)),
    "frame_intrinsics": (REAL, (("F", 4),)),
    "frame_baseline": (REAL, (("F",),)),
    "frame_left_pose": (REAL, (("F", 4, 4),)),
    "frame_right_pose": (REAL, (("F", 4, 4),)),
    "frame_left": (UINT8, _IMAGE_SHAPES),
    "frame_right": (UINT8, _IMAGE_SHAPES),
}
_RECORDING_HEADER = HEADER_KEYS


def _group(npz: NpzReader, keys: tuple[str, ...]) -> bool:
    """Whether a group of arrays is present; a partial group is an error."""
    present = [k for k in keys if k in npz.members]
    if present and len(present) != len(keys):
        missing = [k for k in keys if k not in npz.members]
        raise ValueError(f"has {present[0]!r} but lacks {', '.join(missing)}")
    return bool(present)


def _floats(npz: NpzReader, key: str) -> np.ndarray:
    return npz.read(key).astype(np.float64)


def _split(npz: NpzReader, key: str, total: int) -> np.ndarray:
    offsets = npz.read(key)
    if offsets.min() < 0 or offsets.max() > total:  # before an unsigned array is cast
        raise ValueError(f"{key!r} must lie in [0, {total}] (the flat arrays' length), got "
                         f"{offsets.min()}..{offsets.max()}: mismatched lengths")
    offsets = offsets.astype(np.int64)
    if offsets[0] != 0 or offsets[-1] != total or np.any(np.diff(offsets) < 0):
        raise ValueError(
            f"{key!r} must rise from 0 to {total} (the flat arrays' length), "
            f"got {offsets[0]}..{offsets[-1]}: mismatched lengths"
        )
    return offsets


def _events(kind: str, count: int, make) -> list:
    """``[make(i) for i in range(count)]``, a ValueError naming the event that failed."""
    out = []
    for i in range(count):
        try:
            out.append(make(i))
        except ValueError as exc:
            raise ValueError(f"{kind} {i}: {exc}") from exc
    return out


def _load_recording(npz: NpzReader) -> Recording:
    check_header(npz, RECORDING_FORMAT, RECORDING_VERSION)
    check_names(npz, RECORDING_FORMAT,
                lambda k: k in _RECORDING_HEADER or k in _RECORDING_SCHEMA, ("poses",))
    groups = [_group(npz, keys) for keys in (_SCAN_KEYS, _LANDMARK_KEYS, _FRAME_KEYS)]
    dims = check_dims(npz, _RECORDING_SCHEMA)  # every dtype and length, before any data
    if groups[2] and npz.members["frame_left"].shape != npz.members["frame_right"].shape:
        raise ValueError(f"frame_left {npz.members['frame_left'].shape} != frame_right "
                         f"{npz.members['frame_right'].shape}")
    settings = settings_from(npz) if "settings_json" in npz.members else {}
    poses = _floats(npz, "poses")

    scans: list[SonarScan] = []
    if groups[0]:
        t, aperture, rmin, rmax, ranges, tpose = (_floats(npz, k) for k in (
            "scan_time", "scan_aperture", "scan_min_range", "scan_max_range", "scan_ranges",
            "scan_poses"))
        no_echo = npz.read("scan_no_echo")
        if no_echo.dtype != bool:
            if np.any((no_echo != 0) & (no_echo != 1)):
                raise ValueError("'scan_no_echo' must be bool (or integers 0/1)")
            no_echo = no_echo.astype(bool)
        off = _split(npz, "scan_offsets", dims["N"])
        _check_times(t, "scan")
        scans = _events("scan", dims["S"], lambda i: SonarScan(
            ranges=ranges[off[i]:off[i + 1]], poses=tpose[off[i]:off[i + 1]],
            aperture=aperture[i], min_range=rmin[i], max_range=rmax[i],
            no_echo=no_echo[off[i]:off[i + 1]], time=t[i]))

    landmarks: list[Landmarks] = []
    if groups[1]:
        t, cam, pts, cov = (_floats(npz, k) for k in (
            "landmark_time", "landmark_camera", "landmark_points", "landmark_cov"))
        off = _split(npz, "landmark_offsets", dims["M"])
        _check_times(t, "landmark")
        landmarks = _events("landmark set", dims["L"], lambda i: Landmarks(
            points=pts[off[i]:off[i + 1]], cov=cov[off[i]:off[i + 1]], camera=cam[i],
            time=t[i]))

    frames: list[StereoFrame] = []
    if groups[2]:
        t, intr, base, lpose, rpose = (_floats(npz, k) for k in (
            "frame_time", "frame_intrinsics", "frame_baseline", "frame_left_pose",
            "frame_right_pose"))
        left, right = npz.read("frame_left"), npz.read("frame_right")
        _check_times(t, "frame")
        frames = _events("frame", dims["F"], lambda i: StereoFrame(
            left=left[i], right=right[i], intrinsics=tuple(intr[i]), baseline=base[i],
            left_pose=lpose[i], right_pose=rpose[i], time=t[i]))
    return Recording(scans=scans, landmarks=landmarks, frames=frames, poses=poses,
                     settings=settings)


def load_recording(path: str | os.PathLike) -> Recording:
    """Load a recording written by :func:`save_recording` (or by hand, see docs/formats.md).

    Every array's dtype and shape, and the lengths that must agree, are
    checked from the headers before any data is read.

    Raises
    ------
    ValueError
        Naming the file: missing, not a regular file, truncated or corrupt,
        pickled objects, wrong format or version, missing, unknown or partial
        groups of arrays, wrong dtypes or shapes, mismatched lengths,
        non-monotonic or non-finite timestamps, NaN or infinite values,
        values out of range (aperture, ranges, baseline), settings that are
        not a JSON object.
    """
    return load_npz(path, "recording", _load_recording)


def replay(rec: Recording, spec: GridSpec, *, stereo_from_frames: bool = False,
           footprint=None, **mapper_kwargs: Any):
    """Rebuild the maps of a recording: feed its events to a fresh :class:`fusion.Mapper`.

    Events are applied in timestamp order; at equal timestamps a scan goes
    before landmarks, and landmarks before the robot's footprint at that
    pose (each stream keeps its recorded order: a stable sort), which is what
    the live loop does (``add_scan``, ``add_landmarks``, then
    ``add_footprint`` in each step), so replay reproduces live maps bit for
    bit. No MuJoCo is needed.

    Parameters
    ----------
    rec : Recording
        The recorded drive.
    spec : GridSpec
        Grid to map on.
    stereo_from_frames : bool, default False
        Ignore the recorded landmarks and detect them again from the
        recorded stereo frames (``Mapper.add_stereo``), e.g. to try another
        ``StereoConfig`` on the same drive.
    footprint : (N, 2) array_like, optional
        The chassis outline in the base frame: every recorded pose marks the
        cells it covers free (``Mapper.add_footprint``), as a survey does.
    **mapper_kwargs
        Passed to ``Mapper(spec, **mapper_kwargs)`` (``sonar_model``,
        ``stereo_config``, ``t_o``).

    Returns
    -------
    fusion.Mapper
        The mapper after every event.
    """
    from .mapper import Mapper  # imported here, not at load time

    if not isinstance(rec, Recording):
        raise ValueError(f"replay: rec must be a Recording, got {type(rec).__name__}")
    rec.validate()
    if stereo_from_frames and not rec.frames:
        raise ValueError("replay: stereo_from_frames=True but the recording has no frames")
    # (time, kind, index): kind 0 = scan sorts before kind 1 = stereo at equal
    # time; Python's sort is stable, so equal (time, kind) keep recorded order.
    events = [(s.time, 0, i) for i, s in enumerate(rec.scans)]
    stereo = rec.frames if stereo_from_frames else rec.landmarks
    events += [(e.time, 1, i) for i, e in enumerate(stereo)]
    poses = np.asarray(rec.poses, dtype=np.float64).reshape(-1, 4)
    if footprint is not None:
        events += [(float(t), 2, i) for i, t in enumerate(poses[:, 0])]
    events.sort(key=lambda ev: (ev[0], ev[1]))
    mapper = Mapper(spec, **mapper_kwargs)
    for _, kind, i in events:
        if kind == 2:
            mapper.add_footprint(poses[i, 1:4], footprint)
        elif kind == 0:
            mapper.add_scan(rec.scans[i])
        elif stereo_from_frames:
            mapper.add_stereo(rec.frames[i])
        else:
            mapper.add_landmarks(rec.landmarks[i])
    return mapper
