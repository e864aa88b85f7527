"""RobotGeometry against the robot MJCF read by hand and against MuJoCo's own contacts."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sonarsift import sim
from sonarsift.sim import RobotGeometry, WorldConfig, make_world, robot_geometry
from sonarsift.sim._assets import asset_path


def _floats(s: str) -> np.ndarray:
    return np.array([float(v) for v in s.split()])


def _hand_extents() -> tuple[float, float, float, float]:
    """(front, back, left, right) of chassis, wheels and caster, from the XML's numbers.

    The wheels are ellipsoids whose own z axis is the robot's y: half-width
    size[2] across, radius size[0] along x. Read here with ElementTree, not MuJoCo.
    """
    root = ET.parse(asset_path("pioneer.xml")).getroot()
    wheel = _floats(root.find(".//default[@class='wheel']/geom").get("size"))
    caster = float(root.find(".//default[@class='caster']/geom").get("size"))
    base = root.find(".//body[@name='base']")
    chassis = base.find("geom[@name='chassis']")
    cpos, csize = _floats(chassis.get("pos")), _floats(chassis.get("size"))
    xs = [cpos[0] - csize[0], cpos[0] + csize[0]]
    ys = [cpos[1] - csize[1], cpos[1] + csize[1]]
    for side in ("left_wheel", "right_wheel"):
        p = _floats(base.find(f"body[@name='{side}']").get("pos"))
        xs += [p[0] - wheel[0], p[0] + wheel[0]]
        ys += [p[1] - wheel[2], p[1] + wheel[2]]
    cp = _floats(base.find("geom[@name='caster']").get("pos"))
    xs += [cp[0] - caster, cp[0] + caster]
    ys += [cp[1] - caster, cp[1] + caster]
    return max(xs), -min(xs), max(ys), -min(ys)


def test_extents_match_the_robot_file():
    g = robot_geometry()
    front, back, left, right = _hand_extents()
    assert (g.front, g.back, g.left, g.right) == pytest.approx((front, back, left, right),
                                                                abs=1e-9)
    assert g.length == pytest.approx(front + back)
    assert g.width == pytest.approx(left + right)
    assert g.half_width == pytest.approx(max(left, right))
    assert g.half_length == pytest.approx((front + back) / 2)


def test_radii_and_polygon_are_consistent():
    g = robot_geometry()
    poly = np.array(g.footprint)
    # Counter-clockwise and convex: every turn is to the left.
    e = np.roll(poly, -1, axis=0) - poly
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    assert np.all(turn > 0)
    assert g.circumscribed_radius == pytest.approx(np.hypot(*poly.T).max())
    # The inscribed disc touches an edge and no edge comes nearer; the circumscribed
    # disc reaches a corner of the bounding box of the extents.
    assert g.inscribed_radius <= min(g.front, g.back, g.left, g.right) + 1e-12
    assert g.circumscribed_radius <= math.hypot(max(g.front, g.back), g.half_width) + 1e-12
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        t = np.clip(-a @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        assert np.linalg.norm(a + t * (b - a)) >= g.inscribed_radius - 1e-9


def test_world_reads_the_same_geometry_whatever_the_sensor_config():
    cfg = WorldConfig(sonar_height=0.15, camera_mount_height=0.5, stereo_baseline=0.2)
    with make_world("office", config=cfg) as w:
        assert w.robot_geometry == robot_geometry()
        g = w.robot_geometry
        assert w.robot_footprint == (-g.back, g.front, -g.right, g.left)


@pytest.mark.parametrize("heading", [0.0, 2.0])
def test_front_extent_is_where_contact_starts(tmp_path, heading):
    """A wall just beyond ``front`` does not touch the robot; one just inside does."""
    g = robot_geometry()
    path = tmp_path / "wall.xml"

    def scene(gap: float) -> str:
        x = gap + 0.05  # the wall's face at ``gap`` ahead of the axle
        c, s = math.cos(heading), math.sin(heading)
        return (
            '<mujoco><compiler angle="radian"/><worldbody>'
            '<light name="l" pos="0 0 5" dir="0 0 -1" directional="true"/>'
            '<geom name="floor" type="plane" size="4 4 0.05"/>'
            f'<geom name="wall" type="box" pos="{x * c} {x * s} 0.5" size="0.05 2 0.5" '
            f'euler="0 0 {heading}"/></worldbody></mujoco>'
        )

    path.write_text(scene(g.front + 0.003))
    with make_world(path, start=(0, 0, heading)) as w:
        assert not w.collided()
    path.write_text(scene(g.front - 0.003))
    with pytest.raises(ValueError, match="wall"):
        make_world(path, start=(0, 0, heading))


def test_turning_in_place_at_turn_clearance_touches_nothing(tmp_path):
    g = robot_geometry()
    r = g.turn_clearance(WorldConfig().sonar_min_range)
    # Four pillars of radius 0.05 whose surfaces are r from the axle.
    pillars = "".join(
        f'<geom name="p{k}" type="cylinder" size="0.05 0.5" '
        f'pos="{(r + 0.05) * math.cos(a)} {(r + 0.05) * math.sin(a)} 0.5"/>'
        for k, a in enumerate(np.linspace(0, 2 * math.pi, 4, endpoint=False) + 0.3)
    )
    path = tmp_path / "pillars.xml"
    path.write_text('<mujoco><worldbody><light name="l" pos="0 0 5" dir="0 0 -1" '
                    'directional="true"/><geom name="floor" type="plane" size="3 3 0.05"/>'
                    f"{pillars}</worldbody></mujoco>")
    with make_world(path, start=(0, 0, 0)) as w:
        for _ in range(40):
            w.step(0.0, 1.5, 0.1)
            assert not w.collided()
        scan = w.sonar()
        # Every echo off the pillars is a valid reading (at or beyond the blind zone).
        assert np.all(scan.ranges[~scan.no_echo] >= w.config.sonar_min_range)


def test_margins_and_bad_input():
    g = robot_geometry()
    assert g.turn_clearance(0.1) == pytest.approx(g.circumscribed_radius + 0.1)
    assert g.passage_width(0.05) == pytest.approx(2 * (g.circumscribed_radius + 0.05))
    with pytest.raises(ValueError, match="resolution"):
        g.passage_width(0.0)
    with pytest.raises(ValueError, match="sonar_min_range"):
        g.turn_clearance(-1.0)
    with pytest.raises(ValueError, match="points"):
        RobotGeometry.from_points([(0, 0), (1, 0)])
    with pytest.raises(ValueError, match="axle"):
        RobotGeometry.from_points([(1, 1), (2, 1), (2, 2), (1, 2)])
    with pytest.raises(ValueError, match="finite"):
        RobotGeometry.from_points([(0, 0), (1, float("nan")), (0, 1)])
    assert "RobotGeometry" in sim.__all__
    assert "robot_geometry" in sim.__all__
