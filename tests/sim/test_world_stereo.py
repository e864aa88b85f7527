"""Stereo rendering against the pinhole model: needs an offscreen GL context."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonarsift.sim import GLUnavailableError, WorldConfig, make_world
from sonarsift.sim._gl import check_gl

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module", autouse=True)
def _gl():
    try:
        check_gl()
    except GLUnavailableError as exc:
        pytest.skip(f"no GL context: {exc}")


BALL = (
    '<geom name="ball" type="sphere" pos="{x} {y} {z}" size="0.025" rgba="1 0 0 1" '
    'material="glow"/>'
)
SCENE = """<mujoco model="stereo">
  <asset><material name="glow" emission="1" rgba="1 0 0 1"/></asset>
  <worldbody>
    <light name="lamp" pos="0 0 5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="6 6 0.05" rgba="0.3 0.3 0.3 1"/>
    {ball}
  </worldbody>
</mujoco>"""


def red_centroid(img: np.ndarray) -> np.ndarray:
    mask = (img[..., 0] > 150) & (img[..., 1] < 60) & (img[..., 2] < 60)
    assert mask.sum() > 10, "ball not found in the image"
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean(), rows.mean()])


@pytest.mark.parametrize(("x", "y", "z"), [(2.0, 0.0, 0.4), (1.4, 0.25, 0.55), (3.0, -0.6, 0.3)])
def test_point_projects_with_disparity_fb_over_z(tmp_path, x, y, z):
    path = tmp_path / "s.xml"
    path.write_text(SCENE.format(ball=BALL.format(x=x, y=y, z=z)))
    cfg = WorldConfig(camera_fovy_deg=50.0)
    with make_world(path, start=(0, 0, 0), config=cfg) as w:
        frame = w.stereo()
    assert frame.left.shape == (240, 320, 3)
    assert frame.left.dtype == np.uint8
    fx, fy, cx, cy = frame.intrinsics
    assert fx == pytest.approx(120 / math.tan(math.radians(25)))
    # Camera centre from the robot file: 0.15 m ahead of the axle, 0.4 m up, ±b/2 sideways.
    left_c = np.array([0.15, 0.06, 0.4])
    np.testing.assert_allclose(frame.left_pose[:3, 3], left_c, atol=2e-3)
    np.testing.assert_allclose(frame.right_pose[:3, 3], left_c - [0, 0.12, 0], atol=2e-3)
    # OpenCV optical frame of a camera looking along +x: x_cam = -y_world, y_cam = -z_world.
    np.testing.assert_allclose(
        frame.left_pose[:3, :3], [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-3
    )
    depth = x - frame.left_pose[0, 3]
    u_expect = fx * (frame.left_pose[1, 3] - y) / depth + cx
    v_expect = fy * (frame.left_pose[2, 3] - z) / depth + cy
    ul, ur = red_centroid(frame.left), red_centroid(frame.right)
    assert ul[0] == pytest.approx(u_expect, abs=0.5)
    assert ul[1] == pytest.approx(v_expect, abs=0.5)
    assert ul[0] - ur[0] == pytest.approx(fx * frame.baseline / depth, abs=1.0)
    assert abs(ul[1] - ur[1]) < 0.5  # rectified: same row


def test_images_have_no_rays_or_sites_and_renderer_reopens(tmp_path):
    path = tmp_path / "s.xml"
    path.write_text(SCENE.format(ball=""))
    with make_world(path, start=(0, 0, 0)) as w:
        a = w.stereo()
        # Only the grey floor and black sky: no yellow rangefinder lines, no site markers.
        colours = np.unique(a.left.reshape(-1, 3) // 32, axis=0)
        assert np.all(np.abs(colours[:, 0].astype(int) - colours[:, 2]) <= 1)
        w.close()
        b = w.stereo()
        np.testing.assert_array_equal(a.left, b.left)
