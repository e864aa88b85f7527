"""nav2 ``map_server`` maps in and out: a PGM image (or PNG, ...) and its YAML.

:func:`export_nav2` writes a probability grid as ``stem.pgm`` +
``stem.yaml``, which ROS 2 navigation's ``map_server`` reads;
:func:`import_nav2` reads such a map back into a probability grid and its
:class:`~fusion.types.GridSpec`. The layout and the pixel rules are in
``docs/formats.md``.

Both files are written together through :func:`fusion.atomic.atomic_write_many`
(temporary files, then renamed into place), so an error leaves the old map
or the new one. Nothing is read unbounded: the YAML's size is checked before
it is parsed, and an image's size comes from its header and is checked
against the :class:`~fusion.types.GridSpec` size limit before its pixels are
read. Every failure to read is a ``ValueError`` naming the YAML or the image.
"""

from __future__ import annotations

import math
import os
import stat
import warnings
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import yaml

from .atomic import atomic_write_many
from .shortrepr import short_repr
from .types import GridSpec

__all__ = ["NAV2_MODES", "export_nav2", "import_nav2"]

# map_server's image modes, as export_nav2 and import_nav2 take them.
NAV2_MODES = ("trinary", "scale", "raw")
# Trinary pixel values written by nav2's map_saver (and ROS 1's).
_PIX_OCCUPIED, _PIX_FREE, _PIX_UNKNOWN = 0, 254, 205
# Thresholds map_saver writes for a trinary map whatever the user asked for
# (current nav2 releases, as ROS 1 always did): the pixels are fixed, so the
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
        map_server (as current nav2 releases write it). ``"scale"``: pixel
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
        raise ValueError(f"{where}: {field} {short_repr(value)} is not a number") from exc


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
        raise ValueError(f"{where}: mode must be one of {NAV2_MODES}, got {short_repr(mode)}")
    res = _yaml_number(doc["resolution"], "resolution", where)
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"{where}: resolution must be > 0, got {short_repr(doc['resolution'])}")
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise ValueError(f"{where}: origin must be [x, y, yaw], got {short_repr(origin)}")
    ox, oy, yaw = (_yaml_number(v, "origin", where) for v in origin)
    if not all(math.isfinite(v) for v in (ox, oy, yaw)):
        raise ValueError(f"{where}: origin must be finite, got {short_repr(origin)}")
    if abs(yaw) > _YAW_TOL:
        raise ValueError(
            f"{where}: origin yaw {yaw} is not supported (grids here are axis-aligned); "
            "rotate the map image and set yaw to 0"
        )
    negate = doc["negate"]
    if not isinstance(negate, (int, float)) or negate not in (0, 1):
        raise ValueError(f"{where}: negate must be 0 or 1, got {short_repr(negate)}")
    t_o, t_f = _check_thresholds(doc["occupied_thresh"], doc["free_thresh"], where)
    image = doc["image"]
    if not isinstance(image, str) or not image or "\0" in image:
        raise ValueError(f"{where}: image must be a file name, got {short_repr(image)}")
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
