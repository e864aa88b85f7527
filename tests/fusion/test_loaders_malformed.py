"""Malformed files fed to every loader: each raises ValueError naming the file, never else.

Valid recordings, saved maps and nav2 maps are written once, then broken by
hand (tables: missing, unknown and wrong-typed arrays, wrong shapes,
mismatched lengths, NaN and infinity, bad settings JSON, lying zip and .npy
headers, devices and FIFOs, images whose header asks for a huge grid) and at
random (hypothesis: truncations, flipped bytes, arrays replaced by arbitrary
ones). A random mutation may leave a file valid, so there the property is
"loads, or raises ValueError naming the file".
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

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
    save_maps,
    save_recording,
)
from sonarsift.fusion.types import MAX_GRID_CELLS_ENV

FUZZ = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

# ------------------------------------------------------------ valid files --


def _recording() -> Recording:
    rng = np.random.default_rng(5)
    scans = []
    for t, n in ((0.0, 3), (0.1, 2), (0.2, 4)):
        poses = np.column_stack([rng.uniform(1, 2, n), rng.uniform(1, 2, n),
                                 rng.uniform(-3, 3, n)])
        scans.append(SonarScan(ranges=rng.uniform(0.2, 4.0, n), poses=poses,
                               aperture=np.radians(25), min_range=0.1, max_range=5.0, time=t))
    lms = [Landmarks(points=rng.uniform(0, 3, (n, 3)),
                     cov=np.broadcast_to(np.eye(3) * 1e-3, (n, 3, 3)).copy(),
                     camera=np.array([1.0, 1.0, 0.3]), time=t)
           for t, n in ((0.0, 2), (0.2, 0), (0.3, 3))]
    pose = np.eye(4)
    right = pose.copy()
    right[0, 3] = 0.1
    img = rng.integers(0, 256, (4, 5, 3), dtype=np.uint8)
    frames = [StereoFrame(left=img, right=img[:, ::-1].copy(), intrinsics=(50.0, 50.0, 2.0, 1.5),
                          baseline=0.1, left_pose=pose, right_pose=right, time=t)
              for t in (0.0, 0.2)]
    return Recording(scans=scans, landmarks=lms, frames=frames,
                     poses=np.column_stack([np.linspace(0, 0.3, 4), rng.random((4, 3))]),
                     settings={"scene": "office", "seed": 5})


SPEC = GridSpec(origin=(-1.0, 0.5), resolution=0.25, shape=(3, 4))


def _layers() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(6)
    return {"bayes_fused": rng.random((3, 4), dtype=np.float32),
            "observed": rng.random((3, 4)) < 0.5,
            "ds_masses": rng.random((3, 4, 3), dtype=np.float32),
            "counts": rng.integers(-3, 3, (3, 4), dtype=np.int16)}


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> dict[str, bytes]:
    """Bytes of valid files: recordings and maps stored and deflated, a nav2 PGM/PNG + YAML."""
    d = tmp_path_factory.mktemp("valid")
    rec = _recording()
    out = {}
    for name, compress in (("rec", True), ("rec_stored", False)):
        out[name] = save_recording(d / f"{name}.npz", rec, compress=compress).read_bytes()
    for name, compress in (("maps", True), ("maps_stored", False)):
        out[name] = save_maps(d / f"{name}.npz", spec=SPEC, layers=_layers(),
                              settings={"t_o": 0.9}, compress=compress).read_bytes()
    prob = np.random.default_rng(7).random(SPEC.shape)
    pgm, yml = export_nav2(prob, SPEC, d / "map", mode="scale")
    out["pgm"], out["yaml"] = pgm.read_bytes(), yml.read_bytes()
    cv2 = pytest.importorskip("cv2")
    ok, png = cv2.imencode(".png", np.frombuffer(out["pgm"][-12:], np.uint8).reshape(3, 4))
    assert ok
    out["png"] = png.tobytes()
    return out


def _arrays(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def _npz(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _naming(*paths: Path) -> str:
    return "|".join(re.escape(str(p)) for p in paths)


def refused(loader: Callable, path: Path, *names: Path) -> str:
    """Assert ``loader(path)`` raises ValueError naming ``path`` (or one of ``names``)."""
    with pytest.raises(ValueError, match=_naming(path, *names)) as info:
        loader(path)
    return str(info.value)


def loads_or_refused(loader: Callable, path: Path, *names: Path) -> None:
    """A random mutation may leave a file valid: it loads, or raises ValueError naming it."""
    try:
        loader(path)
    except ValueError as exc:
        msg = str(exc)
    else:
        return
    assert re.search(_naming(path, *names), msg), msg


def test_valid_files_load(valid, tmp_path):
    # The baseline the mutations start from really is valid.
    for name in ("rec", "rec_stored"):
        (tmp_path / "r.npz").write_bytes(valid[name])
        rec = load_recording(tmp_path / "r.npz")
        assert [len(s) for s in rec.scans] == [3, 2, 4]
        assert len(rec.frames) == 2
    for name in ("maps", "maps_stored"):
        (tmp_path / "m.npz").write_bytes(valid[name])
        assert load_maps(tmp_path / "m.npz").spec == SPEC
    (tmp_path / "map.pgm").write_bytes(valid["pgm"])
    (tmp_path / "map.yaml").write_bytes(valid["yaml"])
    assert import_nav2(tmp_path / "map.yaml")[1] == SPEC


# ------------------------------------------------------ recordings: table --

NAN = np.nan
INF = np.inf


def _set(key, value):
    return lambda a: {**a, key: value(a[key]) if callable(value) else value}


def _drop(*keys):
    return lambda a: {k: v for k, v in a.items() if k not in keys}


def _with(**extra):
    return lambda a: {**a, **extra}


def _settings(raw: bytes):
    return _set("settings_json", np.frombuffer(raw, np.uint8).copy())


def _at(key, index, value):
    def edit(arr):
        arr = arr.copy()
        arr[index] = value
        return arr
    return _set(key, edit)


RECORDING_CASES = {
    # missing, unknown and partial
    "no poses": (_drop("poses"), "poses"),
    "no format": (_drop("format"), "format"),
    "no version": (_drop("version"), "version"),
    "partial scan group": (_drop("scan_no_echo"), "scan_no_echo"),
    "partial frame group": (_drop("frame_right"), "frame_right"),
    "unknown array": (_with(odometry=np.zeros(3)), "odometry"),
    # header values
    "format other": (_set("format", np.asarray("sonarsift-maps")), "not a sonarsift-recording"),
    "format int": (_set("format", np.asarray(3)), "format"),
    "format huge string": (_set("format", np.asarray("x" * 5000)), "format"),
    "version 2": (_set("version", np.asarray(2)), "version 2"),
    "version float": (_set("version", np.asarray(1.0)), "version"),
    "version array": (_set("version", np.array([1, 1])), "version"),
    # wrong dtypes
    "poses complex": (_set("poses", lambda p: p.astype(complex)), "poses"),
    "poses strings": (_set("poses", lambda p: p.astype("U8")), "poses"),
    "poses bool": (_set("poses", lambda p: p > 0.5), "poses"),
    "poses longdouble": (_set("poses", lambda p: p.astype(np.longdouble)), "poses"),
    "scan_time structured": (_set("scan_time", lambda t: t.astype([("t", "f8")])), "scan_time"),
    "scan_offsets float": (_set("scan_offsets", lambda o: o.astype(float)), "scan_offsets"),
    "scan_no_echo float": (_set("scan_no_echo", lambda e: e.astype(float)), "scan_no_echo"),
    "scan_no_echo int 2": (_set("scan_no_echo", lambda e: e.astype(np.int8) * 2 + 2),
                           "scan_no_echo"),
    "frame_left float": (_set("frame_left", lambda f: f.astype(np.float32)), "frame_left"),
    "frame_left int16": (_set("frame_left", lambda f: f.astype(np.int16)), "frame_left"),
    "settings float array": (_set("settings_json", np.zeros(4, np.float32)), "settings_json"),
    "settings 2-D": (_set("settings_json", lambda s: s.reshape(1, -1)), "settings_json"),
    # wrong shapes
    "poses (T, 3)": (_set("poses", lambda p: p[:, :3]), "poses"),
    "poses 1-D": (_set("poses", lambda p: p.reshape(-1)), "poses"),
    "scan_poses (N, 2)": (_set("scan_poses", lambda p: p[:, :2]), "scan_poses"),
    "landmark_cov (M, 3, 2)": (_set("landmark_cov", lambda c: c[..., :2]), "landmark_cov"),
    "frame_intrinsics (F, 3)": (_set("frame_intrinsics", lambda i: i[:, :3]), "frame_intrinsics"),
    "frame_left 5-D": (_set("frame_left", lambda f: f[..., None]), "frame_left"),
    "frame_left 4 channels": (_set("frame_left", lambda f: np.concatenate([f, f[..., :1]], -1)),
                              "frame_left"),
    "frame_right other size": (_set("frame_right", lambda f: f[:, :3]), "frame_right"),
    # mismatched lengths
    "scan_offsets too short": (_set("scan_offsets", lambda o: o[:-1]), "mismatched"),
    "scan_offsets empty": (_set("scan_offsets", lambda o: o[:0]), "mismatched"),
    "scan_offsets wrong end": (_at("scan_offsets", -1, 8), "mismatched"),
    "scan_offsets decreasing": (_at("scan_offsets", 1, 6), "mismatched"),
    "scan_offsets huge uint64": (_set("scan_offsets", lambda o: np.array(
        [0, 2**63 + 5, 2**63 + 5, 9], np.uint64)), "mismatched"),
    "scan_aperture short": (_set("scan_aperture", lambda a: a[:-1]), "mismatched"),
    "scan_no_echo short": (_set("scan_no_echo", lambda e: e[:-1]), "mismatched"),
    "landmark_camera long": (_set("landmark_camera", lambda c: np.vstack([c, c[:1]])),
                             "mismatched"),
    "landmark_offsets start": (_at("landmark_offsets", 0, 1), "mismatched"),
    "frame_baseline short": (_set("frame_baseline", lambda b: b[:1]), "mismatched"),
    # NaN, infinity and values out of range
    "poses NaN": (_at("poses", (1, 2), NAN), "NaN"),
    "pose time decreasing": (_at("poses", (0, 0), 9.0), "not monotonic"),
    "scan_time inf": (_at("scan_time", 1, INF), "NaN or infinite"),
    "scan_time decreasing": (_at("scan_time", 0, 1.0), "not monotonic"),
    "scan_ranges NaN": (_at("scan_ranges", 2, NAN), "NaN"),
    "scan_ranges negative": (_at("scan_ranges", 2, -1.0), "negative"),
    "scan_poses inf": (_at("scan_poses", (0, 1), INF), "NaN"),
    "scan_aperture NaN": (_at("scan_aperture", 0, NAN), "aperture"),
    "scan_aperture 4 rad": (_at("scan_aperture", 0, 4.0), "aperture"),
    "scan_max_range inf": (_at("scan_max_range", 0, INF), "infinite"),
    "scan_min_range above max": (_at("scan_min_range", 0, 9.0), "min_range"),
    "landmark_points inf": (_at("landmark_points", (0, 0), INF), "NaN or infinite"),
    "landmark_cov NaN": (_at("landmark_cov", (0, 1, 1), NAN), "NaN or infinite"),
    "landmark_camera NaN": (_at("landmark_camera", (0, 2), NAN), "NaN or infinite"),
    "landmark_time NaN": (_at("landmark_time", 1, NAN), "NaN"),
    "frame_baseline 0": (_at("frame_baseline", 0, 0.0), "baseline"),
    "frame_intrinsics NaN": (_at("frame_intrinsics", (0, 0), NAN), "intrinsics"),
    "frame_left_pose inf": (_at("frame_left_pose", (1, 0, 3), INF), "left_pose"),
    "frame_time decreasing": (_at("frame_time", 0, 5.0), "not monotonic"),
    # settings JSON
    "settings not JSON": (_settings(b"{bad json"), "settings_json"),
    "settings a list": (_settings(b"[1, 2]"), "JSON object"),
    "settings not UTF-8": (_settings(b'{"a": "\xff\xfe"}'), "UTF-8"),
    "settings nested deeply": (_settings(b"[" * 100_000 + b"]" * 100_000), "settings_json"),
    "settings unicode scalar bad": (_set("settings_json", np.asarray("{nope")), "settings_json"),
}


@pytest.mark.parametrize("case", sorted(RECORDING_CASES))
@pytest.mark.parametrize("variant", ["rec", "rec_stored"])
def test_recording_table(valid, tmp_path, case, variant):
    edit, fragment = RECORDING_CASES[case]
    path = tmp_path / "bad run.npz"
    path.write_bytes(_npz(edit(_arrays(valid[variant]))))
    msg = refused(load_recording, path)
    assert fragment in msg, msg


# -------------------------------------------------------- saved maps: table --

MAPS_CASES = {
    "no settings": (_drop("settings_json"), "settings_json"),
    "no spec_shape": (_drop("spec_shape"), "spec_shape"),
    "no layers": (_drop("layer.bayes_fused", "layer.observed", "layer.ds_masses",
                        "layer.counts"), "no layer"),
    "unknown array": (_with(notes=np.zeros(2)), "notes"),
    "format other": (_set("format", np.asarray("sonarsift-recording")), "not a sonarsift-maps"),
    "version 0": (_set("version", np.asarray(0)), "version 0"),
    # names the format forbids
    "layer ../x": (_with(**{"layer.../x": np.zeros((3, 4))}), "../x"),
    "layer with space": (_with(**{"layer.a b": np.zeros((3, 4))}), "a b"),
    "layer non-ASCII": (_with(**{"layer.é": np.zeros((3, 4))}), "names"),
    "layer empty name": (_with(**{"layer.": np.zeros((3, 4))}), "names"),
    "layer dotted": (_with(**{"layer.a.b": np.zeros((3, 4))}), "a.b"),
    # dtypes the format forbids
    "layer unicode": (_with(**{"layer.s": np.full((3, 4), "x")}), "dtype"),
    "layer bytes": (_with(**{"layer.s": np.full((3, 4), b"x")}), "dtype"),
    "layer complex": (_with(**{"layer.c": np.zeros((3, 4), complex)}), "complex"),
    "layer structured": (_with(**{"layer.r": np.zeros((3, 4), [("a", "f4"), ("b", "i2")])}),
                         "dtype"),
    "layer subarray": (_with(**{"layer.r": np.zeros((3, 4), [("a", "f4", (2,))])}), "dtype"),
    "layer longdouble": (_with(**{"layer.q": np.zeros((3, 4), np.longdouble)}), "dtype"),
    "layer datetime": (_with(**{"layer.t": np.zeros((3, 4), "datetime64[s]")}), "dtype"),
    "layer void": (_with(**{"layer.v": np.zeros((3, 4), "V4")}), "dtype"),
    # shapes
    "layer wrong rows": (_set("layer.counts", lambda a: a[:2]), "counts"),
    "layer 1-D": (_set("layer.counts", lambda a: a.reshape(-1)), "counts"),
    # the grid spec
    "spec_origin NaN": (_set("spec_origin", np.array([NAN, 0.0])), "origin"),
    "spec_origin inf": (_set("spec_origin", np.array([0.0, INF])), "origin"),
    "spec_origin (3,)": (_set("spec_origin", np.zeros(3)), "spec_origin"),
    "spec_origin strings": (_set("spec_origin", np.array(["0", "0"])), "spec_origin"),
    "spec_resolution 0": (_set("spec_resolution", np.asarray(0.0)), "resolution"),
    "spec_resolution -1": (_set("spec_resolution", np.asarray(-1.0)), "resolution"),
    "spec_resolution NaN": (_set("spec_resolution", np.asarray(NAN)), "resolution"),
    "spec_resolution inf": (_set("spec_resolution", np.asarray(INF)), "resolution"),
    "spec_resolution (1,)": (_set("spec_resolution", np.ones(1)), "spec_resolution"),
    "spec_shape zero": (_set("spec_shape", np.array([0, 4])), "shape"),
    "spec_shape negative": (_set("spec_shape", np.array([-3, 4])), "shape"),
    "spec_shape float": (_set("spec_shape", np.array([3.0, 4.0])), "spec_shape"),
    "spec_shape (3,)": (_set("spec_shape", np.array([3, 4, 1])), "spec_shape"),
    "spec_shape over the limit": (_set("spec_shape", np.array([200_000, 200_000])),
                                  MAX_GRID_CELLS_ENV),
    "spec_shape other": (_set("spec_shape", np.array([4, 4])), "layer"),
    "settings not JSON": (_settings(b"nope"), "settings_json"),
    "settings a number": (_settings(b"3"), "JSON object"),
}


@pytest.mark.parametrize("case", sorted(MAPS_CASES))
def test_maps_table(valid, tmp_path, case):
    edit, fragment = MAPS_CASES[case]
    path = tmp_path / "maps.npz"
    path.write_bytes(_npz(edit(_arrays(valid["maps"]))))
    msg = refused(load_maps, path)
    assert fragment in msg, msg


@pytest.mark.parametrize(
    ("layers", "fragment"),
    [({"../x": np.zeros((3, 4))}, "../x"), ({"é": np.zeros((3, 4))}, "names"),
     ({"a.b": np.zeros((3, 4))}, "a.b"), ({"s": np.full((3, 4), "x")}, "dtype"),
     ({"c": np.zeros((3, 4), complex)}, "complex"),
     ({"r": np.zeros((3, 4), [("a", "f4")])}, "dtype"),
     ({"q": np.zeros((3, 4), np.longdouble)}, "dtype")],
)
def test_save_maps_refuses_what_load_refuses(tmp_path, layers, fragment):
    with pytest.raises(ValueError, match="save_maps") as info:
        save_maps(tmp_path / "m.npz", spec=SPEC, layers=layers, settings={})
    assert fragment in str(info.value)
    assert os.listdir(tmp_path) == []


# -------------------------------------------- zip and .npy level, by hand --


def _npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def _zip(members: list[tuple[str, bytes]], method=zipfile.ZIP_STORED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for name, data in members:
            zf.writestr(name, data)
    return buf.getvalue()


def _lying_header(shape) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buf.getvalue() + bytes(8)


def _patched_sizes(data: bytes, size: int) -> bytes:
    """A deflated zip whose first member claims ``size`` uncompressed bytes."""
    out = bytearray(data)
    local = out.find(b"PK\x03\x04")
    out[local + 22 : local + 26] = struct.pack("<I", size)
    central = out.find(b"PK\x01\x02")
    out[central + 24 : central + 28] = struct.pack("<I", size)
    return bytes(out)


def _raw_cases(valid) -> dict[str, tuple[bytes, str]]:
    head = [(k + ".npy", _npy(v)) for k, v in _arrays(valid["maps"]).items()]
    deflated = _zip(head, zipfile.ZIP_DEFLATED)
    # Duplicate names: zipfile warns when writing them; the loader must refuse.
    with pytest.warns(UserWarning, match="Duplicate"):
        dup = _zip([*head, head[-1]])
    return {
        "empty file": (b"", "not an .npz"),
        "text": (b"hello, world", "not an .npz"),
        "pickle": (b"\x80\x04K\x01.", "pickle"),
        "bare .npy": (_npy(np.zeros(3)), "not an .npz"),
        "zip magic only": (b"PK\x03\x04", "truncated or corrupt"),
        "empty zip": (_zip([]), "not a sonarsift-maps"),
        "non-npy member": (_zip([*head, ("notes.txt", b"hi")]), "notes.txt"),
        "duplicate member": (dup, "twice"),
        "bzip2 member": (_zip(head, zipfile.ZIP_BZIP2), "compression method"),
        "header claims 8 TB": (_zip([*head, ("layer.x.npy", _lying_header((10**12,)))]),
                               "truncated or corrupt"),
        "header negative dim": (_zip([*head, ("layer.x.npy", _lying_header((-1,)))]),
                                "negative"),
        "header not npy": (_zip([*head, ("layer.x.npy", b"\x93NUMPY\x09\x00junk")]),
                           "layer.x"),
        "member claims 2 GiB": (_patched_sizes(deflated, 2**31 - 1), "claims"),
    }


def test_raw_archives(valid, tmp_path):
    for case, (data, fragment) in _raw_cases(valid).items():
        path = tmp_path / "maps.npz"
        path.write_bytes(data)
        msg = refused(load_maps, path)
        assert fragment in msg, (case, msg)
        msg = refused(load_recording, path)


def test_paths_that_are_not_files(tmp_path):
    for loader in (load_maps, load_recording):
        refused(loader, tmp_path / "missing.npz")
        refused(loader, tmp_path)  # a folder
        assert "regular file" in refused(loader, Path("/dev/zero"))
        if hasattr(os, "mkfifo"):
            fifo = tmp_path / "fifo.npz"
            if not fifo.exists():
                os.mkfifo(fifo)
            assert "regular file" in refused(loader, fifo)  # and does not block


# --------------------------------------------------------- npz: hypothesis --

NPZ_KINDS = {"rec": load_recording, "rec_stored": load_recording, "maps": load_maps,
             "maps_stored": load_maps}


@FUZZ
@given(kind=st.sampled_from(sorted(NPZ_KINDS)), data=st.data())
def test_npz_truncated_anywhere(valid, tmp_path, kind, data):
    raw = valid[kind]
    keep = data.draw(st.integers(0, len(raw) - 1))
    path = tmp_path / "cut.npz"
    path.write_bytes(raw[:keep])
    refused(NPZ_KINDS[kind], path)


@FUZZ
@given(kind=st.sampled_from(sorted(NPZ_KINDS)), data=st.data())
def test_npz_bytes_flipped(valid, tmp_path, kind, data):
    raw = bytearray(valid[kind])
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(st.integers(1, 255))
    path = tmp_path / "flipped.npz"
    path.write_bytes(bytes(raw))
    loads_or_refused(NPZ_KINDS[kind], path)


ANY_ARRAY = hnp.arrays(
    dtype=st.one_of(hnp.scalar_dtypes(), hnp.unicode_string_dtypes(max_len=4),
                    hnp.byte_string_dtypes(max_len=4)),
    shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=5),
)


@FUZZ
@given(kind=st.sampled_from(["rec", "maps"]), data=st.data())
def test_npz_array_replaced_by_anything(valid, tmp_path, kind, data):
    arrays = _arrays(valid[kind])
    key = data.draw(st.sampled_from(sorted(arrays)))
    arrays[key] = data.draw(ANY_ARRAY)
    path = tmp_path / "replaced.npz"
    path.write_bytes(_npz(arrays))
    loads_or_refused(NPZ_KINDS[kind], path)


# ------------------------------------------------------------ nav2: table --


def _nav2(folder: Path, pixels: bytes | None, name: str = "map.pgm", **fields) -> Path:
    """A map YAML (fields as YAML text fragments) next to ``pixels`` written as ``name``."""
    doc = {"image": name, "resolution": "0.25", "origin": "[-1.0, 0.5, 0.0]", "negate": "0",
           "occupied_thresh": "0.65", "free_thresh": "0.196", "mode": "scale"}
    doc.update(fields)
    if pixels is not None:
        (folder / name).write_bytes(pixels)
    (folder / "map.yaml").write_text("".join(f"{k}: {v}\n" for k, v in doc.items()))
    return folder / "map.yaml"


def _png_header(width: int, height: int) -> bytes:
    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body)))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b""))
            + chunk(b"IEND", b""))


IMAGE_CASES = {
    "empty": (b"", "empty"),
    "text": (b"not an image at all", "neither a PGM"),
    "magic only": (b"P5", "PGM"),
    "no size": (b"P5\n3\n", "PGM"),
    "no whitespace after magic": (b"P53 4 255\n" + bytes(12), "PGM"),
    "no whitespace after maxval": (b"P5\n4 3\n255x" + bytes(12), "PGM"),
    "width 0": (b"P5\n0 3\n255\n", "PGM"),
    "maxval 0": (b"P5\n4 3\n0\n" + bytes(12), "maxval"),
    "maxval 70000": (b"P5\n4 3\n70000\n" + bytes(24), "maxval"),
    "raster truncated": (b"P5\n4 3\n255\n" + bytes(11), "truncated"),
    "16-bit raster truncated": (b"P5\n4 3\n65535\n" + bytes(23), "truncated"),
    "pixel above maxval": (b"P5\n4 3\n100\n" + bytes([200] * 12), "maxval"),
    "huge size": (b"P5\n100000 100000\n255\n" + bytes(1), MAX_GRID_CELLS_ENV),
    "header of endless comment": (b"P5\n#" + b"x" * 70_000 + b"\n4 3\n255\n" + bytes(12),
                                  "header"),
    "ascii truncated": (b"P2\n4 3\n255\n1 2 3\n", "truncated"),
    "ascii garbage": (b"P2\n4 3\n255\n1 2 x 4 5 6 7 8 9 10 11 12\n", "malformed"),
    "ascii padded past 16 bytes a pixel": (b"P2\n1 1\n255\n" + b" " * (2 << 20) + b"7\n",
                                           "bytes per pixel"),
    "png truncated": (_png_header(4, 3)[:30], "map.pgm"),
    "png claims a huge size": (_png_header(100_000, 100_000), "map.pgm"),
    "png claims over the limit": (_png_header(12_000, 10_000), MAX_GRID_CELLS_ENV),
    "png that does not decode": (_png_header(4, 3), "decode"),
}


@pytest.mark.parametrize("case", sorted(IMAGE_CASES))
def test_nav2_image_table(tmp_path, case):
    image, fragment = IMAGE_CASES[case]
    yml = _nav2(tmp_path, image)
    msg = refused(import_nav2, yml, tmp_path / "map.pgm")
    assert str(tmp_path / "map.pgm") in msg
    assert fragment in msg, msg


def test_nav2_image_over_a_lowered_limit(valid, tmp_path, monkeypatch):
    yml = _nav2(tmp_path, valid["pgm"])
    assert import_nav2(yml)[1] == SPEC
    monkeypatch.setenv(MAX_GRID_CELLS_ENV, "11")  # the map is 3 x 4 = 12 cells
    msg = refused(import_nav2, yml, tmp_path / "map.pgm")
    assert "12 cells" in msg
    assert "limit of 11" in msg
    monkeypatch.setenv(MAX_GRID_CELLS_ENV, "12")
    assert import_nav2(yml)[1] == SPEC


def test_nav2_images_that_are_not_files(valid, tmp_path):
    for image in ("/dev/zero", str(tmp_path), str(tmp_path / "missing.pgm")):
        yml = _nav2(tmp_path, None, name=image)
        refused(import_nav2, yml, Path(image))
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "fifo.pgm")
        yml = _nav2(tmp_path, None, name="fifo.pgm")
        assert "regular file" in refused(import_nav2, yml, tmp_path / "fifo.pgm")
    (tmp_path / "link.pgm").symlink_to("/dev/zero")
    yml = _nav2(tmp_path, None, name="link.pgm")
    assert "regular file" in refused(import_nav2, yml, tmp_path / "link.pgm")


YAML_CASES = {
    "origin a string": ({"origin": "'123'"}, "origin"),
    "origin two values": ({"origin": "[0.0, 0.0]"}, "origin"),
    "origin NaN": ({"origin": "[.nan, 0.0, 0.0]"}, "finite"),
    "resolution bool": ({"resolution": "true"}, "resolution"),
    "resolution inf": ({"resolution": "1e400"}, "resolution"),
    "resolution huge int": ({"resolution": "1" + "0" * 400}, "resolution"),
    "resolution a date": ({"resolution": "2001-02-03"}, "resolution"),
    "impossible date": ({"resolution": "2001-13-45"}, "YAML"),
    "threshold huge int": ({"free_thresh": "1" + "0" * 400}, "free_thresh"),
    "mode a list": ({"mode": "[scale]"}, "mode"),
    "image a list": ({"image": "[map.pgm]"}, "image"),
    "image with NUL": ({"image": '"map\\0.pgm"'}, "map"),
    "negate a string": ({"negate": "maybe"}, "negate"),
    "negate NaN": ({"negate": ".nan"}, "negate"),
}


@pytest.mark.parametrize("case", sorted(YAML_CASES))
def test_nav2_yaml_table(valid, tmp_path, case):
    fields, fragment = YAML_CASES[case]
    yml = _nav2(tmp_path, valid["pgm"], **fields)
    msg = refused(import_nav2, yml, tmp_path / "map.pgm")
    assert fragment in msg, msg


@pytest.mark.parametrize(
    ("text", "fragment"),
    [(b"", "mapping"), (b"\xff\xfe\x00", "UTF-8"), (b"[" * 1000, "YAML"),
     (b"image: [unclosed\n", "YAML"), (b"# " + b"x" * (2 << 20), "bytes"),
     # A billion laughs: a tiny file whose origin expands exponentially; the
     # message must stay short (a bounded repr), not expand it.
     (b"a: &a [1, 2, 3, 4, 5, 6, 7, 8, 9]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
      b"c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
      b"e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]\nf: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]\n"
      b"g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]\nh: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]\n"
      b"image: map.pgm\nresolution: 0.25\norigin: *h\nnegate: 0\noccupied_thresh: 0.65\n"
      b"free_thresh: 0.196\n", "origin")],
)
def test_nav2_yaml_files(valid, tmp_path, text, fragment):
    (tmp_path / "map.pgm").write_bytes(valid["pgm"])
    (tmp_path / "map.yaml").write_bytes(text)
    msg = refused(import_nav2, tmp_path / "map.yaml")
    assert fragment in msg, msg
    assert len(msg) < 2000


def test_nav2_yaml_that_is_not_a_file(tmp_path):
    refused(import_nav2, tmp_path / "missing.yaml")
    refused(import_nav2, tmp_path)
    assert "regular file" in refused(import_nav2, Path("/dev/zero"))
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "fifo.yaml")
        assert "regular file" in refused(import_nav2, tmp_path / "fifo.yaml")


# -------------------------------------------------------- nav2: hypothesis --


@FUZZ
@given(image=st.sampled_from(["pgm", "png"]), data=st.data())
def test_nav2_image_truncated(valid, tmp_path, image, data):
    raw = valid[image]
    keep = data.draw(st.integers(0, len(raw) - 1))
    yml = _nav2(tmp_path, raw[:keep], name=f"map.{image}")
    if image == "pgm":  # a P5 raster must be complete
        refused(import_nav2, yml, tmp_path / "map.pgm")
    else:
        loads_or_refused(import_nav2, yml, tmp_path / "map.png")


@FUZZ
@given(which=st.sampled_from(["pgm", "png", "yaml"]), data=st.data())
def test_nav2_bytes_flipped(valid, tmp_path, which, data):
    image = "png" if which == "png" else "pgm"
    files = {image: bytearray(valid[image]), "yaml": bytearray(valid["yaml"])}
    raw = files[which]
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(st.integers(1, 255))
    (tmp_path / f"map.{image}").write_bytes(bytes(files[image]))
    text = bytes(files["yaml"])
    if image == "png":
        text = text.replace(b"map.pgm", b"map.png")
    (tmp_path / "map.yaml").write_bytes(text)
    loads_or_refused(import_nav2, tmp_path / "map.yaml", tmp_path / f"map.{image}")


def test_fuzzed_settings_json_round_trip_unchanged(valid, tmp_path):
    # Control for the settings cases above: valid JSON edits do load.
    arrays = _arrays(valid["rec"])
    arrays["settings_json"] = np.frombuffer(json.dumps({"x": [1, {"y": None}]}).encode(),
                                            np.uint8)
    path = tmp_path / "ok.npz"
    path.write_bytes(_npz(arrays))
    assert load_recording(path).settings == {"x": [1, {"y": None}]}
