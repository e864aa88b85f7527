"""Saved maps: every layer of a mapping run, its grid and its settings, in one ``.npz``.

:func:`save_maps` writes the layers with their :class:`~fusion.types.GridSpec`
and the settings that made them into a versioned ``.npz``
(:mod:`fusion.npzfile`: written atomically, never pickled); :func:`load_maps`
reads one back as :class:`SavedMaps`, checking every array's dtype and shape
from its header before any layer is read. The layout is in
``docs/formats.md``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .npzfile import (
    HEADER_KEYS,
    SPEC_KEYS,
    NpzReader,
    check_header,
    check_names,
    header_arrays,
    is_plain,
    load_npz,
    settings_from,
    spec_arrays,
    spec_from,
    write_npz_atomic,
)
from .shortrepr import short_repr
from .types import GridSpec

__all__ = ["MAPS_FORMAT", "MAPS_VERSION", "SavedMaps", "load_maps", "save_maps"]

# The header's format name and version (docs/formats.md).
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
_MAPS_HEADER = (*HEADER_KEYS, *SPEC_KEYS)


def _check_name(name: Any, what: str) -> str:
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise ValueError(f"{what} names must be non-empty and use only ASCII letters, digits, _ "
                         f"and -; got {short_repr(name)}")
    return name


def _check_layer_dtype(dtype: np.dtype, name: str, what: str) -> None:
    if not is_plain(dtype, _LAYER_KINDS):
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
        **header_arrays(MAPS_FORMAT, MAPS_VERSION, settings, "save_maps: settings"),
        **spec_arrays(spec),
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
    write_npz_atomic(path, arrays, compress=compress)
    return path


def _load_maps(npz: NpzReader) -> SavedMaps:
    version = check_header(npz, MAPS_FORMAT, MAPS_VERSION)
    check_names(npz, MAPS_FORMAT, lambda k: k in _MAPS_HEADER or k.startswith(_LAYER_PREFIX),
                _MAPS_HEADER)
    names = [k for k in npz.members if k.startswith(_LAYER_PREFIX)]
    if not names:
        raise ValueError("holds no layer ('layer.NAME' arrays)")
    for key in names:  # everything checked from the headers before any layer is read
        name = _check_name(key[len(_LAYER_PREFIX):], "layer")
        _check_layer_dtype(npz.members[key].dtype, name, "layer")
    spec = spec_from(npz)
    for key in names:
        shape = npz.members[key].shape
        if shape[:2] != spec.shape:
            raise ValueError(f"layer {key[len(_LAYER_PREFIX):]!r} has shape {shape}, "
                             f"grid is {spec.shape}")
    settings = settings_from(npz)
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
    return load_npz(path, "saved maps", _load_maps)

