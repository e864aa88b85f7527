"""nav2 map files: round trips, hand-written maps, refusals."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from _format_helpers import only_files

import sonarsift.fusion.atomic as atomic
from sonarsift.fusion import GridSpec, export_nav2, import_nav2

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

    monkeypatch.setattr(atomic.os, "replace", flaky)
    with pytest.raises(OSError, match="disk full"):
        export_nav2(np.zeros((2, 2)), spec, tmp_path / "m")
    assert only_files(tmp_path) == []


def test_export_failure_keeps_previous_map(tmp_path, monkeypatch):
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(2, 2))
    pgm, yml = export_nav2(np.zeros((2, 2)), spec, tmp_path / "m")
    before = (pgm.read_bytes(), yml.read_text())

    def boom(fd):
        raise OSError("I/O error")

    monkeypatch.setattr(atomic.os, "fsync", boom)
    with pytest.raises(OSError, match="I/O error"):
        export_nav2(np.ones((2, 2)), spec, tmp_path / "m")
    assert (pgm.read_bytes(), yml.read_text()) == before
    assert only_files(tmp_path) == ["m.pgm", "m.yaml"]


def test_nav2_missing_image_names_the_yaml_that_names_it(tmp_path):
    # The image file named in the YAML may be a typo: the error must point at the YAML.
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(3, 4))
    _, yaml_path = export_nav2(np.zeros(spec.shape, np.float32), spec, tmp_path / "map")
    yaml_path.write_text(yaml_path.read_text().replace("image: map.pgm", "image: lap.pgm"))
    with pytest.raises(ValueError, match=r"map\.yaml.*lap\.pgm"):
        import_nav2(yaml_path)
