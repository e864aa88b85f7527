"""Maps and measurements in and out: nav2 map files, saved maps and recorded runs.

Three formats, each documented in ``docs/formats.md``:

- **nav2 map_server maps** (:func:`export_nav2`, :func:`import_nav2`): a PGM
  image and its YAML, read by ROS 2 navigation's ``map_server``.
- **Saved maps** (:func:`save_maps`, :func:`load_maps`): every layer of a
  mapping run with its :class:`~fusion.types.GridSpec` and the settings that
  made it, in a versioned ``.npz``.
- **Recordings** (:class:`Recording`, :func:`save_recording`,
  :func:`load_recording`, :func:`replay`): a drive's timestamped sonar scans,
  stereo landmarks, optional stereo images and robot poses, in a versioned
  ``.npz`` made of flat arrays, so a user can write a real robot's logs into
  it with numpy alone and replay them through :class:`fusion.Mapper`.

Nothing here writes a file in place: every file goes to a temporary file in
the destination folder first and is then ``os.replace``'d over the target
(atomic on POSIX and Windows), so a crash or an error leaves either the old
file or the new one, never half of one. Nothing here unpickles: ``.npz``
files are opened with ``allow_pickle=False`` and object arrays are refused.

Every reader checks its file against the documented layout and raises
``ValueError`` naming the file for anything else, and none reads unbounded:
an ``.npz`` member's dtype and shape come from its ``.npy`` header and are
checked against the member's size (and the layout) before any data is read;
a nav2 image's size comes from its header and is checked against the
:class:`~fusion.types.GridSpec` size limit before its pixels are read.
"""

from __future__ import annotations

import json
import math
import os
import re
import reprlib
import stat
import struct
import warnings
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import yaml

from .atomic import atomic_file, atomic_write_many
from .types import GridSpec, Landmarks, SonarScan, StereoFrame

__all__ = [
    "MAPS_FORMAT",
    "MAPS_VERSION",
    "RECORDING_FORMAT",
    "RECORDING_VERSION",
    "Recording",
    "SavedMaps",
    "export_nav2",
    "import_nav2",
    "load_maps",
    "load_recording",
    "replay",
    "save_maps",
    "save_recording",
]

# --------------------------------------------------------------------------- #
# Atomic npz writes (fusion.atomic)
# --------------------------------------------------------------------------- #

def _write_npz_atomic(path: Path, arrays: Mapping[str, np.ndarray], *, compress: bool) -> None:
    for name, arr in arrays.items():
        if arr.dtype.hasobject:
            raise ValueError(f"array {name!r} has dtype object: not saveable without pickle")
    with atomic_file(path) as fh:
        # A file object (not a name) so numpy does not append ".npz" to the
        # temporary file's name.
        (np.savez_compressed if compress else np.savez)(fh, **arrays)


# --------------------------------------------------------------------------- #
# npz helpers shared by saved maps and recordings
# --------------------------------------------------------------------------- #


def _json_bytes(settings: Any, what: str) -> np.ndarray:
    if not isinstance(settings, Mapping):
        raise ValueError(f"{what} must be a dict, got {type(settings).__name__}")
    try:
        text = json.dumps(dict(settings), sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be JSON-serialisable: {exc}") from exc
    return np.frombuffer(text.encode("utf-8"), dtype=np.uint8).copy()


# What np.savez / np.savez_compressed write; members stored any other way are
# refused before anything is decompressed.
_NPZ_METHODS = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
# Deflate expands at most 1032:1 (a 258-byte match per two bits or so), so a
# member declaring more is corrupt: refused before its size is allocated.
_DEFLATE_MAX_RATIO = 1032
# What zipfile, zlib and numpy's .npy reader raise on a truncated or corrupt
# file (RuntimeError covers RecursionError from a header nested too deeply).
_CORRUPT = (zipfile.BadZipFile, zlib.error, EOFError, OSError, KeyError, NotImplementedError,
            RuntimeError, struct.error, OverflowError, SyntaxError, TypeError, ValueError)
# Longest `format` string read (the real names have about twenty characters).
_FORMAT_MAX_BYTES = 1024
# "real": any integer or float type of at most 8 bytes (no bool, complex, longdouble).
_REAL = "iuf"
_UINT8 = "uint8"


def _plain(dtype: np.dtype, kinds: str) -> bool:
    """Whether ``dtype`` is a plain scalar type of one of ``kinds`` (or exactly uint8)."""
    if dtype.names is not None or dtype.subdtype is not None:
        return False
    if kinds == _UINT8:
        return dtype == np.uint8
    return dtype.kind in kinds and dtype.itemsize <= 8


def _kind_text(kinds: str) -> str:
    return {_REAL: "an integer or float type", "iu": "an integer type",
            "biu": "bool (or integers 0/1)", _UINT8: "uint8"}.get(kinds, kinds)


@dataclass(frozen=True)
class _Member:
    """One array of an ``.npz``, known from its ``.npy`` header alone."""

    info: zipfile.ZipInfo
    shape: tuple[int, ...]
    dtype: np.dtype


def _corrupt(exc: BaseException) -> str:
    return f"truncated or corrupt ({type(exc).__name__}: {exc})"


def _member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, name: str) -> _Member:
    """Read and check one member's ``.npy`` header (never its data)."""
    if info.compress_type not in _NPZ_METHODS:
        raise ValueError(
            f"array {name!r} is stored with zip compression method {info.compress_type}; "
            "only stored and deflated members (what numpy writes) are read"
        )
    if info.flag_bits & 0x1:
        raise ValueError(f"array {name!r} is encrypted")
    ratio = 1 if info.compress_type == zipfile.ZIP_STORED else _DEFLATE_MAX_RATIO
    # The 64 bytes of slack: a stream of a few bytes (an empty array's) may
    # expand by more than the asymptotic ratio.
    if info.file_size > ratio * info.compress_size + 64:
        raise ValueError(
            f"array {name!r} claims {info.file_size:,} bytes from {info.compress_size:,} "
            "compressed: truncated or corrupt"
        )
    try:
        with zf.open(info) as fp:
            version = np.lib.format.read_magic(fp)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fp)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(fp)
            else:
                raise ValueError(f".npy format version {version} is not read (only 1.0 and 2.0)")
            start = fp.tell()
    except _CORRUPT as exc:
        raise ValueError(f"array {name!r}: {_corrupt(exc)}") from exc
    if dtype.hasobject:
        raise ValueError(
            f"array {name!r} contains pickled Python objects, which are never loaded "
            "(allow_pickle=False)"
        )
    if any(d < 0 for d in shape):
        raise ValueError(f"array {name!r} has a negative dimension {shape}: corrupt")
    need = math.prod(shape) * dtype.itemsize
    if info.file_size - start != need:
        raise ValueError(
            f"array {name!r} is {shape} {dtype} ({need:,} bytes) but its zip member holds "
            f"{info.file_size - start:,} bytes of data: truncated or corrupt"
        )
    return _Member(info=info, shape=tuple(int(d) for d in shape), dtype=dtype)


class _Npz:
    """An ``.npz`` opened for checked reading.

    Opening reads every member's ``.npy`` header, not its data, and checks it
    against the member's size, so a loader can check names, dtypes and shapes
    before it allocates anything. Every failure is a ``ValueError`` without
    the file name (the loaders add it).
    """

    def __init__(self, path: Path) -> None:
        if not path.exists():
            raise ValueError("file does not exist")
        if not path.is_file():
            raise ValueError("not a regular file")
        try:
            with path.open("rb") as fh:
                magic = fh.read(4)
        except OSError as exc:
            raise ValueError(f"cannot open it: {exc}") from exc
        if magic[:2] != b"PK":
            # np.load would call anything that is neither npz nor npy "pickled data".
            kind = "a pickle" if magic[:1] == b"\x80" else "not an .npz (zip) archive"
            raise ValueError(f"it is {kind}")
        try:
            self._zip = zipfile.ZipFile(path)
        except _CORRUPT as exc:
            raise ValueError(_corrupt(exc)) from exc
        try:
            self.members: dict[str, _Member] = {}
            for info in self._zip.infolist():
                name = info.filename.removesuffix(".npy")
                if name == info.filename:
                    raise ValueError(f"member {info.filename!r} is not a .npy array")
                if name in self.members:
                    raise ValueError(f"array {name!r} appears twice")
                self.members[name] = _member(self._zip, info, name)
        except BaseException:
            self._zip.close()
            raise

    def __enter__(self) -> _Npz:
        return self

    def __exit__(self, *exc: object) -> None:
        self._zip.close()

    def check(self, name: str, kinds: str) -> _Member:
        """Return member ``name``; ``ValueError`` unless its dtype is of ``kinds``."""
        m = self.members[name]
        if not _plain(m.dtype, kinds):
            raise ValueError(f"{name!r} has dtype {m.dtype}, want {_kind_text(kinds)}")
        return m

    def read(self, name: str) -> np.ndarray:
        """Read array ``name`` without pickle (its size already checked against its header)."""
        m = self.members[name]
        try:
            with self._zip.open(m.info) as fp:
                arr = np.lib.format.read_array(fp, allow_pickle=False)
                rest = fp.read()  # reaching the end makes zipfile check the CRC
        except MemoryError as exc:
            nbytes = math.prod(m.shape) * m.dtype.itemsize
            raise ValueError(f"array {name!r} ({nbytes:,} bytes) does not fit in memory") from exc
        except _CORRUPT as exc:
            raise ValueError(f"array {name!r}: {_corrupt(exc)}") from exc
        if rest or arr.shape != m.shape or arr.dtype != m.dtype:
            raise ValueError(f"array {name!r} changed while it was read: truncated or corrupt")
        return arr


def _load(path: str | os.PathLike, what: str, load):
    """Run ``load(npz)`` on the opened file; every ValueError comes back naming the file."""
    path = Path(path)
    try:
        with _Npz(path) as npz:
            return load(npz)
    except ValueError as exc:
        msg = str(exc).removeprefix("recording: ")
        raise ValueError(f"cannot load {what} {path}: {msg}") from exc


def _check_names(npz: _Npz, fmt: str, allowed, required) -> None:
    """Refuse missing required arrays and arrays the format does not define."""
    missing = [k for k in required if k not in npz.members]
    if missing:
        raise ValueError(f"missing array(s) {', '.join(map(repr, missing))}")
    extra = [k for k in npz.members if not allowed(k)]
    if extra:
        raise ValueError(
            f"array(s) {', '.join(map(repr, sorted(extra)))} are not part of the {fmt} format"
        )


def _check_header(npz: _Npz, fmt: str, version: int) -> int:
    if "format" not in npz.members or "version" not in npz.members:
        raise ValueError(f"not a {fmt} file (no 'format'/'version' arrays)")
    m = npz.members["format"]
    if m.shape != () or m.dtype.kind not in "US" or m.dtype.itemsize > _FORMAT_MAX_BYTES:
        raise ValueError(f"not a {fmt} file ('format' is {m.dtype} {m.shape}, want a string)")
    text = npz.read("format").item()
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    if text != fmt:
        raise ValueError(f"not a {fmt} file (format {text[:80]!r})")
    m = npz.members["version"]
    if m.shape != () or not _plain(m.dtype, "iu"):
        raise ValueError(f"'version' must be an integer scalar, got {m.dtype} {m.shape}")
    ver = int(npz.read("version"))
    if ver != version:
        newer = " (written by a newer sonarsift)" if ver > version else ""
        raise ValueError(
            f"it is {fmt} version {ver}{newer}; this sonarsift reads version {version} only"
        )
    return ver


def _settings_from(npz: _Npz) -> dict:
    """Decode ``settings_json``: UTF-8 JSON bytes (or a unicode scalar) holding an object."""
    m = npz.members["settings_json"]
    if not ((m.dtype == np.uint8 and len(m.shape) == 1)
            or (m.dtype.kind == "U" and m.shape == ())):
        raise ValueError(
            f"'settings_json' has dtype {m.dtype} shape {m.shape}, want (n,) uint8 bytes of "
            "UTF-8 JSON"
        )
    raw = npz.read("settings_json")
    try:
        text = raw.tobytes().decode("utf-8") if raw.dtype == np.uint8 else str(raw)
        settings = json.loads(text)
    except RecursionError as exc:
        raise ValueError("'settings_json' nests too deeply to be read") from exc
    except ValueError as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise ValueError(f"'settings_json' is not valid UTF-8 JSON ({exc})") from exc
    if not isinstance(settings, dict):
        raise ValueError(f"'settings_json' must hold a JSON object, got {type(settings).__name__}")
    return settings


def _spec_arrays(spec: GridSpec) -> dict[str, np.ndarray]:
    return {
        "spec_origin": np.asarray(spec.origin, dtype=np.float64),
        "spec_resolution": np.asarray(spec.resolution, dtype=np.float64),
        "spec_shape": np.asarray(spec.shape, dtype=np.int64),
    }


_SPEC_SCHEMA = {"spec_origin": (_REAL, (2,)), "spec_resolution": (_REAL, ()),
                "spec_shape": ("iu", (2,))}


def _spec_from(npz: _Npz) -> GridSpec:
    for key, (kinds, shape) in _SPEC_SCHEMA.items():
        m = npz.check(key, kinds)
        if m.shape != shape:
            raise ValueError(f"{key!r} has shape {m.shape}, want {shape}")
    origin, res, shape = (npz.read(k) for k in _SPEC_SCHEMA)
    # GridSpec checks the values: finite origin, resolution > 0, shape
    # positive and within the grid-size limit.
    return GridSpec(origin=(origin[0], origin[1]), resolution=res[()],
                    shape=(int(shape[0]), int(shape[1])))


def _check_dims(npz: _Npz, schema: Mapping[str, tuple[str, tuple[tuple, ...]]]) -> dict[str, int]:
    """Check the dtype and shape of each present array of ``schema`` from its header.

    A shape pattern holds ints (fixed sizes) and names (lengths that must
    agree across arrays; ``"S+1"`` is one more than ``S``); a schema entry
    lists alternative patterns. Returns the lengths found.
    """
    dims: dict[str, tuple[int, str]] = {}
    for key, (kinds, patterns) in schema.items():
        if key not in npz.members:
            continue
        m = npz.check(key, kinds)
        pattern = next((p for p in patterns if len(p) == len(m.shape)), None)
        if pattern is None or any(isinstance(w, int) and g != w
                                  for g, w in zip(m.shape, pattern, strict=True)):
            want = " or ".join(f"({', '.join(map(str, p))})" for p in patterns)
            raise ValueError(f"{key!r} has shape {m.shape}, want {want}")
        for got, want in zip(m.shape, pattern, strict=True):
            if isinstance(want, int):
                continue
            base, _, plus = want.partition("+")
            value = got - int(plus or 0)
            if base in dims and dims[base][0] != value:
                n, other = dims[base]
                raise ValueError(
                    f"{key!r} has shape {m.shape}, but {other!r} gives {base} = {n}: "
                    "mismatched lengths"
                )
            if value < 0:
                raise ValueError(f"{key!r} has shape {m.shape}, want ({want}, ...): "
                                 "mismatched lengths")
            dims.setdefault(base, (value, key))
    return {k: v for k, (v, _) in dims.items()}


# --------------------------------------------------------------------------- #
# nav2 map_server
# --------------------------------------------------------------------------- #

NAV2_MODES = ("trinary", "scale", "raw")
# Trinary pixel values written by nav2's map_saver (and ROS 1's).
_PIX_OCCUPIED, _PIX_FREE, _PIX_UNKNOWN = 0, 254, 205
# Thresholds map_saver writes for a trinary map whatever the user asked for
# (navigation2 PR #5278, as ROS 1 always did): the pixels are fixed, so the
# thresholds must separate them. 0.196 < (255 - 205)/255 = 0.19608 keeps grey
# 205 unknown on reload; nav2's old default 0.25 reloaded it as free.
_TRINARY_OCC_THRESH, _TRINARY_FREE_THRESH = 0.65, 0.196
_RAW_UNKNOWN = 255  # map_saver's raw mode writes unknown cells as 255
# Origin yaw below this (radians) counts as zero (YAML floats like -0.0, 1e-17).
_YAW_TOL = 1e-9


def _check_thresholds(occupied_thresh, free_thresh, where: str) -> tuple[float, float]:
    try:
        t_o, t_f = float(occupied_thresh), float(free_thresh)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{where}: occupied_thresh and free_thresh must be numbers") from exc
    if not (0.0 <= t_f < t_o <= 1.0):
        raise ValueError(
            f"{where}: need 0 <= free_thresh < occupied_thresh <= 1, got "
            f"free_thresh={free_thresh!r}, occupied_thresh={occupied_thresh!r}"
        )
    return t_o, t_f


def _classify(p: np.ndarray, t_o: float, t_f: float) -> np.ndarray:
    """map_server's classes: 1 occupied (p > t_o), -1 free (p < t_f), 0 in between."""
    return np.where(p > t_o, 1, np.where(p < t_f, -1, 0)).astype(np.int8)


def _stem_paths(stem: str | os.PathLike) -> tuple[Path, Path]:
    stem = Path(stem)
    if stem.suffix.lower() in (".pgm", ".yaml", ".yml"):
        stem = stem.with_suffix("")
    if not stem.name:
        raise ValueError(f"export_nav2: stem {stem!s} has no file name")
    return stem.with_name(stem.name + ".pgm"), stem.with_name(stem.name + ".yaml")


def _quantise(
    rounded: np.ndarray, cls: np.ndarray, occ_of, step: int, lo: int, hi: int,
    t_o: float, t_f: float,
) -> np.ndarray:
    """Nearest pixel to each probability, nudged one level so the class survives.

    ``occ_of`` maps pixels back to the probability a reader computes; ``step``
    is the pixel change that *raises* that probability (-1 when darker means
    more occupied). Rounding alone can move a probability just above a
    threshold to just below it; one grey level of nudge always fixes it when
    the class's interval holds a grey level, which is checked.
    """
    pix = rounded.astype(np.int64)  # the caller's np.rint of the exact pixel value
    for _ in range(2):
        back = _classify(occ_of(pix), t_o, t_f)
        wrong = back != cls
        if not wrong.any():
            return pix
        # Too low a class -> raise the probability, too high -> lower it.
        pix = np.where(wrong, np.clip(pix + step * np.sign(cls - back), lo, hi), pix)
    if (_classify(occ_of(pix), t_o, t_f) != cls).any():
        raise ValueError(
            f"export_nav2: no grey level lies between free_thresh={t_f} and "
            f"occupied_thresh={t_o}; widen the band"
        )
    return pix


def export_nav2(
    prob: np.ndarray,
    spec: GridSpec,
    stem: str | os.PathLike,
    *,
    mode: str = "trinary",
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.25,
    negate: bool = False,
    known: np.ndarray | None = None,
) -> tuple[Path, Path]:
    """Write a probability grid as a nav2 ``map_server`` map: ``stem.pgm`` + ``stem.yaml``.

    Parameters
    ----------
    prob : (H, W) array_like
        P(occupied) per cell in [0, 1] (a bool ground-truth grid works too),
        row 0 at the smallest y. NaN marks unknown cells.
    spec : GridSpec
        The grid's geometry; ``spec.shape`` must equal ``prob.shape``.
    stem : path-like
        Output path without extension (a ``.pgm``/``.yaml`` suffix is
        stripped). The folder must exist.
    mode : {"trinary", "scale", "raw"}
        map_server's modes. ``"trinary"``: cells are classed with the
        thresholds below (occupied if p > occupied_thresh, free if
        p < free_thresh, unknown otherwise or where NaN) and written as
        pixels 0 / 254 / 205; the YAML then carries map_saver's fixed
        thresholds 0.65 / 0.196 so the grey 205 reloads as unknown in any
        map_server (navigation2 PR #5278). ``"scale"``: pixel
        ``round(255·(1 − p))`` (``round(255·p)`` with ``negate``), the
        YAML carries the given thresholds; unknown cells get the grey
        nearest ½ inside the threshold band, because a PGM has no alpha
        channel for map_server's "transparent = unknown". ``"raw"``: pixel
        ``round(100·p)`` (map_server reads it as the occupancy value
        0–100), unknown 255.
    occupied_thresh, free_thresh : float
        map_server's thresholds, ``0 <= free_thresh < occupied_thresh <= 1``.
    negate : bool
        map_server's ``negate``: white means occupied. Not meaningful in raw
        mode (map_server ignores it there), so refused with ``mode="raw"``.
    known : (H, W) bool, optional
        Cells that were observed; the others are written as unknown (as NaN).

    Returns
    -------
    (pgm_path, yaml_path) : tuple of Path

    Notes
    -----
    In scale and raw modes a probability whose rounded pixel would fall on
    the other side of a threshold is moved one grey level, so the occupied /
    free / in-between class is kept exactly. The YAML's ``image`` is the PGM's
    bare file name, resolved by map_server against the YAML's folder. Both
    files are written to temporary files first and renamed into place.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> spec = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(2, 3))
    >>> prob = np.array([[0.0, 1.0, np.nan], [0.1, 0.9, 0.5]])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     pgm, yml = export_nav2(prob, spec, d + "/map")
    ...     back, spec2 = import_nav2(yml)
    >>> back.tolist(), spec2 == spec
    ([[0.0, 1.0, 0.5], [0.0, 1.0, 0.5]], True)
    """
    if mode not in NAV2_MODES:
        raise ValueError(f"export_nav2: mode must be one of {NAV2_MODES}, got {mode!r}")
    t_o, t_f = _check_thresholds(occupied_thresh, free_thresh, "export_nav2")
    if not isinstance(spec, GridSpec):
        raise ValueError(f"export_nav2: spec must be a GridSpec, got {type(spec).__name__}")
    p = np.asarray(prob)
    if p.dtype.kind not in "biuf":
        raise ValueError(f"export_nav2: prob must be numeric or bool, got dtype {p.dtype}")
    p = p.astype(np.float64)
    if p.shape != spec.shape:
        raise ValueError(f"export_nav2: prob has shape {p.shape}, spec.shape is {spec.shape}")
    unknown = np.isnan(p)
    if known is not None:
        known = np.asarray(known)
        if known.shape != p.shape or known.dtype != bool:
            raise ValueError(f"export_nav2: known must be a bool array of shape {p.shape}")
        unknown |= ~known
    vals = p[~np.isnan(p)]
    if vals.size and (not np.all(np.isfinite(vals)) or vals.min() < 0.0 or vals.max() > 1.0):
        raise ValueError("export_nav2: prob must lie in [0, 1] (NaN for unknown)")
    negate = bool(negate)
    if negate and mode == "raw":
        raise ValueError("export_nav2: negate has no meaning in raw mode (map_server ignores it)")

    safe = np.where(unknown, 0.5, p)
    cls = np.where(unknown, 0, _classify(safe, t_o, t_f)).astype(np.int8)
    if mode == "trinary":
        img = np.where(cls > 0, _PIX_OCCUPIED, np.where(cls < 0, _PIX_FREE, _PIX_UNKNOWN))
        if negate:
            img = 255 - img
        yaml_t_o, yaml_t_f = _TRINARY_OCC_THRESH, _TRINARY_FREE_THRESH
    else:
        if mode == "scale":
            # The grey standing for "unknown": ½, or the band's middle if ½ is
            # outside the band, so a reader classes it as neither free nor occupied.
            safe = np.where(unknown, 0.5 if t_f <= 0.5 <= t_o else 0.5 * (t_f + t_o), p)
            if negate:
                pix, step = np.rint(255.0 * safe), 1
                occ_of = lambda q: q / 255.0  # noqa: E731
            else:
                pix, step = np.rint(255.0 * (1.0 - safe)), -1
                occ_of = lambda q: (255.0 - q) / 255.0  # noqa: E731
            img = _quantise(pix, cls, occ_of, step, 0, 255, t_o, t_f)
        else:  # raw
            pix = np.rint(100.0 * safe)
            known_cls = np.where(unknown, _classify(np.full_like(safe, 0.5), t_o, t_f), cls)
            img = _quantise(pix, known_cls, lambda q: q / 100.0, 1, 0, 100, t_o, t_f)
            img = np.where(unknown, _RAW_UNKNOWN, img)
        yaml_t_o, yaml_t_f = t_o, t_f
    # Our row 0 is the smallest y; an image's first row is its top.
    img = np.ascontiguousarray(np.flipud(img).astype(np.uint8))

    pgm_path, yaml_path = _stem_paths(stem)
    rows, cols = img.shape
    header = f"P5\n{cols} {rows}\n255\n".encode("ascii")
    doc = {
        "image": pgm_path.name,
        "mode": mode,
        "resolution": float(spec.resolution),
        "origin": [float(spec.origin[0]), float(spec.origin[1]), 0.0],
        # map_server reads negate as an int (yaml-cpp rejects "false" as int).
        "negate": int(negate),
        "occupied_thresh": float(yaml_t_o),
        "free_thresh": float(yaml_t_f),
    }
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    atomic_write_many([(pgm_path, header + img.tobytes()), (yaml_path, text.encode("utf-8"))])
    return pgm_path, yaml_path


# A map_server YAML is a few hundred bytes; a larger one is not a map YAML.
_YAML_MAX_BYTES = 1 << 20
# Most bytes a PGM header (magic, size, maxval and comments) may take.
_PGM_HEADER_MAX = 1 << 16
# An image file may hold at most this many bytes per pixel (16-bit RGBA is 8;
# P2 text with generous spacing stays under 16) plus _IMAGE_SLACK of
# metadata: a bigger file is refused before it is read.
_IMAGE_BYTES_PER_PIXEL = 16
_IMAGE_SLACK = 1 << 20
# Formats whose header Pillow reads for the size before OpenCV decodes the
# pixels (P5/P2 PGMs are parsed here).
_IMAGE_FORMATS = ("PNG", "BMP", "JPEG", "TIFF", "GIF", "PPM", "WEBP")


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict = 2, 4, 4
_REPR.maxstring = _REPR.maxother = 80


def _short(value: Any) -> str:
    """Return a bounded repr (a YAML value may be a huge or deeply shared structure)."""
    return _REPR.repr(value)


def _open_regular(path: Path, what: str) -> tuple[BinaryIO, int]:
    """Open a regular file for reading and return it with its size.

    Devices (``/dev/zero``), FIFOs and folders are refused before they are
    opened: reading them would not end, block, or fail obscurely.
    """
    try:
        st = path.stat()
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the name
        raise ValueError(f"cannot read {what} {path}: {exc}") from exc
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{what} {path} is not a regular file")
    try:
        fh = path.open("rb")
        st = os.fstat(fh.fileno())
    except OSError as exc:
        raise ValueError(f"cannot read {what} {path}: {exc}") from exc
    if not stat.S_ISREG(st.st_mode):  # replaced between the two looks
        fh.close()
        raise ValueError(f"{what} {path} is not a regular file")
    return fh, st.st_size


def _pgm_tokens(data: bytes, pos: int, count: int) -> tuple[list[int], int]:
    """Read ``count`` whitespace-separated integers (skipping # comments) from ``pos``."""
    out: list[int] = []
    n = len(data)
    while len(out) < count:
        while pos < n and data[pos : pos + 1].isspace():
            pos += 1
        if pos < n and data[pos : pos + 1] == b"#":
            while pos < n and data[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < n and data[pos : pos + 1].isdigit():
            pos += 1
        if start == pos:
            if pos >= n:
                raise ValueError("PGM header truncated" if count == 3 else "PGM raster truncated")
            raise ValueError("malformed PGM header" if count == 3 else "malformed PGM raster")
        out.append(int(data[start:pos]))
    return out, pos


def _pgm_header(head: bytes, whole: bool) -> tuple[int, int, int, int]:
    """``(width, height, maxval, raster offset)`` of a P5/P2 PGM from its first bytes.

    ``whole`` says ``head`` is the entire file (else a header must end inside it).
    """
    if not (head[2:3].isspace() or head[2:3] == b"#"):
        raise ValueError("malformed PGM header (no whitespace after the magic number)")
    (width, height, maxval), pos = _pgm_tokens(head, 2, 3)
    if pos >= len(head) and not whole:
        raise ValueError(f"PGM header longer than {_PGM_HEADER_MAX} bytes")
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise ValueError(f"bad PGM header: {width}x{height}, maxval {maxval}")
    if pos < len(head) and not head[pos : pos + 1].isspace():
        raise ValueError("malformed PGM header (no whitespace after maxval)")
    return width, height, maxval, pos + 1  # exactly one whitespace byte ends the header


def _pgm_raster(raster: bytes, p5: bool, width: int, height: int, maxval: int) -> np.ndarray:
    """Decode a P5 (binary) or P2 (ASCII) raster into an (H, W) int64 image."""
    if p5:
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        need = width * height * dtype.itemsize
        if len(raster) < need:
            raise ValueError(f"PGM raster truncated: {len(raster)} of {need} bytes")
        img = np.frombuffer(raster[:need], dtype=dtype).reshape(height, width).astype(np.int64)
    else:
        vals, _ = _pgm_tokens(raster, 0, width * height) if raster.strip() else ([], 0)
        if len(vals) < width * height:
            raise ValueError("PGM raster truncated")
        img = np.asarray(vals, dtype=np.int64).reshape(height, width)
    if img.max(initial=0) > maxval:
        raise ValueError(f"PGM has pixel values above its maxval {maxval}")
    return img


def _image_size(fh: BinaryIO, path: Path) -> tuple[int, int]:
    """``(width, height)`` of a non-PGM image from its header (Pillow reads only the header)."""
    from PIL import Image  # Pillow comes with matplotlib; only its header parsers are used

    fh.seek(0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(fh, formats=_IMAGE_FORMATS) as im:
                return im.size
    except Image.DecompressionBombError as exc:
        raise ValueError(f"map image {path} is too large to read: {exc}") from exc
    except Exception as exc:  # Pillow's header parsers raise many types on bad input
        raise ValueError(
            f"map image {path} is neither a PGM (P5/P2) nor an image whose header can be "
            f"read ({', '.join(_IMAGE_FORMATS)}): {type(exc).__name__}: {exc}"
        ) from exc


def _read_image(path: Path, make_spec) -> tuple[np.ndarray, np.ndarray | None, GridSpec]:
    """Grey shade in [0, 1] per pixel (top row first), an opacity mask or None, and the grid.

    The header is read first and ``make_spec(rows, cols)`` called (a
    ``GridSpec``, which refuses a grid over the size limit), then only as many
    bytes as the header implies.
    """
    fh, size = _open_regular(path, "map image")
    with fh:
        try:
            head = fh.read(_PGM_HEADER_MAX)
        except OSError as exc:
            raise ValueError(f"cannot read map image {path}: {exc}") from exc
        if not head:
            raise ValueError(f"map image {path} is empty")
        p5 = head[:2] == b"P5"
        if p5 or head[:2] == b"P2":
            try:
                width, height, maxval, start = _pgm_header(head, whole=len(head) >= size)
            except ValueError as exc:
                raise ValueError(f"map image {path} is not a valid PGM: {exc}") from exc
        else:
            width, height = _image_size(fh, path)
            start = 0
        try:
            spec = make_spec(height, width)
        except ValueError as exc:
            raise ValueError(f"map image {path} is {width} x {height} pixels: {exc}") from exc
        if p5:
            need = width * height * (2 if maxval > 255 else 1)
        else:
            need = size - start
            if need > _IMAGE_BYTES_PER_PIXEL * width * height + _IMAGE_SLACK:
                raise ValueError(
                    f"map image {path} is {size:,} bytes for {width} x {height} pixels, more "
                    f"than {_IMAGE_BYTES_PER_PIXEL} bytes per pixel: not a map image"
                )
        try:
            fh.seek(start)
            data = fh.read(need)
        except OSError as exc:
            raise ValueError(f"cannot read map image {path}: {exc}") from exc
    if p5 or head[:2] == b"P2":
        try:
            img = _pgm_raster(data, p5, width, height, maxval)
        except ValueError as exc:
            raise ValueError(f"map image {path} is not a valid PGM: {exc}") from exc
        return img / float(maxval), None, spec
    import cv2  # only for non-PGM images (PNG, BMP, ...), as map_server reads them too

    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise ValueError(f"map image {path} cannot be decoded: {exc}") from exc
    if img is None:
        raise ValueError(f"map image {path} cannot be decoded by OpenCV")
    if img.shape[:2] != (height, width):
        raise ValueError(
            f"map image {path} decodes to {img.shape[1]} x {img.shape[0]} pixels but its "
            f"header says {width} x {height}"
        )
    if img.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"map image {path} has unsupported pixel type {img.dtype}")
    top = 65535.0 if img.dtype == np.uint16 else 255.0
    alpha = None
    if img.ndim == 3:
        if img.shape[2] in (2, 4):
            alpha = img[..., -1] == int(top)
            img = img[..., :-1]
        # Colour maps: the mean of the colour channels, as map_server does.
        img = img.mean(axis=2)
    return img / top, alpha, spec


def _read_yaml(yaml_path: Path) -> dict:
    fh, size = _open_regular(yaml_path, "map YAML")
    with fh:
        if size > _YAML_MAX_BYTES:
            raise ValueError(
                f"map YAML {yaml_path} is {size:,} bytes, more than a map YAML's "
                f"{_YAML_MAX_BYTES:,}"
            )
        try:
            data = fh.read(_YAML_MAX_BYTES + 1)
        except OSError as exc:
            raise ValueError(f"cannot read map YAML {yaml_path}: {exc}") from exc
    if len(data) > _YAML_MAX_BYTES:
        raise ValueError(f"map YAML {yaml_path} is more than {_YAML_MAX_BYTES:,} bytes")
    try:
        doc = yaml.safe_load(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"map YAML {yaml_path} is not UTF-8 text: {exc}") from exc
    except (yaml.YAMLError, RecursionError, ValueError, TypeError, OverflowError) as exc:
        # ValueError etc.: PyYAML's constructors on e.g. an impossible date.
        raise ValueError(f"map YAML {yaml_path} is not valid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise ValueError(f"map YAML {yaml_path} must be a mapping of fields")
    return doc


def _yaml_number(value: Any, field: str, where: str) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{where}: {field} {value!r} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{where}: {field} {_short(value)} is not a number") from exc


def import_nav2(yaml_path: str | os.PathLike) -> tuple[np.ndarray, GridSpec]:
    """Read a nav2 ``map_server`` map (YAML + PGM/PNG) into a probability grid.

    Parameters
    ----------
    yaml_path : path-like
        The map's YAML. Its ``image`` is resolved against the YAML's folder
        when relative. Fields ``image``, ``resolution``, ``origin``,
        ``negate``, ``occupied_thresh`` and ``free_thresh`` are required (as
        in map_server); ``mode`` defaults to ``"trinary"``.

    Returns
    -------
    prob : (H, W) float32
        P(occupied), row 0 at the smallest y (the image's bottom row).
        Trinary: 1 for occupied, 0 for free, ½ for unknown, exactly as
        map_server classes pixels (occ = (255 − pixel)/255, or pixel/255
        with negate; occupied if occ > occupied_thresh, free if
        occ < free_thresh). Scale: occ itself (map_server would further
        saturate beyond the thresholds and stretch the band in between;
        the classes are the same), ½ where the pixel is transparent.
        Raw: pixel/100 for pixels 0–100, ½ above.
    spec : GridSpec
        Origin ``(origin[0], origin[1])``, the YAML's resolution, the image's
        shape.

    Raises
    ------
    ValueError
        Naming the YAML or the image: missing or malformed fields, a
        resolution ≤ 0, thresholds out of order, an origin yaw ≠ 0 (a rotated
        map does not fit an axis-aligned :class:`GridSpec`; rotate the map
        instead), a file that is not a regular file, empty, truncated, larger
        than its header implies or not decodable, or an image whose header
        gives a grid over the size limit (:func:`~fusion.types.max_grid_cells`),
        refused before its pixels are read.
    """
    yaml_path = Path(yaml_path)
    doc = _read_yaml(yaml_path)
    required = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
    missing = [key for key in required if key not in doc]
    if missing:
        raise ValueError(f"map YAML {yaml_path} lacks required field(s): {', '.join(missing)}")
    where = f"map YAML {yaml_path}"
    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str) or mode not in NAV2_MODES:
        raise ValueError(f"{where}: mode must be one of {NAV2_MODES}, got {_short(mode)}")
    res = _yaml_number(doc["resolution"], "resolution", where)
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"{where}: resolution must be > 0, got {_short(doc['resolution'])}")
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise ValueError(f"{where}: origin must be [x, y, yaw], got {_short(origin)}")
    ox, oy, yaw = (_yaml_number(v, "origin", where) for v in origin)
    if not all(math.isfinite(v) for v in (ox, oy, yaw)):
        raise ValueError(f"{where}: origin must be finite, got {_short(origin)}")
    if abs(yaw) > _YAW_TOL:
        raise ValueError(
            f"{where}: origin yaw {yaw} is not supported (grids here are axis-aligned); "
            "rotate the map image and set yaw to 0"
        )
    negate = doc["negate"]
    if not isinstance(negate, (int, float)) or negate not in (0, 1):
        raise ValueError(f"{where}: negate must be 0 or 1, got {_short(negate)}")
    t_o, t_f = _check_thresholds(doc["occupied_thresh"], doc["free_thresh"], where)
    image = doc["image"]
    if not isinstance(image, str) or not image or "\0" in image:
        raise ValueError(f"{where}: image must be a file name, got {_short(image)}")
    img_path = Path(image)
    if not img_path.is_absolute():
        img_path = yaml_path.parent / img_path
    try:
        shade, opaque, spec = _read_image(
            img_path,
            lambda rows, cols: GridSpec(origin=(ox, oy), resolution=res, shape=(rows, cols)))
    except ValueError as exc:
        # Name the YAML too: the image's name came from it (and may be wrong in it).
        raise ValueError(f"{where}: {exc}") from None

    if mode == "raw":
        # map_server's raw mode uses the 8-bit value itself and ignores negate.
        value = np.rint(shade * 255.0)
        prob = np.where(value <= 100, value / 100.0, 0.5)
    else:
        occ = shade if negate else 1.0 - shade
        if mode == "trinary":
            cls = _classify(occ, t_o, t_f)
            prob = np.where(cls > 0, 1.0, np.where(cls < 0, 0.0, 0.5))
        else:
            prob = occ
        if opaque is not None and mode == "scale":
            prob = np.where(opaque, prob, 0.5)
    prob = np.ascontiguousarray(np.flipud(prob), dtype=np.float32)
    return prob, spec


# --------------------------------------------------------------------------- #
# Saved maps
# --------------------------------------------------------------------------- #

MAPS_FORMAT = "sonarsift-maps"
MAPS_VERSION = 1
_LAYER_PREFIX = "layer."


@dataclass(frozen=True, eq=False)
class SavedMaps:
    """What :func:`load_maps` returns.

    Parameters
    ----------
    spec : GridSpec
        The grid every layer lives on.
    layers : dict of str to ndarray
        Each layer exactly as saved (dtype and shape), first two axes
        ``spec.shape``.
    settings : dict
        The JSON settings saved with the maps.
    version : int
        The file's format version.
    """

    spec: GridSpec
    layers: dict[str, np.ndarray]
    settings: dict
    version: int


# Layer names: ASCII letters, digits, "_" and "-" (no dots or slashes, so a
# name is never a path and "layer.NAME" splits one way).
_NAME_RE = re.compile(r"[A-Za-z0-9_-]+")
# Layer element types: bool and the integer and float types of at most 8 bytes.
_LAYER_KINDS = "biuf"
_LAYER_TYPES = "bool, int8-int64, uint8-uint64 or float16-float64"
_MAPS_HEADER = ("format", "version", "settings_json", *_SPEC_SCHEMA)


def _check_name(name: Any, what: str) -> str:
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise ValueError(f"{what} names must be non-empty and use only ASCII letters, digits, _ "
                         f"and -; got {_short(name)}")
    return name


def _check_layer_dtype(dtype: np.dtype, name: str, what: str) -> None:
    if not _plain(dtype, _LAYER_KINDS):
        raise ValueError(f"{what} {name!r} has dtype {dtype}; layers are {_LAYER_TYPES}")


def save_maps(
    path: str | os.PathLike,
    *,
    spec: GridSpec,
    layers: Mapping[str, np.ndarray],
    settings: Mapping[str, Any],
    compress: bool = True,
) -> Path:
    """Save map layers with their grid and settings to a versioned ``.npz``.

    Parameters
    ----------
    path : path-like
        Target file (written exactly there; no extension is added). Its folder
        must exist.
    spec : GridSpec
        The grid of every layer.
    layers : dict of str to ndarray
        E.g. ``Mapper.maps()`` plus ``"ds_masses"`` (H, W, 3). Names use
        ASCII letters, digits, ``_`` and ``-``; arrays are bool, integers or
        floats of at most 8 bytes (no complex, string, structured or object
        arrays), with leading shape ``spec.shape``; saved bit for bit.
    settings : dict
        JSON-serialisable settings that produced the maps.
    compress : bool, default True
        Deflate the arrays (lossless).

    Returns
    -------
    Path
        ``path``. The file appears only complete (temporary file + rename).

    Raises
    ------
    ValueError
        Bad names, dtypes or shapes, or settings that are not a JSON object;
        nothing is written then.
    """
    path = Path(path)
    if not isinstance(spec, GridSpec):
        raise ValueError(f"save_maps: spec must be a GridSpec, got {type(spec).__name__}")
    if not isinstance(layers, Mapping) or not layers:
        raise ValueError("save_maps: layers must be a non-empty dict of name -> array")
    arrays: dict[str, np.ndarray] = {
        "format": np.asarray(MAPS_FORMAT),
        "version": np.asarray(MAPS_VERSION, dtype=np.int64),
        "settings_json": _json_bytes(settings, "save_maps: settings"),
        **_spec_arrays(spec),
    }
    for name, layer in layers.items():
        _check_name(name, "save_maps: layer")
        arr = np.asarray(layer)
        _check_layer_dtype(arr.dtype, name, "save_maps: layer")
        if arr.shape[:2] != spec.shape:
            raise ValueError(
                f"save_maps: layer {name!r} has shape {arr.shape}, want leading {spec.shape}"
            )
        arrays[_LAYER_PREFIX + name] = arr
    _write_npz_atomic(path, arrays, compress=compress)
    return path


def _load_maps(npz: _Npz) -> SavedMaps:
    version = _check_header(npz, MAPS_FORMAT, MAPS_VERSION)
    _check_names(npz, MAPS_FORMAT, lambda k: k in _MAPS_HEADER or k.startswith(_LAYER_PREFIX),
                 _MAPS_HEADER)
    names = [k for k in npz.members if k.startswith(_LAYER_PREFIX)]
    if not names:
        raise ValueError("holds no layer ('layer.NAME' arrays)")
    for key in names:  # everything checked from the headers before any layer is read
        name = _check_name(key[len(_LAYER_PREFIX):], "layer")
        _check_layer_dtype(npz.members[key].dtype, name, "layer")
    spec = _spec_from(npz)
    for key in names:
        shape = npz.members[key].shape
        if shape[:2] != spec.shape:
            raise ValueError(f"layer {key[len(_LAYER_PREFIX):]!r} has shape {shape}, "
                             f"grid is {spec.shape}")
    settings = _settings_from(npz)
    layers = {key[len(_LAYER_PREFIX):]: npz.read(key) for key in names}
    return SavedMaps(spec=spec, layers=layers, settings=settings, version=version)


def load_maps(path: str | os.PathLike) -> SavedMaps:
    """Load a file written by :func:`save_maps`, checked against its documented layout.

    Every array's dtype and shape is checked from its header before any
    layer is read, so a corrupt or hostile file never makes it allocate more
    than the file holds.

    Raises
    ------
    ValueError
        Naming the file: missing, not a regular file, truncated or corrupt,
        pickled objects, another format or format version, missing or unknown
        arrays, wrong dtypes or shapes, a grid spec that is not valid or over
        the grid-size limit, bad layer names, settings that are not a JSON
        object.
    """
    return _load(path, "saved maps", _load_maps)


# --------------------------------------------------------------------------- #
# Recordings
# --------------------------------------------------------------------------- #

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
        _json_bytes(self.settings, "recording: settings")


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
        "format": np.asarray(RECORDING_FORMAT),
        "version": np.asarray(RECORDING_VERSION, dtype=np.int64),
        "settings_json": _json_bytes(rec.settings, "save_recording: settings"),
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
    _write_npz_atomic(path, arrays, compress=compress)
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
    "poses": (_REAL, (("T", 4),)),
    "scan_time": (_REAL, (("S",),)),
    "scan_aperture": (_REAL, (("S",),)),
    "scan_min_range": (_REAL, (("S",),)),
    "scan_max_range": (_REAL, (("S",),)),
    "scan_offsets": ("iu", (("S+1",),)),
    "scan_ranges": (_REAL, (("N",),)),
    "scan_poses": (_REAL, (("N", 3),)),
    "scan_no_echo": ("biu", (("N",),)),
    "landmark_time": (_REAL, (("L",),)),
    "landmark_camera": (_REAL, (("L", 3),)),
    "landmark_offsets": ("iu", (("L+1",),)),
    "landmark_points": (_REAL, (("M", 3),)),
    "landmark_cov": (_REAL, (("M", 3, 3),)),
    "frame_time": (_REAL, (("F",),)),
    "frame_intrinsics": (_REAL, (("F", 4),)),
    "frame_baseline": (_REAL, (("F",),)),
    "frame_left_pose": (_REAL, (("F", 4, 4),)),
    "frame_right_pose": (_REAL, (("F", 4, 4),)),
    "frame_left": (_UINT8, _IMAGE_SHAPES),
    "frame_right": (_UINT8, _IMAGE_SHAPES),
}
_RECORDING_HEADER = ("format", "version", "settings_json")


def _group(npz: _Npz, keys: tuple[str, ...]) -> bool:
    """Whether a group of arrays is present; a partial group is an error."""
    present = [k for k in keys if k in npz.members]
    if present and len(present) != len(keys):
        missing = [k for k in keys if k not in npz.members]
        raise ValueError(f"has {present[0]!r} but lacks {', '.join(missing)}")
    return bool(present)


def _floats(npz: _Npz, key: str) -> np.ndarray:
    return npz.read(key).astype(np.float64)


def _split(npz: _Npz, key: str, total: int) -> np.ndarray:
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


def _load_recording(npz: _Npz) -> Recording:
    _check_header(npz, RECORDING_FORMAT, RECORDING_VERSION)
    _check_names(npz, RECORDING_FORMAT,
                 lambda k: k in _RECORDING_HEADER or k in _RECORDING_SCHEMA, ("poses",))
    groups = [_group(npz, keys) for keys in (_SCAN_KEYS, _LANDMARK_KEYS, _FRAME_KEYS)]
    dims = _check_dims(npz, _RECORDING_SCHEMA)  # every dtype and length, before any data
    if groups[2] and npz.members["frame_left"].shape != npz.members["frame_right"].shape:
        raise ValueError(f"frame_left {npz.members['frame_left'].shape} != frame_right "
                         f"{npz.members['frame_right'].shape}")
    settings = _settings_from(npz) if "settings_json" in npz.members else {}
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
    return _load(path, "recording", _load_recording)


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
