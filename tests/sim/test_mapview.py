"""sim.mapview against independent references: scipy interpolation, hand-placed pixels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal
from scipy import ndimage

from sonarsift.fusion import GridSpec, Landmarks, SonarScan
from sonarsift.sim import mapview

SPEC = GridSpec((-1.0, 2.0), 0.1, (30, 40))  # x −1..3, y 2..5


def _crop_points(pose, n, res):
    """Grid (row, col) coordinates, cell centres at integers, of every crop pixel."""
    x, y, th = pose
    half = (n - 1) / 2
    i, j = np.mgrid[0:n, 0:n]
    a = (j - half) * res  # forward
    b = (i - half) * res  # left
    wx = x + math.cos(th) * a - math.sin(th) * b
    wy = y + math.sin(th) * a + math.cos(th) * b
    return ((wy - SPEC.origin[1]) / SPEC.resolution - 0.5,
            (wx - SPEC.origin[0]) / SPEC.resolution - 0.5)


poses = st.tuples(st.floats(-1.5, 3.5), st.floats(1.5, 5.5), st.floats(-math.pi, math.pi))


@settings(max_examples=60, deadline=None)
@given(pose=poses, n=st.integers(2, 24), res=st.sampled_from([0.05, 0.1, 0.17]),
       seed=st.integers(0, 2**32 - 1))
def test_egocentric_crop_is_bilinear_interpolation_in_the_robot_frame(pose, n, res, seed):
    grid = np.random.default_rng(seed).random(SPEC.shape).astype(np.float32)
    row, col = _crop_points(pose, n, res)
    want = ndimage.map_coordinates(grid.astype(np.float64), [row, col], order=1,
                                   mode="constant", cval=0.5)
    got = mapview.egocentric_crop(grid, SPEC, pose, n, res)
    assert got.shape == (n, n)
    assert got.dtype == np.float32
    # Away from the border, where cv2 and scipy treat the edge the same. cv2
    # rounds source coordinates to 1/32 pixel: off by at most 1/64 on each
    # axis, and neighbours differ by at most 1, so at most 1/32.
    inner = (row > 1) & (row < SPEC.shape[0] - 2) & (col > 1) & (col < SPEC.shape[1] - 2)
    np.testing.assert_allclose(got[inner], want[inner], atol=1 / 32 + 1e-6)
    # Well off the map the crop is unknown.
    h, w = SPEC.shape
    outside = (row < -1.5) | (row > h + 0.5) | (col < -1.5) | (col > w + 0.5)
    assert np.all(got[outside] == mapview.UNKNOWN)


@settings(max_examples=60, deadline=None)
@given(pose=poses, n=st.integers(2, 24), res=st.sampled_from([0.05, 0.1, 0.17]),
       seed=st.integers(0, 2**32 - 1))
def test_crop_window_holds_every_cell_the_crop_reads(pose, n, res, seed):
    grid = np.random.default_rng(seed).random(SPEC.shape).astype(np.float32)
    window = mapview.crop_window(SPEC, pose, n, res)
    row, col = _crop_points(pose, n, res)
    # Bilinear neighbours of every crop pixel that lands on the grid.
    r0, c0 = np.floor(row).astype(int), np.floor(col).astype(int)
    needed = np.zeros(SPEC.shape, bool)
    for dr in (0, 1):
        for dc in (0, 1):
            rr, cc = r0 + dr, c0 + dc
            ok = (rr >= 0) & (rr < SPEC.shape[0]) & (cc >= 0) & (cc < SPEC.shape[1])
            needed[rr[ok], cc[ok]] = True
    if window is None:
        assert not needed.any()
        return
    inside = np.zeros(SPEC.shape, bool)
    inside[window] = True
    assert not (needed & ~inside).any()
    # The window alone gives the crop of the whole map.
    whole = mapview.egocentric_crop(grid, SPEC, pose, n, res)
    part = mapview.egocentric_crop(grid[window], SPEC, pose, n, res, window=window)
    np.testing.assert_allclose(part, whole, atol=1e-6)


def test_crop_refuses_bad_input():
    grid = np.zeros(SPEC.shape, np.float32)
    pose = (1.0, 3.0, 0.0)
    for kwargs, match in [({"size": 1}, "size"), ({"size": 2.5}, "size"),
                          ({"resolution": 0.0}, "resolution"),
                          ({"pose": (1.0, 3.0)}, "pose"), ({"pose": (np.nan, 3.0, 0.0)}, "pose")]:
        args = {"pose": pose, "size": 8, "resolution": 0.1, **kwargs}
        with pytest.raises(ValueError, match=match):
            mapview.egocentric_crop(grid, SPEC, args["pose"], args["size"], args["resolution"])
    with pytest.raises(ValueError, match="shape"):
        mapview.egocentric_crop(grid[:5], SPEC, pose, 8, 0.1)
    window = mapview.crop_window(SPEC, pose, 8, 0.1)
    with pytest.raises(ValueError, match="shape"):
        mapview.egocentric_crop(grid, SPEC, pose, 8, 0.1, window=window)


def _pixel(spec, x, y, ppm=mapview.RENDER_PX_PER_M):
    """Image (row, col) of a world point, rows running down from the top of the map."""
    h = round(spec.shape[0] * ppm * spec.resolution)
    return round(h - 1 - (y - spec.origin[1]) * ppm), round((x - spec.origin[0]) * ppm)


def test_draw_map_is_the_grey_map_flipped_north_up():
    grid = np.zeros(SPEC.shape, np.float32)
    grid[0, 0] = 1.0  # the south-west cell: occupied, dark
    grid[-1, -1] = 0.5
    img = mapview.draw_map(grid, SPEC)
    k = round(mapview.RENDER_PX_PER_M * SPEC.resolution)  # 4 pixels per cell
    assert img.shape == (SPEC.shape[0] * k, SPEC.shape[1] * k, 3)
    assert img.dtype == np.uint8
    want = np.kron(np.flipud((1.0 - grid) * 255.0).astype(np.uint8), np.ones((k, k), np.uint8))
    assert_array_equal(img, np.repeat(want[..., None], 3, axis=2))
    assert np.all(img[-k:, :k] == 0)  # bottom left of the picture
    assert np.all(img[:k, -k:] == 127)


def test_draw_map_puts_robot_goal_path_and_outline_where_they_are():
    grid = np.zeros(SPEC.shape, np.float32)
    truth = np.zeros(SPEC.shape, bool)
    truth[10:20, 30:35] = True  # a block at x 2..2.5, y 3..4
    robot, goal = (0.0, 3.0, 0.0), (1.0, 4.5)
    img = mapview.draw_map(grid, SPEC, truth=truth, pose=robot, robot_radius=0.2, goal=goal,
                           goal_tolerance=0.3, path=[(0.0, 2.5), (1.5, 2.5)])
    r, c = _pixel(SPEC, 0.1, 3.1)  # inside the robot's disc, off its nose line
    assert tuple(img[r, c]) == (240, 200, 0)
    r, c = _pixel(SPEC, 1.0 - 0.1, 4.5)  # on the goal's cross
    assert tuple(img[r, c]) == (0, 200, 220)
    r, c = _pixel(SPEC, 0.75, 2.5)  # on the path
    assert tuple(img[r, c]) == (220, 0, 220)
    # The block's outline is tinted blue, its inside and the free space are not.
    r, c = _pixel(SPEC, 2.01, 3.5)
    assert tuple(img[r, c]) == tuple(int(v) for v in np.array([255, 255, 255]) * 0.4
                                     + np.array([40, 90, 230]) * 0.6)
    r, c = _pixel(SPEC, 2.25, 3.5)
    assert tuple(img[r, c]) == (255, 255, 255)
    r, c = _pixel(SPEC, 0.5, 4.0)
    assert tuple(img[r, c]) == (255, 255, 255)


def test_draw_map_draws_sonar_cones_and_landmarks():
    grid = np.zeros(SPEC.shape, np.float32)
    scan = SonarScan([1.0, 5.0], [(0.0, 3.0, 0.0), (0.0, 3.0, math.pi / 2)], math.radians(20),
                     0.1, 5.0, no_echo=[False, True])
    lm = Landmarks(np.array([[2.0, 4.0, 0.3]]), np.tile(np.eye(3) * 1e-4, (1, 1, 1)),
                   camera=(0.0, 3.0, 0.4))
    img = mapview.draw_map(grid, SPEC, scan=scan, landmarks=[lm])
    white = np.array([255.0, 255.0, 255.0])
    r, c = _pixel(SPEC, 0.5, 3.0)  # inside the echo's cone: a quarter red
    np.testing.assert_allclose(img[r, c], 0.25 * np.array([230, 60, 60]) + 0.75 * white,
                               atol=0.5)
    r, c = _pixel(SPEC, 0.0, 3.5)  # inside the no-echo cone: a quarter green
    np.testing.assert_allclose(img[r, c], 0.25 * np.array([60, 200, 60]) + 0.75 * white,
                               atol=0.5)
    r, c = _pixel(SPEC, 1.0, 3.0)  # on the echo's arc
    assert tuple(img[r, c]) == (220, 30, 30)
    r, c = _pixel(SPEC, 2.0, 4.0)  # the landmark
    assert tuple(img[r, c]) == (255, 150, 0)


def test_draw_map_refuses_bad_input():
    with pytest.raises(ValueError, match="shape"):
        mapview.draw_map(np.zeros((3, 3)), SPEC)
    with pytest.raises(ValueError, match="truth"):
        mapview.draw_map(np.zeros(SPEC.shape), SPEC, truth=np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match="px_per_m"):
        mapview.draw_map(np.zeros(SPEC.shape), SPEC, px_per_m=0.0)


@given(
    map_h=st.integers(1, 41), map_w=st.integers(1, 41),
    cam_h=st.integers(1, 30), cam_w=st.integers(1, 30), gray=st.booleans(),
)
@settings(max_examples=60, deadline=None)
def test_compose_frame_is_even_and_keeps_the_map(map_h, map_w, cam_h, cam_w, gray):
    # H.264 in 4:2:0 (RecordVideo's files, most players) needs even sides.
    rng = np.random.default_rng(map_h * 1000 + map_w)
    map_img = rng.integers(0, 256, (map_h, map_w, 3), dtype=np.uint8)
    cam = rng.integers(0, 256, (cam_h, cam_w) if gray else (cam_h, cam_w, 3), dtype=np.uint8)
    frame = mapview.compose_frame(map_img, cam)
    assert frame.dtype == np.uint8
    assert frame.shape[2] == 3
    assert frame.shape[0] % 2 == 0
    assert frame.shape[1] % 2 == 0
    assert frame.shape[0] == map_h + map_h % 2
    assert_array_equal(frame[:map_h, :map_w], map_img)  # drawing coordinates unchanged
    # The camera view fills the map's height at its own aspect ratio, flush right.
    scaled_w = max(1, round(cam_w * map_h / cam_h))
    sep = frame.shape[1] - map_w - scaled_w
    assert sep in (mapview.RENDER_SEPARATOR_PX, mapview.RENDER_SEPARATOR_PX + 1)
    assert np.all(frame[:, map_w:map_w + sep] == 255)
    assert np.all(frame[map_h:] == 255)
    if cam_h == map_h and cam_w == scaled_w and not gray:
        assert_array_equal(frame[:map_h, map_w + sep:], cam)  # no resampling at scale 1


def test_compose_frame_refuses_bad_input():
    img = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(ValueError, match="separator"):
        mapview.compose_frame(img, img, separator=-1)
    with pytest.raises(ValueError, match="map_image"):
        mapview.compose_frame(np.zeros((4, 4), np.uint8), img)
    with pytest.raises(ValueError, match="camera_image"):
        mapview.compose_frame(img, np.zeros((4, 4, 2), np.uint8))
