"""nav2 map files, saved maps and recordings: round trips, hand-written files, refusals."""

from __future__ import annotations

import os
import pickle
import sys
import types
import zipfile
from pathlib import Path

import numpy as np
import pytest

import sonarsift.fusion.io as fio
from sonarsift.fusion import (
    GridSpec,
    Landmarks,
    Recording,
    SonarScan,
    StereoFrame,
    export_nav2,
    import_nav2,
    load_maps,
    load_recording,
    replay,
    save_maps,
    save_recording,
)

# ----------------------------------------------------------------- helpers --


def classes(p: np.ndarray, t_o: float, t_f: float) -> np.ndarray:
    """map_server's classes from a probability: 1 occupied, -1 free, 0 between (NaN -> 0)."""
    p = np.where(np.isnan(p), 0.5, p)
    return np.where(p > t_o, 1, np.where(p < t_f, -1, 0))


def random_prob(rng: np.random.Generator, shape, t_o=0.65, t_f=0.25) -> np.ndarray:
    p = rng.random(shape)
    # Values right at and next to the thresholds, where rounding to a grey
    # level could change the class.
    edge = np.array([t_o, t_o + 1e-4, t_o - 1e-4, t_f, t_f + 1e-4, t_f - 1e-4, 0.0, 1.0, 0.5])
    flat = p.reshape(-1)
    flat[: edge.size] = edge
    flat[rng.random(flat.size) < 0.1] = np.nan
    return p


def only_files(folder: Path) -> list[str]:
    return sorted(os.listdir(folder))


# ------------------------------------------------------------- nav2 maps --


@pytest.mark.parametrize(
    ("mode", "negate", "level"),
    [("trinary", False, None), ("trinary", True, None), ("scale", False, 1 / 255),
     ("scale", True, 1 / 255), ("raw", False, 1 / 100)],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_nav2_round_trip_keeps_classes_and_grey_levels(tmp_path, mode, negate, level, seed):
    rng = np.random.default_rng(seed)
    spec = GridSpec(origin=(-3.25, 1.5), resolution=0.05, shape=(17, 23))
    p = random_prob(rng, spec.shape)
    pgm, yml = export_nav2(p, spec, tmp_path / "m", mode=mode, negate=negate)
    assert pgm == tmp_path / "m.pgm"
    assert yml == tmp_path / "m.yaml"
    back, spec2 = import_nav2(yml)
    assert spec2 == spec
    assert back.dtype == np.float32
    assert back.shape == spec.shape
    np.testing.assert_array_equal(classes(back, 0.65, 0.25), classes(p, 0.65, 0.25))
    known = ~np.isnan(p)
    if level is None:  # trinary keeps classes only: 1 / 0 / ½
        want = np.where(classes(p, 0.65, 0.25) > 0, 1.0, np.where(classes(p, 0.65, 0.25) < 0,
                                                                   0.0, 0.5))
        np.testing.assert_array_equal(back, want)
    else:
        assert np.max(np.abs(back[known] - p[known])) <= level + 1e-6
        # unknown reads back as ½, within one grey level
        assert np.max(np.abs(back[~known] - 0.5)) <= level + 1e-6
    assert only_files(tmp_path) == ["m.pgm", "m.yaml"]


def test_nav2_known_mask_marks_unknown(tmp_path):
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(2, 2))
    p = np.array([[0.0, 1.0], [0.0, 1.0]])
    known = np.array([[True, True], [False, False]])
    _, yml = export_nav2(p, spec, tmp_path / "k", known=known)
    back, _ = import_nav2(yml)
    np.testing.assert_array_equal(back, [[0.0, 1.0], [0.5, 0.5]])


def test_nav2_export_bytes_match_documented_layout(tmp_path):
    # Row 0 of our grid is the smallest y: it must be the image's *last* row.
    spec = GridSpec(origin=(1.0, -2.0), resolution=0.25, shape=(2, 3))
    p = np.array([[1.0, 0.0, np.nan],     # y in [-2.0, -1.75): bottom image row
                  [0.0, 0.9, 0.1]])       # top image row
    pgm, yml = export_nav2(p, spec, tmp_path / "doc")
    assert pgm.read_bytes() == b"P5\n3 2\n255\n" + bytes([254, 0, 254, 0, 254, 205])
    import yaml

    doc = yaml.safe_load(yml.read_text())
    assert doc == {"image": "doc.pgm", "mode": "trinary", "resolution": 0.25,
                   "origin": [1.0, -2.0, 0.0], "negate": 0,
                   "occupied_thresh": 0.65, "free_thresh": 0.196}


def test_nav2_scale_and_raw_pixels_by_hand(tmp_path):
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(1, 4))
    p = np.array([[0.0, 0.2, 0.8, 1.0]])
    pgm, _ = export_nav2(p, spec, tmp_path / "s", mode="scale")
    # round(255 * (1 - p)): 255, 204, 51, 0
    assert pgm.read_bytes()[-4:] == bytes([255, 204, 51, 0])
    pgm, _ = export_nav2(p, spec, tmp_path / "n", mode="scale", negate=True)
    assert pgm.read_bytes()[-4:] == bytes([0, 51, 204, 255])
    pgm, _ = export_nav2(p, spec, tmp_path / "r", mode="raw")
    assert pgm.read_bytes()[-4:] == bytes([0, 20, 80, 100])


def _write_map(folder: Path, pgm: bytes, **fields) -> Path:
    doc = {"image": "hand.pgm", "resolution": 0.5, "origin": [2.0, 3.0, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    doc.update(fields)
    (folder / "hand.pgm").write_bytes(pgm)
    lines = [f"{k}: {v}" for k, v in doc.items() if v is not None]
    (folder / "hand.yaml").write_text("\n".join(lines) + "\n")
    return folder / "hand.yaml"


def test_import_hand_written_trinary_map(tmp_path):
    # A 3 x 2 map written byte by byte per map_server's documented layout:
    # top image row first; 0 occupied, 254 free, 205 unknown; origin at the
    # lower-left corner of the bottom-left pixel.
    raster = bytes([0, 254, 205,      # top image row: y in [3.5, 4.0)
                    254, 254, 0])     # bottom image row: y in [3.0, 3.5), our row 0
    pgm = b"P5\n# written by hand\n3 2\n255\n" + raster
    yml = _write_map(tmp_path, pgm)
    prob, spec = import_nav2(yml)
    assert spec == GridSpec(origin=(2.0, 3.0), resolution=0.5, shape=(2, 3))
    np.testing.assert_array_equal(prob, [[0.0, 0.0, 1.0], [1.0, 0.0, 0.5]])
    # The occupied pixel in the bottom-right corner sits at world (3.25, 3.25).
    r, c = spec.world_to_cell(3.25, 3.25)
    assert prob[r, c] == 1.0
    # The top-left pixel covers world x in [2.0, 2.5), y in [3.5, 4.0).
    r, c = spec.world_to_cell(2.1, 3.9)
    assert prob[r, c] == 1.0


def test_import_hand_written_ascii_negated_and_grey(tmp_path):
    # P2 (ASCII) with comments, negate: white = occupied. Grey levels: occ
    # = pixel/255 -> 0.8 occupied, 0.1 free, 0.4 unknown.
    pgm = b"P2\n# comment\n2 2\n# another\n255\n204 26\n102 255\n"
    yml = _write_map(tmp_path, pgm, negate=1, free_thresh=0.25)
    prob, _ = import_nav2(yml)
    np.testing.assert_array_equal(prob, [[0.5, 1.0], [1.0, 0.0]])
    # Scale mode keeps occ itself.
    yml = _write_map(tmp_path, pgm, negate=1, free_thresh=0.25, mode="scale")
    prob, _ = import_nav2(yml)
    np.testing.assert_allclose(prob, np.array([[102, 255], [204, 26]]) / 255, atol=1e-7)


def test_import_follows_map_server_thresholds_literally(tmp_path):
    # Grey 205 gives occ = 50/255 = 0.196: unknown with ROS's 0.196, *free*
    # with free_thresh 0.25 -- what map_server does, and why our trinary
    # export writes 0.196.
    pgm = b"P5\n1 1\n255\n" + bytes([205])
    prob, _ = import_nav2(_write_map(tmp_path, pgm, free_thresh=0.196))
    assert prob[0, 0] == 0.5
    prob, _ = import_nav2(_write_map(tmp_path, pgm, free_thresh=0.25))
    assert prob[0, 0] == 0.0


def test_import_raw_and_16bit(tmp_path):
    pgm = b"P5\n3 1\n255\n" + bytes([0, 37, 101])
    prob, _ = import_nav2(_write_map(tmp_path, pgm, mode="raw"))
    np.testing.assert_allclose(prob, [[0.0, 0.37, 0.5]], atol=1e-7)
    # maxval > 255: two big-endian bytes per pixel; shade = value / maxval.
    pgm = b"P5\n2 1\n65535\n" + np.array([0, 65535], ">u2").tobytes()
    prob, _ = import_nav2(_write_map(tmp_path, pgm))
    np.testing.assert_array_equal(prob, [[1.0, 0.0]])


def test_import_png_and_absolute_image_path(tmp_path):
    cv2 = pytest.importorskip("cv2")
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(3, 4))
    rng = np.random.default_rng(3)
    p = rng.random(spec.shape)
    pgm, yml = export_nav2(p, spec, tmp_path / "a", mode="scale")
    img = np.frombuffer(pgm.read_bytes()[-12:], np.uint8).reshape(3, 4)
    png = tmp_path / "sub" / "a.png"
    png.parent.mkdir()
    assert cv2.imwrite(str(png), img)
    text = yml.read_text().replace("image: a.pgm", f"image: {png}")
    (tmp_path / "b.yaml").write_text(text)
    got, spec2 = import_nav2(tmp_path / "b.yaml")
    want, _ = import_nav2(yml)
    np.testing.assert_array_equal(got, want)
    assert spec2 == spec


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"resolution": None}, "resolution"),
        ({"origin": None}, "origin"),
        ({"image": None}, "image"),
        ({"negate": None}, "negate"),
        ({"free_thresh": None}, "free_thresh"),
        ({"occupied_thresh": None}, "occupied_thresh"),
        ({"resolution": 0}, "resolution must be > 0"),
        ({"resolution": -0.05}, "resolution must be > 0"),
        ({"resolution": "abc"}, "resolution"),
        ({"free_thresh": 0.7}, "free_thresh < occupied_thresh"),
        ({"occupied_thresh": 1.5}, "occupied_thresh"),
        ({"origin": "[0.0, 0.0, 0.5]"}, "yaw"),
        ({"origin": "[0.0, 0.0]"}, "origin"),
        ({"mode": "fancy"}, "mode"),
        ({"negate": 3}, "negate"),
        ({"image": "missing.pgm"}, "missing.pgm"),
    ],
)
def test_import_bad_yaml(tmp_path, change, message):
    pgm = b"P5\n1 1\n255\n" + bytes([0])
    yml = _write_map(tmp_path, pgm, **change)
    with pytest.raises(ValueError, match=message):
        import_nav2(yml)


@pytest.mark.parametrize(
    "content",
    [b"not an image at all", b"P5\n3 2\n255\n" + bytes(4), b"P5\n3\n", b"P2\n2 1\n255\n1\n",
     b"P5\n1 1\n100\n" + bytes([200])],
)
def test_import_bad_image(tmp_path, content):
    yml = _write_map(tmp_path, content)
    with pytest.raises(ValueError, match=r"hand\.pgm"):
        import_nav2(yml)


def test_import_not_yaml(tmp_path):
    (tmp_path / "x.yaml").write_text("image: [unclosed\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        import_nav2(tmp_path / "x.yaml")
    (tmp_path / "y.yaml").write_text("- just\n- a list\n")
    with pytest.raises(ValueError, match="mapping"):
        import_nav2(tmp_path / "y.yaml")


@pytest.mark.parametrize(
    ("prob", "kwargs", "message"),
    [
        (np.zeros((3, 3)), {}, "shape"),
        (np.full((2, 3), 1.5), {}, r"\[0, 1\]"),
        (np.full((2, 3), np.inf), {}, r"\[0, 1\]"),
        (np.zeros((2, 3)), {"mode": "pretty"}, "mode"),
        (np.zeros((2, 3)), {"mode": "raw", "negate": True}, "negate"),
        (np.zeros((2, 3)), {"free_thresh": 0.7}, "free_thresh"),
        (np.zeros((2, 3)), {"known": np.ones((2, 2), bool)}, "known"),
        (np.array([["a"] * 3] * 2), {}, "dtype"),
    ],
)
def test_export_bad_input_writes_nothing(tmp_path, prob, kwargs, message):
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(2, 3))
    with pytest.raises(ValueError, match=message):
        export_nav2(prob, spec, tmp_path / "bad", **kwargs)
    assert only_files(tmp_path) == []


def test_export_missing_folder(tmp_path):
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(1, 1))
    with pytest.raises(ValueError, match="does not exist"):
        export_nav2(np.zeros((1, 1)), spec, tmp_path / "nope" / "m")


def test_export_band_without_grey_level(tmp_path):
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(1, 1))
    with pytest.raises(ValueError, match="no grey level"):
        export_nav2(np.array([[0.503]]), spec, tmp_path / "m", mode="raw",
                    free_thresh=0.501, occupied_thresh=0.505)
    assert only_files(tmp_path) == []


@pytest.mark.parametrize("fail_on", [1, 2])
def test_export_failed_rename_leaves_no_partial_files(tmp_path, monkeypatch, fail_on):
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(2, 2))
    calls = {"n": 0}
    real = os.replace

    def flaky(src, dst):
        calls["n"] += 1
        if calls["n"] == fail_on:
            raise OSError("disk full")
        return real(src, dst)

    monkeypatch.setattr(fio.os, "replace", flaky)
    with pytest.raises(OSError, match="disk full"):
        export_nav2(np.zeros((2, 2)), spec, tmp_path / "m")
    assert only_files(tmp_path) == []


def test_export_failure_keeps_previous_map(tmp_path, monkeypatch):
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(2, 2))
    pgm, yml = export_nav2(np.zeros((2, 2)), spec, tmp_path / "m")
    before = (pgm.read_bytes(), yml.read_text())

    def boom(fd):
        raise OSError("I/O error")

    monkeypatch.setattr(fio.os, "fsync", boom)
    with pytest.raises(OSError, match="I/O error"):
        export_nav2(np.ones((2, 2)), spec, tmp_path / "m")
    assert (pgm.read_bytes(), yml.read_text()) == before
    assert only_files(tmp_path) == ["m.pgm", "m.yaml"]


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
    assert got.version == fio.MAPS_VERSION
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


def _rewrite(path: Path, **changes) -> None:
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays.update(changes)
    with path.open("wb") as fh:
        np.savez(fh, **arrays)


def test_load_maps_pickled_object_refused(tmp_path):
    path = _saved(tmp_path)
    evil = np.empty(1, dtype=object)
    evil[0] = {"pickled": True}
    _rewrite(path, **{"layer.evil": evil})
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
    _rewrite(path, **changes)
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

    monkeypatch.setattr(fio.np, "savez_compressed", half_then_crash)
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(8, 9))
    with pytest.raises(KeyboardInterrupt):
        save_maps(path, spec=spec, layers={"z": np.zeros((8, 9))}, settings={})
    assert path.read_bytes() == before
    assert only_files(tmp_path) == ["maps.npz"]


# ------------------------------------------------------------ recordings --


def _scan(rng, n, t) -> SonarScan:
    ranges = rng.uniform(0.3, 5.0, n)
    no_echo = rng.random(n) < 0.2
    ranges[no_echo] = 5.0
    poses = np.column_stack([rng.uniform(1, 3, n), rng.uniform(1, 3, n), rng.uniform(-3, 3, n)])
    return SonarScan(ranges=ranges, poses=poses, aperture=np.radians(25), min_range=0.1,
                     max_range=5.0, no_echo=no_echo, time=t)


def _landmarks(rng, n, t) -> Landmarks:
    pts = np.column_stack([rng.uniform(0.5, 3.5, n), rng.uniform(0.5, 3.5, n),
                           rng.uniform(0.1, 0.9, n)])
    cov = np.broadcast_to(np.diag([0.01, 0.01, 0.01]), (n, 3, 3)).copy()
    return Landmarks(points=pts, cov=cov, camera=np.array([2.0, 2.0, 0.3]), time=t)


def _frame(rng, t) -> StereoFrame:
    pose = np.eye(4)
    pose[:3, 3] = rng.random(3)
    right = pose.copy()
    right[:3, 3] += pose[:3, 0] * 0.12
    img = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    return StereoFrame(left=img, right=img[:, ::-1].copy(), intrinsics=(100.0, 100.0, 4.0, 3.0),
                       baseline=0.12, left_pose=pose, right_pose=right, time=t)


def _recording(seed=0, frames=True) -> Recording:
    rng = np.random.default_rng(seed)
    times = [0.0, 0.1, 0.2, 0.2, 0.35]
    scans = [_scan(rng, n, t) for n, t in zip([8, 16, 8, 1, 8], times, strict=True)]
    lms = [_landmarks(rng, n, t) for n, t in zip([5, 0, 3, 7], [0.0, 0.1, 0.2, 0.3],
                                                   strict=True)]
    fr = [_frame(rng, t) for t in (0.0, 0.2)] if frames else []
    poses = np.column_stack([np.linspace(0, 0.4, 9), rng.random((9, 3))])
    return Recording(scans=scans, landmarks=lms, frames=fr, poses=poses,
                     settings={"scene": "office", "seed": seed, "world": {"sonar_rays": 5}})


def _assert_same_recording(a: Recording, b: Recording) -> None:
    assert a.settings == b.settings
    np.testing.assert_array_equal(a.poses, b.poses)
    assert b.poses.dtype == np.float64
    assert len(a.scans) == len(b.scans)
    for s, t in zip(a.scans, b.scans, strict=True):
        np.testing.assert_array_equal(s.ranges, t.ranges)
        np.testing.assert_array_equal(s.poses, t.poses)
        np.testing.assert_array_equal(s.no_echo, t.no_echo)
        assert (s.aperture, s.min_range, s.max_range, s.time) == (
            t.aperture, t.min_range, t.max_range, t.time)
    assert len(a.landmarks) == len(b.landmarks)
    for s, t in zip(a.landmarks, b.landmarks, strict=True):
        np.testing.assert_array_equal(s.points, t.points)
        np.testing.assert_array_equal(s.cov, t.cov)
        np.testing.assert_array_equal(s.camera, t.camera)
        assert s.time == t.time
    assert len(a.frames) == len(b.frames)
    for s, t in zip(a.frames, b.frames, strict=True):
        np.testing.assert_array_equal(s.left, t.left)
        np.testing.assert_array_equal(s.right, t.right)
        assert t.left.dtype == np.uint8
        np.testing.assert_array_equal(s.left_pose, t.left_pose)
        np.testing.assert_array_equal(s.right_pose, t.right_pose)
        assert (s.intrinsics, s.baseline, s.time) == (t.intrinsics, t.baseline, t.time)


@pytest.mark.parametrize("frames", [True, False])
def test_recording_round_trip(tmp_path, frames):
    rec = _recording(frames=frames)
    save_recording(tmp_path / "run.npz", rec)
    _assert_same_recording(rec, load_recording(tmp_path / "run.npz"))
    assert only_files(tmp_path) == ["run.npz"]


def test_recording_empty_round_trip(tmp_path):
    save_recording(tmp_path / "e.npz", Recording())
    got = load_recording(tmp_path / "e.npz")
    assert (got.scans, got.landmarks, got.frames, got.settings) == ([], [], [], {})
    assert got.poses.shape == (0, 4)


def test_recording_written_by_hand_per_docs(tmp_path):
    # What docs/formats.md tells a user to write for a sonar + landmarks log
    # (no images): two scans of 2 and 3 sonars, one landmark set.
    path = tmp_path / "mine.npz"
    np.savez(
        path,
        format=np.asarray("sonarsift-recording"),
        version=np.asarray(1),
        settings_json=np.frombuffer(b'{"robot": "mine"}', np.uint8),
        poses=np.array([[0.0, 1.0, 2.0, 0.0], [0.5, 1.1, 2.0, 0.1]]),
        scan_time=np.array([0.0, 0.5]),
        scan_aperture=np.radians([25.0, 25.0]),
        scan_min_range=np.array([0.1, 0.1]),
        scan_max_range=np.array([5.0, 5.0]),
        scan_offsets=np.array([0, 2, 5]),
        scan_ranges=np.array([1.0, 5.0, 2.0, 2.5, 3.0]),
        scan_poses=np.tile([1.0, 2.0, 0.0], (5, 1)),
        scan_no_echo=np.array([False, True, False, False, False]),
        landmark_time=np.array([0.5]),
        landmark_camera=np.array([[1.1, 2.0, 0.3]]),
        landmark_offsets=np.array([0, 1]),
        landmark_points=np.array([[2.0, 2.0, 0.5]]),
        landmark_cov=np.eye(3)[None] * 1e-3,
    )
    rec = load_recording(path)
    assert rec.settings == {"robot": "mine"}
    assert [len(s) for s in rec.scans] == [2, 3]
    np.testing.assert_array_equal(rec.scans[1].ranges, [2.0, 2.5, 3.0])
    assert rec.scans[0].no_echo.tolist() == [False, True]
    assert len(rec.landmarks) == 1
    assert rec.landmarks[0].time == 0.5
    assert rec.frames == []


def _saved_rec(tmp_path) -> Path:
    return save_recording(tmp_path / "run.npz", _recording(), compress=False)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"scan_time": np.array([0.0, 0.3, 0.2, 0.2, 0.35])}, "scan timestamps are not monotonic"),
        ({"landmark_time": np.array([0.0, 0.1, np.nan, 0.3])}, "NaN"),
        ({"poses": np.full((3, 4), np.nan)}, "NaN"),
        ({"poses": np.array([[1.0, 0, 0, 0], [0.5, 0, 0, 0]])}, "pose timestamps"),
        ({"poses": np.zeros((3, 3))}, "poses"),
        ({"scan_offsets": np.array([0, 8, 24, 32, 33, 40])}, "mismatched"),
        ({"scan_offsets": np.array([0, 8, 24, 32, 41])}, "mismatched"),
        ({"scan_poses": np.zeros((40, 3))}, "mismatched"),
        ({"scan_aperture": np.ones(4)}, "mismatched"),
        ({"landmark_cov": np.zeros((14, 3, 3))}, "mismatched"),
        ({"frame_left": np.zeros((3, 6, 8, 3), np.uint8)}, "mismatched"),
        ({"version": np.asarray(99)}, "version 99"),
        ({"format": np.asarray("sonarsift-maps")}, "not a sonarsift-recording"),
    ],
)
def test_load_recording_refuses_bad_files(tmp_path, changes, message):
    path = _saved_rec(tmp_path)
    _rewrite(path, **changes)
    with pytest.raises(ValueError, match=message):
        load_recording(path)


def test_load_recording_partial_group_and_truncation(tmp_path):
    path = _saved_rec(tmp_path)
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files if k != "scan_no_echo"}
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(ValueError, match="scan_no_echo"):
        load_recording(path)
    path = _saved_rec(tmp_path)
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        load_recording(path)


def test_recording_validation():
    rng = np.random.default_rng(1)
    with pytest.raises(ValueError, match="scan timestamps are not monotonic"):
        Recording(scans=[_scan(rng, 3, 1.0), _scan(rng, 3, 0.5)])
    with pytest.raises(ValueError, match="landmark timestamps"):
        Recording(landmarks=[_landmarks(rng, 2, 1.0), _landmarks(rng, 2, 0.0)])
    with pytest.raises(ValueError, match="NaN"):
        Recording(poses=np.array([[0.0, np.nan, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="NaN"):
        Recording(scans=[_scan(rng, 2, np.nan)])
    bad = _scan(rng, 3, 0.0)
    with pytest.raises(ValueError, match=r"scans\[0\] has negative ranges"):
        Recording(scans=[SonarScan(ranges=[1.0, -0.5, 2.0], poses=bad.poses, aperture=0.4,
                                   min_range=0.1, max_range=5.0)])
    with pytest.raises(ValueError, match="not SonarScan"):
        Recording(scans=[_landmarks(rng, 2, 0.0)])
    with pytest.raises(ValueError, match="JSON"):
        Recording(settings={"x": {1, 2}})
    f1, f2 = _frame(rng, 0.0), _frame(rng, 1.0)
    small = StereoFrame(left=f2.left[:4], right=f2.right[:4], intrinsics=f2.intrinsics,
                        baseline=0.12, left_pose=f2.left_pose, right_pose=f2.right_pose, time=1.0)
    with pytest.raises(ValueError, match="every image"):
        Recording(frames=[f1, small])


def test_save_recording_revalidates_and_writes_nothing(tmp_path):
    rec = _recording()
    rec.scans.append(_scan(np.random.default_rng(2), 4, -1.0))  # mutated after construction
    with pytest.raises(ValueError, match="not monotonic"):
        save_recording(tmp_path / "run.npz", rec)
    assert only_files(tmp_path) == []
    with pytest.raises(ValueError, match="Recording"):
        save_recording(tmp_path / "run.npz", {"scans": []})


# ---------------------------------------------------------------- replay --


class _LogMapper:
    def __init__(self, spec, **kwargs):
        self.spec, self.kwargs, self.log = spec, kwargs, []

    def add_scan(self, scan):
        self.log.append(("scan", scan.time, len(scan)))

    def add_landmarks(self, lm):
        self.log.append(("lm", lm.time, len(lm)))

    def add_stereo(self, frame):
        self.log.append(("frame", frame.time, None))


def test_replay_event_order(monkeypatch):
    fake = types.ModuleType("sonarsift.fusion.mapper")
    fake.Mapper = _LogMapper
    monkeypatch.setitem(sys.modules, "sonarsift.fusion.mapper", fake)
    rec = _recording()
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(40, 40))
    m = replay(rec, spec, t_o=0.7)
    assert m.kwargs == {"t_o": 0.7}
    # scans at 0, .1, .2, .2(1 beam), .35; landmarks at 0, .1, .2, .3:
    # equal times put the scans first, equal scans keep recorded order.
    assert m.log == [
        ("scan", 0.0, 8), ("lm", 0.0, 5), ("scan", 0.1, 16), ("lm", 0.1, 0),
        ("scan", 0.2, 8), ("scan", 0.2, 1), ("lm", 0.2, 3), ("lm", 0.3, 7), ("scan", 0.35, 8),
    ]
    m = replay(rec, spec, stereo_from_frames=True)
    assert [e[0] for e in m.log] == ["scan", "frame", "scan", "scan", "scan", "frame", "scan"]
    with pytest.raises(ValueError, match="no frames"):
        replay(_recording(frames=False), spec, stereo_from_frames=True)


def test_replay_equals_live_mapping(tmp_path):
    if not Path(fio.__file__).with_name("mapper.py").exists():
        pytest.skip("fusion/mapper.py not written yet")
    from sonarsift.fusion import Mapper

    rng = np.random.default_rng(11)
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(40, 40))
    live = Mapper(spec, t_o=0.7)
    scans, lms, poses = [], [], []
    for k in range(6):  # a short drive: the live loop's add_scan then add_landmarks
        t = 0.5 * k
        x, y, th = 1.0 + 0.3 * k, 2.0, 0.2 * k
        angles = th + np.linspace(-np.pi / 2, np.pi / 2, 8)
        beam = np.column_stack([np.full(8, x), np.full(8, y), angles])
        ranges = rng.uniform(0.4, 2.5, 8)
        ranges[0] = 5.0
        scan = SonarScan(ranges=ranges, poses=beam, aperture=np.radians(25), min_range=0.1,
                         max_range=5.0, no_echo=ranges >= 5.0, time=t)
        pts = np.column_stack([rng.uniform(0.5, 3.5, 6), rng.uniform(0.5, 3.5, 6),
                               np.full(6, 0.5)])
        lm = Landmarks(points=pts, cov=np.broadcast_to(np.eye(3) * 4e-3, (6, 3, 3)),
                       camera=np.array([x, y, 0.3]), time=t)
        live.add_scan(scan)
        live.add_landmarks(lm)
        scans.append(scan)
        lms.append(lm)
        poses.append([t, x, y, th])
    rec = Recording(scans=scans, landmarks=lms, poses=np.array(poses), settings={"t_o": 0.7})
    save_recording(tmp_path / "drive.npz", rec)
    again = replay(load_recording(tmp_path / "drive.npz"), spec, t_o=0.7)
    want, got = live.maps(), again.maps()
    assert set(want) == set(got)
    for name in want:
        assert got[name].tobytes() == want[name].tobytes(), name
    for sensors in ("sonar", "sift", "fused"):
        np.testing.assert_array_equal(again.observed(sensors), live.observed(sensors))
    assert live.observed("sift").any()
    assert live.observed("sonar").any()


def test_recording_minimal_hand_file(tmp_path):
    # Bytes format name, no settings and only poses: the smallest valid file.
    path = tmp_path / "min.npz"
    np.savez(path, format=np.asarray(b"sonarsift-recording"), version=np.asarray(1, np.int32),
             poses=np.array([[0.0, 0.0, 0.0, 0.0]], np.float32))
    rec = load_recording(path)
    assert rec.settings == {}
    assert (rec.scans, rec.landmarks, rec.frames) == ([], [], [])
    assert rec.poses.dtype == np.float64


def test_nav2_missing_image_names_the_yaml_that_names_it(tmp_path):
    # The image file named in the YAML may be a typo: the error must point at the YAML.
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(3, 4))
    _, yaml_path = export_nav2(np.zeros(spec.shape, np.float32), spec, tmp_path / "map")
    yaml_path.write_text(yaml_path.read_text().replace("image: map.pgm", "image: lap.pgm"))
    with pytest.raises(ValueError, match=r"map\.yaml.*lap\.pgm"):
        import_nav2(yaml_path)
