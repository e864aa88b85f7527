"""Saved maps: bit-for-bit round trips, corrupt and hostile files, refusals."""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
from _format_helpers import only_files, rewrite_npz

import sonarsift.fusion.npzfile as npzfile
from sonarsift.fusion import GridSpec, load_maps, save_maps
from sonarsift.fusion.mapfile import MAPS_VERSION

# ------------------------------------------------------------ saved maps --


def _layers(spec: GridSpec) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    h, w = spec.shape
    f64 = rng.random((h, w))
    f64[0, 0] = np.nan
    f64[0, 1] = -0.0
    return {
        "bayes_fused": rng.random((h, w), dtype=np.float32),
        "ds_masses": rng.random((h, w, 3), dtype=np.float32),
        "observed": rng.random((h, w)) < 0.5,
        "f64": f64,
        "counts": rng.integers(-5, 5, size=(h, w), dtype=np.int16),
    }


def test_save_load_maps_bit_for_bit(tmp_path):
    spec = GridSpec(origin=(-1.0, 0.125), resolution=0.05, shape=(13, 21))
    layers = _layers(spec)
    settings = {"t_o": 0.6, "sonar": {"aperture": 0.436, "no_echo": "free"}, "seed": 3,
                "scene": "office", "list": [1, 2.5, None]}
    out = save_maps(tmp_path / "maps.npz", spec=spec, layers=layers, settings=settings)
    assert out == tmp_path / "maps.npz"
    got = load_maps(out)
    assert got.spec == spec
    assert got.version == MAPS_VERSION
    assert got.settings == settings
    assert set(got.layers) == set(layers)
    for name, arr in layers.items():
        assert got.layers[name].dtype == arr.dtype, name
        assert got.layers[name].shape == arr.shape, name
        assert got.layers[name].tobytes() == arr.tobytes(), name
    assert only_files(tmp_path) == ["maps.npz"]


def test_save_maps_uncompressed_same_content(tmp_path):
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(4, 5))
    layers = _layers(spec)
    save_maps(tmp_path / "a.npz", spec=spec, layers=layers, settings={}, compress=False)
    got = load_maps(tmp_path / "a.npz")
    assert all(got.layers[k].tobytes() == v.tobytes() for k, v in layers.items())


def _saved(tmp_path) -> Path:
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(8, 9))
    return save_maps(tmp_path / "maps.npz", spec=spec, layers=_layers(spec), settings={"a": 1})


@pytest.mark.parametrize("keep", [0.3, 0.9, 0.999])
def test_load_maps_truncated(tmp_path, keep):
    path = _saved(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ValueError, match=r"maps\.npz"):
        load_maps(path)


def test_load_maps_corrupt_bytes(tmp_path):
    path = _saved(tmp_path)
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 16] = bytes(16)
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"maps\.npz"):
        load_maps(path)


def test_load_maps_pickled_object_refused(tmp_path):
    path = _saved(tmp_path)
    evil = np.empty(1, dtype=object)
    evil[0] = {"pickled": True}
    rewrite_npz(path, **{"layer.evil": evil})
    with pytest.raises(ValueError, match="pickle"):
        load_maps(path)
    path.write_bytes(pickle.dumps({"not": "npz"}))
    with pytest.raises(ValueError, match="pickle"):
        load_maps(path)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"version": np.asarray(2)}, "version 2"),
        ({"version": np.asarray(0)}, "version 0"),
        ({"format": np.asarray("someone-else")}, "not a sonarsift-maps file"),
        ({"settings_json": np.frombuffer(b"{bad json", np.uint8)}, "settings_json"),
        ({"spec_shape": np.asarray([8, 10])}, "layer"),
    ],
)
def test_load_maps_wrong_header(tmp_path, changes, message):
    path = _saved(tmp_path)
    rewrite_npz(path, **changes)
    with pytest.raises(ValueError, match=message):
        load_maps(path)


def test_load_maps_other_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_maps(tmp_path / "none.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(ValueError, match=r"not an \.npz"):
        load_maps(tmp_path / "text.npz")
    with zipfile.ZipFile(tmp_path / "empty.npz", "w"):
        pass
    with pytest.raises(ValueError, match="not a sonarsift-maps file"):
        load_maps(tmp_path / "empty.npz")


@pytest.mark.parametrize(
    ("layers", "settings", "message"),
    [
        ({"x": np.zeros((3, 3))}, {}, "shape"),
        ({"x": np.array([[{}] * 4] * 4, dtype=object)}, {}, "dtype"),
        ({"bad name": np.zeros((4, 4))}, {}, "names"),
        ({}, {}, "non-empty"),
        ({"x": np.zeros((4, 4))}, {"f": object()}, "JSON"),
        ({"x": np.zeros((4, 4))}, ["not", "a", "dict"], "dict"),
    ],
)
def test_save_maps_bad_input(tmp_path, layers, settings, message):
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 4))
    with pytest.raises(ValueError, match=message):
        save_maps(tmp_path / "m.npz", spec=spec, layers=layers, settings=settings)
    assert only_files(tmp_path) == []


def test_save_maps_failure_mid_write_keeps_old_file(tmp_path, monkeypatch):
    path = _saved(tmp_path)
    before = path.read_bytes()

    def half_then_crash(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise KeyboardInterrupt  # a crash, not just an exception

    monkeypatch.setattr(npzfile.np, "savez_compressed", half_then_crash)
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(8, 9))
    with pytest.raises(KeyboardInterrupt):
        save_maps(path, spec=spec, layers={"z": np.zeros((8, 9))}, settings={})
    assert path.read_bytes() == before
    assert only_files(tmp_path) == ["maps.npz"]
