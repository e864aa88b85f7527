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
"""

from __future__ import annotations

import json
import math
import os
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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


def _read_npz(path: str | os.PathLike, what: str) -> dict[str, np.ndarray]:
    """Every array of an ``.npz``, read without pickle; any failure -> ValueError."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} file {path} does not exist")
    with path.open("rb") as fh:
        magic = fh.read(4)
    if magic[:2] != b"PK":
        # np.load would call anything that is neither npz nor npy "pickled data".
        kind = "a pickle" if magic[:1] == b"\x80" else "not an .npz (zip) archive"
        raise ValueError(f"cannot read {what} file {path}: it is {kind}")
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except ValueError as exc:
        msg = str(exc)
        if "pickle" in msg.lower():
            msg = "it contains pickled Python objects, which are never loaded (allow_pickle=False)"
        raise ValueError(f"cannot read {what} file {path}: {msg}") from exc
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, KeyError) as exc:
        raise ValueError(
            f"cannot read {what} file {path}: truncated or corrupt ({type(exc).__name__}: {exc})"
        ) from exc


def _check_header(arrays: Mapping[str, np.ndarray], path, fmt: str, version: int) -> int:
    what = f"{path}"
    if "format" not in arrays or "version" not in arrays:
        raise ValueError(f"{what} is not a {fmt} file (no 'format'/'version' arrays)")
    name = arrays["format"]
    text = name.item() if name.shape == () and name.dtype.kind in "US" else None
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    if text != fmt:
        raise ValueError(f"{what} is not a {fmt} file (format {name!r})")
    ver = arrays["version"]
    if ver.dtype.kind not in "iu" or ver.shape != ():
        raise ValueError(f"{what}: 'version' must be an integer scalar, got {ver.dtype}")
    ver = int(ver)
    if ver != version:
        newer = " (written by a newer sonarsift)" if ver > version else ""
        raise ValueError(
            f"{what} is {fmt} version {ver}{newer}; this sonarsift reads version {version} only"
        )
    return ver


def _settings_from(arrays: Mapping[str, np.ndarray], path, *, required: bool = True) -> dict:
    raw = arrays.get("settings_json")
    if raw is None:
        if not required:
            return {}
        raise ValueError(f"{path}: missing array 'settings_json'")
    try:
        if raw.dtype == np.uint8:
            text = raw.tobytes().decode("utf-8")
        elif raw.dtype.kind == "U" and raw.shape == ():
            text = str(raw)
        else:
            raise ValueError(f"dtype {raw.dtype}, want uint8 bytes")
        settings = json.loads(text)
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{path}: 'settings_json' is not valid UTF-8 JSON ({exc})") from exc
    if not isinstance(settings, dict):
        raise ValueError(f"{path}: 'settings_json' must hold a JSON object")
    return settings


def _spec_arrays(spec: GridSpec) -> dict[str, np.ndarray]:
    return {
        "spec_origin": np.asarray(spec.origin, dtype=np.float64),
        "spec_resolution": np.asarray(spec.resolution, dtype=np.float64),
        "spec_shape": np.asarray(spec.shape, dtype=np.int64),
    }


def _spec_from(arrays: Mapping[str, np.ndarray], path) -> GridSpec:
    for key in ("spec_origin", "spec_resolution", "spec_shape"):
        if key not in arrays:
            raise ValueError(f"{path}: missing array {key!r}")
    origin, res, shape = arrays["spec_origin"], arrays["spec_resolution"], arrays["spec_shape"]
    if origin.shape != (2,) or res.shape != () or shape.shape != (2,) or shape.dtype.kind != "i":
        raise ValueError(f"{path}: malformed grid spec arrays")
    return GridSpec(
        origin=(float(origin[0]), float(origin[1])),
        resolution=float(res),
        shape=(int(shape[0]), int(shape[1])),
    )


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
    except (TypeError, ValueError) as exc:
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
            raise ValueError("malformed PGM header")
        out.append(int(data[start:pos]))
    return out, pos


def _read_pgm(data: bytes) -> tuple[np.ndarray, int]:
    """Decode a P5 (binary) or P2 (ASCII) PGM; returns (image (H, W) int, maxval)."""
    magic = data[:2]
    (width, height, maxval), pos = _pgm_tokens(data, 2, 3)
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise ValueError(f"bad PGM header: {width}x{height}, maxval {maxval}")
    if magic == b"P5":
        pos += 1  # exactly one whitespace byte ends the header
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        need = width * height * dtype.itemsize
        raster = data[pos : pos + need]
        if len(raster) < need:
            raise ValueError(f"PGM raster truncated: {len(raster)} of {need} bytes")
        img = np.frombuffer(raster, dtype=dtype).reshape(height, width).astype(np.int64)
    else:
        vals, _ = _pgm_tokens(data, pos, width * height) if data[pos:].strip() else ([], pos)
        if len(vals) < width * height:
            raise ValueError("PGM raster truncated")
        img = np.asarray(vals, dtype=np.int64).reshape(height, width)
    if img.max(initial=0) > maxval:
        raise ValueError(f"PGM has pixel values above its maxval {maxval}")
    return img, maxval


def _read_image(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Grey shade in [0, 1] per pixel (top row first) and an opacity mask or None."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"cannot read map image {path}: {exc}") from exc
    if data[:2] in (b"P5", b"P2"):
        try:
            img, maxval = _read_pgm(data)
        except ValueError as exc:
            raise ValueError(f"map image {path} is not a valid PGM: {exc}") from exc
        return img / float(maxval), None
    import cv2  # only for non-PGM images (PNG, BMP, ...), as map_server reads them too

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(
            f"map image {path} is neither a PGM (P5/P2) nor an image OpenCV can decode"
        )
    top = 65535.0 if img.dtype == np.uint16 else 255.0
    if img.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"map image {path} has unsupported pixel type {img.dtype}")
    alpha = None
    if img.ndim == 3:
        if img.shape[2] in (2, 4):
            alpha = img[..., -1] == int(top)
            img = img[..., :-1]
        # Colour maps: the mean of the colour channels, as map_server does.
        img = img.mean(axis=2)
    return img / top, alpha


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
        Missing or malformed fields, a resolution ≤ 0, thresholds out of
        order, an unreadable image, or an origin yaw ≠ 0 (a rotated map does
        not fit an axis-aligned :class:`GridSpec`; rotate the map instead).
    """
    yaml_path = Path(yaml_path)
    try:
        doc = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"cannot read map YAML {yaml_path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise ValueError(f"map YAML {yaml_path} is not valid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise ValueError(f"map YAML {yaml_path} must be a mapping of fields")
    required = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
    missing = [key for key in required if key not in doc]
    if missing:
        raise ValueError(f"map YAML {yaml_path} lacks required field(s): {', '.join(missing)}")
    where = f"map YAML {yaml_path}"
    mode = doc.get("mode", "trinary")
    if mode not in NAV2_MODES:
        raise ValueError(f"{where}: mode must be one of {NAV2_MODES}, got {mode!r}")
    try:
        res = float(doc["resolution"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: resolution {doc['resolution']!r} is not a number") from exc
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"{where}: resolution must be > 0, got {doc['resolution']!r}")
    origin = doc["origin"]
    try:
        ox, oy, yaw = (float(v) for v in origin)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: origin must be [x, y, yaw], got {origin!r}") from exc
    if not all(math.isfinite(v) for v in (ox, oy, yaw)):
        raise ValueError(f"{where}: origin must be finite, got {origin!r}")
    if abs(yaw) > _YAW_TOL:
        raise ValueError(
            f"{where}: origin yaw {yaw} is not supported (grids here are axis-aligned); "
            "rotate the map image and set yaw to 0"
        )
    negate = doc["negate"]
    if negate not in (0, 1, True, False):
        raise ValueError(f"{where}: negate must be 0 or 1, got {negate!r}")
    t_o, t_f = _check_thresholds(doc["occupied_thresh"], doc["free_thresh"], where)
    image = doc["image"]
    if not isinstance(image, str) or not image:
        raise ValueError(f"{where}: image must be a file name, got {image!r}")
    img_path = Path(image)
    if not img_path.is_absolute():
        img_path = yaml_path.parent / img_path
    shade, opaque = _read_image(img_path)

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
    spec = GridSpec(origin=(ox, oy), resolution=res, shape=prob.shape)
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


def _check_name(name: Any, what: str) -> str:
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-" for c in name):
        raise ValueError(f"{what} names must be non-empty and use only letters, digits, _ and -; "
                         f"got {name!r}")
    return name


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
        letters, digits, ``_`` and ``-``; arrays are numeric or bool, with
        leading shape ``spec.shape``; saved bit for bit.
    settings : dict
        JSON-serialisable settings that produced the maps.
    compress : bool, default True
        Deflate the arrays (lossless).

    Returns
    -------
    Path
        ``path``. The file appears only complete (temporary file + rename).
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
        if arr.dtype.kind not in "biuf":
            raise ValueError(f"save_maps: layer {name!r} has dtype {arr.dtype}, not numeric/bool")
        if arr.shape[:2] != spec.shape:
            raise ValueError(
                f"save_maps: layer {name!r} has shape {arr.shape}, want leading {spec.shape}"
            )
        arrays[_LAYER_PREFIX + name] = arr
    _write_npz_atomic(path, arrays, compress=compress)
    return path


def load_maps(path: str | os.PathLike) -> SavedMaps:
    """Load a file written by :func:`save_maps`.

    Raises
    ------
    ValueError
        The file is missing, truncated or corrupt, holds pickled objects, is
        another format, or another format version.
    """
    arrays = _read_npz(path, "saved-maps")
    version = _check_header(arrays, path, MAPS_FORMAT, MAPS_VERSION)
    spec = _spec_from(arrays, path)
    settings = _settings_from(arrays, path)
    layers = {k[len(_LAYER_PREFIX) :]: v for k, v in arrays.items() if k.startswith(_LAYER_PREFIX)}
    for name, arr in layers.items():
        if arr.shape[:2] != spec.shape:
            raise ValueError(f"{path}: layer {name!r} has shape {arr.shape}, grid is {spec.shape}")
    return SavedMaps(spec=spec, layers=layers, settings=settings, version=version)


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


def _group(arrays: Mapping[str, np.ndarray], keys: tuple[str, ...], path) -> bool:
    """Whether a group of arrays is present; a partial group is an error."""
    present = [k for k in keys if k in arrays]
    if present and len(present) != len(keys):
        missing = [k for k in keys if k not in arrays]
        raise ValueError(f"{path}: has {present[0]!r} but lacks {', '.join(missing)}")
    return bool(present)


def _num(arrays, key: str, shape_tail: tuple[int, ...], path, n: int | None = None) -> np.ndarray:
    arr = arrays[key]
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"{path}: {key!r} has dtype {arr.dtype}, want a number type")
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = ("N", *shape_tail)
        raise ValueError(f"{path}: {key!r} has shape {arr.shape}, want {want}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{path}: {key!r} has {arr.shape[0]} rows, mismatched length (want {n})")
    return arr.astype(np.float64, copy=False) if arr.dtype.kind == "f" else arr


def _split(offsets: np.ndarray, key: str, count: int, total: int, path) -> np.ndarray:
    if offsets.dtype.kind not in "iu" or offsets.shape != (count + 1,):
        raise ValueError(
            f"{path}: {key!r} must be {count + 1} integers (one more than the number of "
            f"events), got {offsets.dtype} {offsets.shape}: mismatched lengths"
        )
    offsets = offsets.astype(np.int64)
    if offsets[0] != 0 or offsets[-1] != total or np.any(np.diff(offsets) < 0):
        raise ValueError(
            f"{path}: {key!r} must rise from 0 to {total} (the flat arrays' length), "
            f"got {offsets[0]}..{offsets[-1]}: mismatched lengths"
        )
    return offsets


def load_recording(path: str | os.PathLike) -> Recording:
    """Load a recording written by :func:`save_recording` (or by hand, see docs/formats.md).

    Raises
    ------
    ValueError
        Missing/truncated/corrupt file, pickled objects, wrong format or
        version, missing arrays, mismatched lengths, non-monotonic timestamps,
        NaN poses.
    """
    arrays = _read_npz(path, "recording")
    _check_header(arrays, path, RECORDING_FORMAT, RECORDING_VERSION)
    settings = _settings_from(arrays, path, required=False)
    if "poses" not in arrays:
        raise ValueError(f"{path}: missing array 'poses'")
    poses = _num(arrays, "poses", (4,), path).astype(np.float64)

    scans: list[SonarScan] = []
    if _group(arrays, _SCAN_KEYS, path):
        t = _num(arrays, "scan_time", (), path)
        s = t.shape[0]
        aperture = _num(arrays, "scan_aperture", (), path, s)
        rmin = _num(arrays, "scan_min_range", (), path, s)
        rmax = _num(arrays, "scan_max_range", (), path, s)
        ranges = _num(arrays, "scan_ranges", (), path)
        n = ranges.shape[0]
        tpose = _num(arrays, "scan_poses", (3,), path, n)
        no_echo = arrays["scan_no_echo"]
        if no_echo.shape != (n,) or no_echo.dtype.kind not in "biu":
            raise ValueError(f"{path}: 'scan_no_echo' must be ({n},) bool, got "
                             f"{no_echo.dtype} {no_echo.shape}: mismatched lengths")
        off = _split(arrays["scan_offsets"], "scan_offsets", s, n, path)
        _check_times(t, "scan")
        for i in range(s):
            a, b = off[i], off[i + 1]
            scans.append(SonarScan(ranges=ranges[a:b], poses=tpose[a:b], aperture=aperture[i],
                                   min_range=rmin[i], max_range=rmax[i],
                                   no_echo=no_echo[a:b].astype(bool), time=t[i]))

    landmarks: list[Landmarks] = []
    if _group(arrays, _LANDMARK_KEYS, path):
        t = _num(arrays, "landmark_time", (), path)
        s = t.shape[0]
        cam = _num(arrays, "landmark_camera", (3,), path, s)
        pts = _num(arrays, "landmark_points", (3,), path)
        cov = _num(arrays, "landmark_cov", (3, 3), path, pts.shape[0])
        off = _split(arrays["landmark_offsets"], "landmark_offsets", s, pts.shape[0], path)
        _check_times(t, "landmark")
        for i in range(s):
            a, b = off[i], off[i + 1]
            landmarks.append(Landmarks(points=pts[a:b], cov=cov[a:b], camera=cam[i], time=t[i]))

    frames: list[StereoFrame] = []
    if _group(arrays, _FRAME_KEYS, path):
        t = _num(arrays, "frame_time", (), path)
        f = t.shape[0]
        intr = _num(arrays, "frame_intrinsics", (4,), path, f)
        base = _num(arrays, "frame_baseline", (), path, f)
        lpose = _num(arrays, "frame_left_pose", (4, 4), path, f)
        rpose = _num(arrays, "frame_right_pose", (4, 4), path, f)
        left, right = arrays["frame_left"], arrays["frame_right"]
        for key, img in (("frame_left", left), ("frame_right", right)):
            if img.dtype != np.uint8 or img.ndim not in (3, 4) or img.shape[0] != f:
                raise ValueError(f"{path}: {key!r} must be ({f}, H, W[, 3]) uint8, got "
                                 f"{img.dtype} {img.shape}: mismatched lengths")
        if left.shape != right.shape:
            raise ValueError(f"{path}: frame_left {left.shape} != frame_right {right.shape}")
        _check_times(t, "frame")
        for i in range(f):
            frames.append(StereoFrame(left=left[i], right=right[i], intrinsics=tuple(intr[i]),
                                      baseline=float(base[i]), left_pose=lpose[i],
                                      right_pose=rpose[i], time=t[i]))
    return Recording(scans=scans, landmarks=landmarks, frames=frames, poses=poses,
                     settings=settings)


def replay(rec: Recording, spec: GridSpec, *, stereo_from_frames: bool = False,
           **mapper_kwargs: Any):
    """Rebuild the maps of a recording: feed its events to a fresh :class:`fusion.Mapper`.

    Events are applied in timestamp order; at equal timestamps a scan goes
    before landmarks (and each stream keeps its recorded order: a stable
    sort), which is what the live loop does (``add_scan`` then
    ``add_landmarks`` in each step), so replay reproduces live maps bit for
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
    **mapper_kwargs
        Passed to ``Mapper(spec, **mapper_kwargs)`` (``sonar_model``,
        ``stereo_config``, ``t_o``).

    Returns
    -------
    fusion.Mapper
        The mapper after every event.
    """
    from .mapper import Mapper  # fusion-core's module; imported here, not at load time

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
    events.sort(key=lambda ev: (ev[0], ev[1]))
    mapper = Mapper(spec, **mapper_kwargs)
    for _, kind, i in events:
        if kind == 0:
            mapper.add_scan(rec.scans[i])
        elif stereo_from_frames:
            mapper.add_stereo(rec.frames[i])
        else:
            mapper.add_landmarks(rec.landmarks[i])
    return mapper
