"""The robot's size and shape on the floor, derived once from its compiled MJCF.

Every clearance, door width and gap that depends on the robot starts from a
:class:`RobotGeometry`: :func:`robot_geometry` compiles ``assets/pioneer.xml`` alone (no scene)
and :attr:`sim.World.robot_geometry` reads the same numbers off a compiled world. Nothing here
needs a scene; MuJoCo is imported only when :func:`robot_geometry` first compiles the robot.

Frame: the robot's base frame, x forward, y left, origin at the wheel-axle midpoint (the
centre of rotation, the point :meth:`sim.World.pose` reports), metres.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ._assets import asset_path
from .raster import convex_hull

__all__ = ["RobotGeometry", "robot_geometry"]

#: Digits kept of every extent: the MJCF gives millimetres, and float noise from the
#: kinematics (1e-16 m) would otherwise show in every printed footprint.
_DIGITS = 9

_BOX_SIGNS = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T


@dataclass(frozen=True)
class RobotGeometry:
    """The robot's footprint in its base frame (x forward, y left, origin on the axle midpoint).

    The footprint is the convex hull of the xy bounding boxes of every robot geom that can
    touch the scene (chassis, wheels, caster; not the visual-only geoms): a convex polygon
    that contains the robot's outline at every height, which is what a planner sweeps.

    Attributes
    ----------
    front, back : float
        How far the footprint reaches ahead of and behind the axle, metres (both > 0).
    left, right : float
        How far it reaches to the left (+y) and to the right (−y), metres.
    footprint : tuple of (x, y)
        The polygon's vertices, counter-clockwise.
    circumscribed_radius : float
        Largest distance of the footprint from the axle midpoint: the disc the robot sweeps
        when it turns in place.
    inscribed_radius : float
        Radius of the largest disc about the axle midpoint inside the footprint: an obstacle
        nearer than this to the centre is certainly touching the robot.
    """

    front: float
    back: float
    left: float
    right: float
    footprint: tuple[tuple[float, float], ...]
    circumscribed_radius: float
    inscribed_radius: float

    @classmethod
    def from_points(cls, points) -> RobotGeometry:
        """Geometry of the convex hull of ``points`` ((N, 2) xy in the base frame, metres).

        Raises
        ------
        ValueError
            Fewer than three points, non-finite values, or a hull that does not contain the
            axle midpoint (the robot would not turn about a point of itself).
        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
            raise ValueError(f"robot footprint needs (N >= 3, 2) points, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("robot footprint points must be finite")
        hull = np.round(convex_hull(np.round(pts, _DIGITS)), _DIGITS)
        if len(hull) < 3:
            raise ValueError("robot footprint points are collinear")
        nxt = np.roll(hull, -1, axis=0)
        edge = nxt - hull
        # Signed distance of the origin from every CCW edge (> 0: inside).
        inside = (edge[:, 0] * -hull[:, 1] - edge[:, 1] * -hull[:, 0]) / np.hypot(*edge.T)
        if not np.all(inside > 0):
            raise ValueError("robot footprint must contain the axle midpoint (0, 0)")
        return cls(
            front=float(hull[:, 0].max()),
            back=float(-hull[:, 0].min()),
            left=float(hull[:, 1].max()),
            right=float(-hull[:, 1].min()),
            footprint=tuple((float(x), float(y)) for x, y in hull),
            circumscribed_radius=round(float(np.hypot(*hull.T).max()), _DIGITS),
            inscribed_radius=round(float(inside.min()), _DIGITS),
        )

    @classmethod
    def from_model(cls, model, data, base_body: int, geoms) -> RobotGeometry:
        """Geometry of the given geoms of a compiled model, in the frame of body ``base_body``.

        ``data`` must hold the model's kinematics (``mujoco.mj_kinematics``); ``geoms`` are the
        ids of the robot's collision geoms. Each geom contributes the corners of its own
        bounding box (``model.geom_aabb``).
        """
        R0 = np.asarray(data.xmat[base_body]).reshape(3, 3)
        p0 = np.asarray(data.xpos[base_body])
        pts = []
        for g in geoms:
            corners = model.geom_aabb[g, :3] + _BOX_SIGNS * model.geom_aabb[g, 3:]
            world = data.geom_xpos[g] + corners @ data.geom_xmat[g].reshape(3, 3).T
            pts.append((world - p0) @ R0)
        if not pts:
            raise ValueError("the robot has no collision geoms")
        return cls.from_points(np.concatenate(pts)[:, :2])

    @property
    def length(self) -> float:
        """Front-to-back extent, metres."""
        return self.front + self.back

    @property
    def width(self) -> float:
        """Side-to-side extent, metres."""
        return self.left + self.right

    @property
    def half_length(self) -> float:
        """Half of :attr:`length`, metres."""
        return self.length / 2

    @property
    def half_width(self) -> float:
        """Largest sideways reach from the axle midpoint, ``max(left, right)``, metres."""
        return max(self.left, self.right)

    def turn_clearance(self, sonar_min_range: float) -> float:
        """Clearance around the axle midpoint for turning in place with every sonar reading valid.

        ``circumscribed_radius + sonar_min_range``: the transducers sit on the chassis, inside
        the circumscribed disc, so an obstacle this far from the centre stays at least the
        sonar's blind zone μ from each of them while the robot turns (fusion drops readings
        below μ). Used for start poses, goals and survey waypoints.
        """
        mu = float(sonar_min_range)
        if not (math.isfinite(mu) and mu >= 0):
            raise ValueError(f"sonar_min_range must be >= 0, got {sonar_min_range!r}")
        return self.circumscribed_radius + mu

    def passage_width(self, resolution: float) -> float:
        """Narrowest opening a grid of ``resolution`` is sure to show passable for the robot.

        ``2 · (circumscribed_radius + resolution)``. An opening counts as passable where some
        free cell's centre lies more than ``circumscribed_radius`` from every occupied cell's
        centre (the robot can turn there). The exact-overlap raster marks every cell a jamb
        reaches into, so each jamb's nearest occupied centre may lie up to half a cell inside
        the opening, and the free centres may miss its middle by half a cell: a cell per side.
        """
        res = float(resolution)
        if not (math.isfinite(res) and res > 0):
            raise ValueError(f"resolution must be > 0, got {resolution!r}")
        return 2.0 * (self.circumscribed_radius + res)


@functools.cache
def robot_geometry() -> RobotGeometry:
    """Geometry of the built-in robot (``assets/pioneer.xml`` compiled alone, once per process).

    Equal to :attr:`sim.World.robot_geometry` of any world: ``make_world`` moves the sonars and
    cameras, never a collision geom.

    Examples
    --------
    >>> g = robot_geometry()
    >>> round(g.front + g.back, 3)
    0.45
    """
    import mujoco  # sim/__init__ has chosen the GL backend before this runs

    model = mujoco.MjModel.from_xml_path(str(asset_path("pioneer.xml")))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
    robot = model.body_rootid[model.geom_bodyid] == base
    collide = (model.geom_contype | model.geom_conaffinity) != 0
    return RobotGeometry.from_model(model, data, base, np.flatnonzero(robot & collide))
