"""Checked ``.npz`` files: the container under saved maps and recordings.

Saved maps (:mod:`fusion.mapfile`) and recordings (:mod:`fusion.recording`)
are both versioned ``.npz`` files with a ``format`` name, an integer
``version`` and, mostly, a ``settings_json`` object (``docs/formats.md``).
This module holds what the two share: writing such a file atomically, and
reading one that may be truncated, corrupt or hostile.

Nothing here writes a file in place: every file goes through
:func:`fusion.atomic.atomic_file` (a temporary file in the destination
folder, then ``os.replace``'d over the target), so a crash or an error leaves
either the old file or the new one, never half of one. Nothing here
unpickles: object arrays are refused on writing, and members are read with
``allow_pickle=False``.

None of the readers reads unbounded: opening a file with :class:`NpzReader`
reads every member's ``.npy`` header, not its data, and checks the dtype and
shape it declares against the member's size, so a loader can check the
layout (:func:`check_header`, :func:`check_names`, :func:`check_dims`)
before it allocates anything. Every failure is a ``ValueError``;
:func:`load_npz` names the file in it.
"""

from __future__ import annotations

import json
import math
import os
import struct
import zipfile
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from .atomic import atomic_file
from .types import GridSpec

__all__ = [
    "HEADER_KEYS",
    "REAL",
    "SPEC_KEYS",
    "SPEC_SCHEMA",
    "UINT8",
    "NpzMember",
    "NpzReader",
    "check_dims",
    "check_header",
    "check_names",
    "header_arrays",
    "is_plain",
    "json_bytes",
    "load_npz",
    "settings_from",
    "spec_arrays",
    "spec_from",
    "write_npz_atomic",
]

_T = TypeVar("_T")

# The arrays every versioned file begins with (``settings_json`` is optional
# in a hand-written recording).
HEADER_KEYS = ("format", "version", "settings_json")

def write_npz_atomic(path: Path, arrays: Mapping[str, np.ndarray], *, compress: bool) -> None:
    """Write ``arrays`` as an ``.npz`` at exactly ``path``, atomically.

    Parameters
    ----------
    path : Path
        Target file; no extension is added. Its folder must exist.
    arrays : dict of str to ndarray
        The members, in file order.
    compress : bool
        Deflate the members (``np.savez_compressed``) or store them.

    Raises
    ------
    ValueError
        An object array (it could only be saved by pickling); nothing is
        written then.
    """
    for name, arr in arrays.items():
        if arr.dtype.hasobject:
            raise ValueError(f"array {name!r} has dtype object: not saveable without pickle")
    with atomic_file(path) as fh:
        # A file object (not a name) so numpy does not append ".npz" to the
        # temporary file's name.
        (np.savez_compressed if compress else np.savez)(fh, **arrays)


def json_bytes(settings: Any, what: str) -> np.ndarray:
    """Encode settings as the ``settings_json`` array: UTF-8 JSON bytes, keys sorted.

    Parameters
    ----------
    settings : dict
        JSON-serialisable settings.
    what : str
        How error messages name the settings (e.g. ``"save_maps: settings"``).

    Returns
    -------
    (n,) uint8 ndarray

    Raises
    ------
    ValueError
        ``settings`` is not a mapping or not JSON-serialisable.
    """
    if not isinstance(settings, Mapping):
        raise ValueError(f"{what} must be a dict, got {type(settings).__name__}")
    try:
        text = json.dumps(dict(settings), sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be JSON-serialisable: {exc}") from exc
    return np.frombuffer(text.encode("utf-8"), dtype=np.uint8).copy()


def header_arrays(fmt: str, version: int, settings: Any, what: str) -> dict[str, np.ndarray]:
    """Return the :data:`HEADER_KEYS` arrays a writer puts first (read by :func:`check_header`).

    Parameters
    ----------
    fmt : str
        The format's name, stored as a unicode scalar.
    version : int
        The format's version, stored as an int64 scalar.
    settings : dict
        Encoded by :func:`json_bytes`.
    what : str
        How error messages name the settings.

    Returns
    -------
    dict of str to ndarray
        ``format``, ``version`` and ``settings_json``, in that order.
    """
    return {
        "format": np.asarray(fmt),
        "version": np.asarray(version, dtype=np.int64),
        "settings_json": json_bytes(settings, what),
    }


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
# Dtype "kinds" for is_plain, NpzReader.check and check_dims: a string of
# numpy kind characters, or UINT8 for exactly uint8. REAL: any integer or
# float type of at most 8 bytes (no bool, complex, longdouble).
REAL = "iuf"
UINT8 = "uint8"


def is_plain(dtype: np.dtype, kinds: str) -> bool:
    """Whether ``dtype`` is a plain scalar type of one of ``kinds`` (or exactly uint8).

    Parameters
    ----------
    dtype : numpy.dtype
        The type to test.
    kinds : str
        numpy kind characters (``"biuf"``, :data:`REAL`, ...), each type at
        most 8 bytes, or :data:`UINT8` for exactly uint8.

    Returns
    -------
    bool
        False for structured and sub-array types whatever their kind.
    """
    if dtype.names is not None or dtype.subdtype is not None:
        return False
    if kinds == UINT8:
        return dtype == np.uint8
    return dtype.kind in kinds and dtype.itemsize <= 8


def _kind_text(kinds: str) -> str:
    return {REAL: "an integer or float type", "iu": "an integer type",
            "biu": "bool (or integers 0/1)", UINT8: "uint8"}.get(kinds, kinds)


@dataclass(frozen=True)
class NpzMember:
    """One array of an ``.npz``, known from its ``.npy`` header alone.

    Parameters
    ----------
    info : zipfile.ZipInfo
        The member's zip entry.
    shape : tuple of int
        The shape its header declares (checked against its size).
    dtype : numpy.dtype
        The dtype its header declares (never an object type).
    """

    info: zipfile.ZipInfo
    shape: tuple[int, ...]
    dtype: np.dtype


def _corrupt(exc: BaseException) -> str:
    return f"truncated or corrupt ({type(exc).__name__}: {exc})"


def _member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, name: str) -> NpzMember:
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
    return NpzMember(info=info, shape=tuple(int(d) for d in shape), dtype=dtype)


class NpzReader:
    """An ``.npz`` opened for checked reading.

    Opening reads every member's ``.npy`` header, not its data, and checks it
    against the member's size, so a loader can check names, dtypes and shapes
    before it allocates anything. Every failure is a ``ValueError`` without
    the file name (:func:`load_npz` adds it).

    Parameters
    ----------
    path : Path
        The file to open; closed again by ``with`` or on a failure to open.

    Attributes
    ----------
    members : dict of str to NpzMember
        Every array, by name (the member name less ``.npy``).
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
            self.members: dict[str, NpzMember] = {}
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

    def __enter__(self) -> NpzReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self._zip.close()

    def check(self, name: str, kinds: str) -> NpzMember:
        """Return member ``name``; ``ValueError`` unless its dtype is of ``kinds``."""
        m = self.members[name]
        if not is_plain(m.dtype, kinds):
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


def load_npz(path: str | os.PathLike, what: str, load: Callable[[NpzReader], _T]) -> _T:
    """Run ``load(npz)`` on the opened file; every ValueError comes back naming the file.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file is, for the message: ``"cannot load {what} {path}: ..."``.
        A message that already begins with ``"{what}: "`` (a
        :class:`~fusion.recording.Recording` check's) loses that prefix
        rather than saying it twice.
    load : callable
        Reads the object from the :class:`NpzReader`.

    Returns
    -------
    object
        What ``load`` returns.

    Raises
    ------
    ValueError
        Any failure to open, check or read the file, naming it.
    """
    path = Path(path)
    try:
        with NpzReader(path) as npz:
            return load(npz)
    except ValueError as exc:
        msg = str(exc).removeprefix(f"{what}: ")
        raise ValueError(f"cannot load {what} {path}: {msg}") from exc


def check_names(npz: NpzReader, fmt: str, allowed: Callable[[str], bool],
                required: tuple[str, ...]) -> None:
    """Refuse missing required arrays and arrays the format does not define.

    Parameters
    ----------
    npz : NpzReader
        The opened file.
    fmt : str
        The format's name, for the message.
    allowed : callable
        Whether an array name is part of the format.
    required : tuple of str
        Names that must be present.

    Raises
    ------
    ValueError
        Naming the missing or the unknown arrays.
    """
    missing = [k for k in required if k not in npz.members]
    if missing:
        raise ValueError(f"missing array(s) {', '.join(map(repr, missing))}")
    extra = [k for k in npz.members if not allowed(k)]
    if extra:
        raise ValueError(
            f"array(s) {', '.join(map(repr, sorted(extra)))} are not part of the {fmt} format"
        )


def check_header(npz: NpzReader, fmt: str, version: int) -> int:
    """Check the ``format`` and ``version`` arrays: format ``fmt``, exactly ``version``.

    Parameters
    ----------
    npz : NpzReader
        The opened file.
    fmt : str
        The format's name (a bytes ``format`` array is read as UTF-8).
    version : int
        The one version this sonarsift reads.

    Returns
    -------
    int
        The file's version.

    Raises
    ------
    ValueError
        Another format, a missing or malformed header, another version.
    """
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
    if m.shape != () or not is_plain(m.dtype, "iu"):
        raise ValueError(f"'version' must be an integer scalar, got {m.dtype} {m.shape}")
    ver = int(npz.read("version"))
    if ver != version:
        newer = " (written by a newer sonarsift)" if ver > version else ""
        raise ValueError(
            f"it is {fmt} version {ver}{newer}; this sonarsift reads version {version} only"
        )
    return ver


def settings_from(npz: NpzReader) -> dict:
    """Decode ``settings_json``: UTF-8 JSON bytes (or a unicode scalar) holding an object.

    Parameters
    ----------
    npz : NpzReader
        The opened file; it must have a ``settings_json`` array.

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        A wrong dtype or shape, text that is not UTF-8 JSON, nesting too deep
        to parse, or JSON that is not an object.
    """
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


def spec_arrays(spec: GridSpec) -> dict[str, np.ndarray]:
    """Return the :data:`SPEC_KEYS` arrays that store a grid (read by :func:`spec_from`).

    Parameters
    ----------
    spec : GridSpec
        The grid.

    Returns
    -------
    dict of str to ndarray
        ``spec_origin`` (2,) and ``spec_resolution`` () float64,
        ``spec_shape`` (2,) int64.
    """
    return {
        "spec_origin": np.asarray(spec.origin, dtype=np.float64),
        "spec_resolution": np.asarray(spec.resolution, dtype=np.float64),
        "spec_shape": np.asarray(spec.shape, dtype=np.int64),
    }


# The grid arrays' dtype kinds and shapes, as spec_from checks them.
SPEC_SCHEMA = {"spec_origin": (REAL, (2,)), "spec_resolution": (REAL, ()),
               "spec_shape": ("iu", (2,))}
SPEC_KEYS = tuple(SPEC_SCHEMA)


def spec_from(npz: NpzReader) -> GridSpec:
    """Read the grid stored by :func:`spec_arrays`, checking dtypes and shapes first.

    Parameters
    ----------
    npz : NpzReader
        The opened file; it must have the :data:`SPEC_KEYS` arrays.

    Returns
    -------
    GridSpec

    Raises
    ------
    ValueError
        Wrong dtypes or shapes, or values :class:`~fusion.types.GridSpec`
        refuses (a grid over the size limit included).
    """
    for key, (kinds, shape) in SPEC_SCHEMA.items():
        m = npz.check(key, kinds)
        if m.shape != shape:
            raise ValueError(f"{key!r} has shape {m.shape}, want {shape}")
    origin, res, shape = (npz.read(k) for k in SPEC_SCHEMA)
    # GridSpec checks the values: finite origin, resolution > 0, shape
    # positive and within the grid-size limit.
    return GridSpec(origin=(origin[0], origin[1]), resolution=res[()],
                    shape=(int(shape[0]), int(shape[1])))


def check_dims(
    npz: NpzReader, schema: Mapping[str, tuple[str, tuple[tuple, ...]]]
) -> dict[str, int]:
    """Check the dtype and shape of each present array of ``schema`` from its header.

    Parameters
    ----------
    npz : NpzReader
        The opened file.
    schema : dict of str to (kinds, patterns)
        Per array, its dtype kinds (as for :func:`is_plain`) and alternative
        shape patterns. A pattern holds ints (fixed sizes) and names
        (lengths that must agree across arrays; ``"S+1"`` is one more than
        ``S``). Arrays of the schema that the file lacks are skipped.

    Returns
    -------
    dict of str to int
        The length each name stands for.

    Raises
    ------
    ValueError
        A wrong dtype or shape, or lengths that do not agree.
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

