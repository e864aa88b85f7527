"""Scene layouts: the data type, its MJCF writer and checks, the built-in office, random offices.

A layout is plain Python data (:class:`Layout`): upright boxes and cylinders, the rooms, the
doors, a survey route (possibly empty), a start pose and a goal. :func:`layout_to_mjcf` writes
it as a static MJCF scene of the kind ``sim.make_world`` accepts (docs/world.md, "Bring your
own scene"): named box/cylinder geoms rotated about z only, a floor plane named ``"floor"``, a
light, ``<custom>`` numerics ``start``, ``goal`` and (when the layout has one)
``survey_route``; no robot.
:func:`generate_layout` draws a connected office from a seed and :func:`random_office` returns
its MJCF text, which ``sim.make_world(scene="random")`` attaches the robot to; the other
scene families (corridor, clutter, maze, rooms) are drawn in ``sim.families`` from the
building blocks here.

Frames and units: metres, x/y on the floor, z up, yaw in radians CCW about +z. A layout of
size ``(W, H)`` spans ``x in [0, W]``, ``y in [0, H]``: the floor's lower-left corner is at the
origin and the outer walls' outer faces lie on the border.

Margins come from the robot (:data:`ROBOT`, ``sim.robot_geometry()``) and the sensors
(``sim.WorldConfig`` defaults), never from a scene. Connectivity by construction: doors are at
least :data:`MIN_DOOR` wide, every room has a door onto the corridor, which runs the whole
length of the building, furniture stands only against room walls, outside the clearance zones
in front of doors and around the room centre, and any gap it leaves to another piece or to a
wall is either closed (flush) or at least :data:`MIN_GAP` wide. :func:`generate_layout` then
checks the result with :func:`check_layout` on the exact-overlap raster that
``World.ground_truth`` uses (``sim.raster``) and drops furniture until it holds.

Building a layout compiles no scene: the robot's geometry comes from compiling
``assets/pioneer.xml`` alone, once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple
from xml.sax.saxutils import escape

import numpy as np
from scipy import ndimage

from ..fusion.types import GridSpec
from . import raster
from ._assets import assets_dir
from .config import WorldConfig
from .robot import robot_geometry

__all__ = [
    "CHECK_RESOLUTION",
    "MIN_DOOR",
    "MIN_GAP",
    "OFFICE_HEADER",
    "PANEL_MAX",
    "PERIODIC_MATERIALS",
    "ROBOT",
    "ROUTE_CLEARANCE",
    "TEXTURE_DIR",
    "TRUTH_BAND",
    "WALL_MATERIALS",
    "WALL_T",
    "Box",
    "Cylinder",
    "Door",
    "Layout",
    "Room",
    "check_layout",
    "desk_parts",
    "drop_last_piece",
    "furnish_room",
    "generate_layout",
    "layout_solids",
    "layout_to_mjcf",
    "office_layout",
    "partition_widths",
    "place_parts",
    "random_office",
    "rasterize",
    "rects_overlap",
    "solid_block",
    "transpose_layout",
    "wall_boxes",
]

TEXTURE_DIR = assets_dir() / "textures"
"""The PNG textures written by ``assets/make_textures.py`` (checkout or installed wheel)."""

ROBOT = robot_geometry()
"""The built-in robot's footprint and radii (``sim.RobotGeometry``): every margin below."""
_SENSORS = WorldConfig()
TRUTH_BAND = (_SENSORS.sonar_height - _SENSORS.truth_band,
              _SENSORS.sonar_height + _SENSORS.truth_band)
"""Height band (m) of the default ground truth, ``sonar_height ± truth_band``: what the checks
rasterize, so they see the scene as ``World.ground_truth`` does."""
CHECK_RESOLUTION = 0.05
"""Cell size (m) of the raster the layouts are checked on (``World.ground_truth``'s default)."""
MIN_DOOR = round(2 * ROBOT.length, 3)
"""Narrowest office door (m): twice the robot's length. That is wider than the footprint's
diagonal, so the robot drives through at whatever heading it arrives with, and than its
turning diameter, so it can turn in the doorway, with room left for a planner's inflation."""
MIN_GAP = math.ceil(ROBOT.passage_width(CHECK_RESOLUTION) / CHECK_RESOLUTION - 1e-9) \
    * CHECK_RESOLUTION
"""Smallest gap (m) a piece of furniture may leave open to a wall or another piece.

Anything narrower is closed instead (flush), so the layout never has slots the robot could
half-enter: the robot's passage width on the check raster (``RobotGeometry.passage_width``,
its turning diameter plus a cell each side), rounded up to whole cells."""
WALL_T = 0.1
"""Wall thickness (m)."""
PANEL_MAX = 1.5
"""Longest wall panel (m). Cube textures stretch the whole image over each box face
(``texuniform="false"``), so long walls are split into panels to keep texels ~1 cm."""
ROUTE_CLEARANCE = ROBOT.turn_clearance(_SENSORS.sonar_min_range)
"""Distance (m) every survey-route waypoint, the start and the goal keep from obstacles: the
robot can turn in place there with every sonar outside its blind zone
(``RobotGeometry.turn_clearance``)."""

WALL_MATERIALS = ("plaster_a", "brick", "plaster_b", "poster_a", "plaster_a", "poster_d",
                  "plaster_b", "poster_c")
"""Materials cycled over wall panels: mostly plaster and brick with posters between."""


class Box(NamedTuple):
    """An upright box: centre ``(cx, cy)``, half sizes ``hx, hy`` in its own frame.

    It spans ``z in [z0, z0 + height]`` and is rotated by ``yaw`` (rad) about +z.
    """

    name: str
    cx: float
    cy: float
    hx: float
    hy: float
    height: float
    yaw: float
    material: str
    z0: float = 0.0


class Cylinder(NamedTuple):
    """An upright cylinder of ``radius`` spanning ``z in [z0, z0 + height]``."""

    name: str
    cx: float
    cy: float
    radius: float
    height: float
    material: str
    z0: float = 0.0


class Room(NamedTuple):
    """A room's free interior rectangle (inside the wall faces)."""

    name: str
    xmin: float
    ymin: float
    xmax: float
    ymax: float

    @property
    def centre(self) -> tuple[float, float]:
        """Centre of the interior rectangle."""
        return (0.5 * (self.xmin + self.xmax), 0.5 * (self.ymin + self.ymax))


class Door(NamedTuple):
    """A doorway: centre ``(x, y)`` in the wall, clear ``width``, wall direction ``axis``.

    ``axis`` is ``"x"`` for a gap in a wall running along x, ``"y"`` for one along y.
    ``rooms`` names the two spaces it joins.
    """

    name: str
    x: float
    y: float
    width: float
    axis: str
    rooms: tuple[str, str]


@dataclass(frozen=True)
class Layout:
    """A static scene as plain data (see the module docstring for frames).

    Attributes
    ----------
    size : (W, H) floor size in metres; the floor spans ``[0, W] x [0, H]``.
    boxes, cylinders : the static geometry (walls and furniture).
    rooms, doors : the room interiors (an office's corridor included, named ``"corridor"``)
        and doors; may be empty (a maze, an open hall).
    route : survey waypoints (N, 2) visiting every room through its door; empty for scenes
        the robot explores by itself (no ``survey_route`` in their MJCF).
    start : (x, y, θ) start pose; goal : (x, y). Both on the floor.
    name : the MJCF model name.
    wall_height : height of the walls, metres.
    seed : the generator's seed, None for a hand-made layout.
    """

    size: tuple[float, float]
    boxes: tuple[Box, ...]
    cylinders: tuple[Cylinder, ...]
    rooms: tuple[Room, ...]
    doors: tuple[Door, ...]
    route: tuple[tuple[float, float], ...]
    start: tuple[float, float, float]
    goal: tuple[float, float]
    name: str = "office"
    wall_height: float = 2.0
    seed: int | None = field(default=None)

    def __post_init__(self) -> None:
        w, h = self.size
        if not (w > 0 and h > 0):
            raise ValueError(f"Layout size must be positive, got {self.size}")
        names = [b.name for b in self.boxes] + [c.name for c in self.cylinders]
        if len(set(names)) != len(names) or "floor" in names:
            raise ValueError("Layout geom names must be unique and not 'floor'")
        for what, (x, y) in (("start", self.start[:2]), ("goal", self.goal)):
            if not (0.0 < x < w and 0.0 < y < h):
                raise ValueError(f"Layout {what} ({x}, {y}) is off the floor [0, {w}] x [0, {h}]")
        if len(self.start) != 3:
            raise ValueError(f"Layout start must be (x, y, theta), got {self.start}")


# --------------------------------------------------------------------------- geometry helpers


def wall_boxes(name: str, x0: float, y0: float, x1: float, y1: float, height: float,
               gaps: list[tuple[float, float]] | tuple = (), mat_offset: int = 0) -> list[Box]:
    """Axis-aligned wall from (x0, y0) to (x1, y1) along its centreline, with door gaps.

    ``gaps`` are (lo, hi) intervals along the wall's axis that stay open. The solid pieces
    are split into panels no longer than :data:`PANEL_MAX`.
    """
    horizontal = abs(y1 - y0) < 1e-9
    lo, hi = (min(x0, x1), max(x0, x1)) if horizontal else (min(y0, y1), max(y0, y1))
    pieces = []
    cur = lo
    for g0, g1 in sorted(gaps):
        if g0 > cur + 1e-9:
            pieces.append((cur, g0))
        cur = max(cur, g1)
    if hi > cur + 1e-9:
        pieces.append((cur, hi))
    boxes = []
    k = 0
    for a, b in pieces:
        n = max(1, math.ceil((b - a) / PANEL_MAX - 1e-9))
        step = (b - a) / n
        for i in range(n):
            c = a + (i + 0.5) * step
            mat = WALL_MATERIALS[(mat_offset + k) % len(WALL_MATERIALS)]
            if horizontal:
                boxes.append(Box(f"{name}_{k}", c, y0, step / 2, WALL_T / 2, height, 0.0, mat))
            else:
                boxes.append(Box(f"{name}_{k}", x0, c, WALL_T / 2, step / 2, height, 0.0, mat))
            k += 1
    return boxes


def place_parts(parts: list[tuple[str, float, float, float, float, float, float, str]],
               cx: float, cy: float, facing: int, prefix: str) -> list[Box]:
    """Place furniture parts given in a local frame (x along the piece, +y towards its back).

    ``facing`` in {0, 1, 2, 3} turns the piece by ``facing * 90°`` so its back faces
    +y, -x, -y, +x respectively; quarter turns keep the boxes axis-aligned (yaw 0), which
    rasterizes exactly.
    """
    out = []
    for (suffix, lx, ly, hx, hy, z0, hz, mat) in parts:
        c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][facing]
        x = cx + c * lx - s * ly
        y = cy + s * lx + c * ly
        hxx, hyy = (hx, hy) if facing % 2 == 0 else (hy, hx)
        out.append(Box(f"{prefix}_{suffix}", x, y, hxx, hyy, hz, 0.0, mat, z0))
    return out


def desk_parts(prefix: str, cx: float, cy: float, length: float, depth: float, facing: int,
               mat: str = "wood_a") -> list[Box]:
    """Build a desk: top slab, drawer pedestal at one end, side panel, modesty panel.

    The pedestal, side panel and modesty panel reach the floor, so they cut the sonar band
    (0.15-0.25 m) and ground truth sees the desk's outline; the knee space under the top is
    open at the front (wider than the robot), the way a real desk is.
    """
    L, D = length / 2, depth / 2
    ped = 0.2
    parts = [
        ("top", 0.0, 0.0, L, D, 0.72, 0.03, mat),
        ("pedestal", L - ped, 0.0, ped, D - 0.01, 0.0, 0.71, "wood_b"),
        ("side", -L + 0.015, 0.0, 0.015, D - 0.01, 0.0, 0.71, mat),
        ("modesty", -ped, D - 0.03, L - ped - 0.03, 0.01, 0.05, 0.66, mat),
    ]
    return place_parts(parts, cx, cy, facing, prefix)


def solid_block(prefix: str, cx: float, cy: float, length: float, depth: float,
                height: float, facing: int, mat: str) -> list[Box]:
    """Build a solid block (cabinet, bookshelf, lab bench) with its back towards ``facing``."""
    return place_parts([("body", 0.0, 0.0, length / 2, depth / 2, 0.0, height, mat)],
                      cx, cy, facing, prefix)


# --------------------------------------------------------------------------- the built-in office


def office_layout() -> Layout:
    """Describe the built-in office/laboratory (``assets/office.xml``), 10 m x 8 m.

    A corridor runs west-east across the building (free y in [3.25, 4.75]). South of it are
    lab A (x 0.1-3.45), office B (3.55-6.45) and office C (6.55-9.9); north are lab D
    (0.1-5.45, with a round pillar) and office E (5.55-9.9, with a square pillar). Every room
    has a 1.0 m door onto the corridor; a 1.0 m connecting door joins A and B. Start is in
    lab A, goal in office E across the corridor, as in the paper's experiment (figs. 5-9).
    """
    H = 2.0
    t = WALL_T
    W_, H_ = 10.0, 8.0
    yc_s, yc_n = 3.2, 4.8  # corridor wall centrelines
    boxes: list[Box] = []
    # Outer walls: outer faces on the border.
    boxes += wall_boxes("wall_south", 0.0, t / 2, W_, t / 2, H, mat_offset=0)
    boxes += wall_boxes("wall_north", 0.0, H_ - t / 2, W_, H_ - t / 2, H, mat_offset=3)
    boxes += wall_boxes("wall_west", t / 2, t, t / 2, H_ - t, H, mat_offset=5)
    boxes += wall_boxes("wall_east", W_ - t / 2, t, W_ - t / 2, H_ - t, H, mat_offset=2)
    # Corridor walls with the doors (x intervals).
    doors_s = {"lab_a": (2.2, 3.2), "office_b": (4.5, 5.5), "office_c": (7.2, 8.2)}
    doors_n = {"lab_d": (1.3, 2.3), "office_e": (7.6, 8.6)}
    boxes += wall_boxes("wall_corridor_s", t, yc_s, W_ - t, yc_s, H, list(doors_s.values()), 1)
    boxes += wall_boxes("wall_corridor_n", t, yc_n, W_ - t, yc_n, H, list(doors_n.values()), 4)
    # Partitions (the A-B one with a connecting door at y 0.9-1.9).
    boxes += wall_boxes("wall_ab", 3.5, t, 3.5, yc_s - t / 2, H, [(0.9, 1.9)], 6)
    boxes += wall_boxes("wall_bc", 6.5, t, 6.5, yc_s - t / 2, H, mat_offset=1)
    boxes += wall_boxes("wall_de", 5.5, yc_n + t / 2, 5.5, H_ - t, H, mat_offset=7)

    # Furniture: against walls, clear of doors and room centres.
    # Lab A (x 0.1-3.45, y 0.1-3.15): two desks on the south wall, a shelf on the west wall.
    boxes += desk_parts("desk_a1", 0.9, 0.1 + 0.35, 1.4, 0.7, 2)
    boxes += solid_block("shelf_a1", 0.1 + 0.175, 2.3, 1.2, 0.35, 1.9, 1, "poster_b")
    boxes += solid_block("cabinet_a1", 1.2, 3.15 - 0.225, 0.9, 0.45, 1.1, 0, "wood_b")
    # Office B (x 3.55-6.45): a desk on the south wall, a cabinet on the east wall.
    boxes += desk_parts("desk_b1", 5.3, 0.1 + 0.35, 1.4, 0.7, 2)
    boxes += solid_block("cabinet_b1", 6.45 - 0.225, 2.2, 0.8, 0.45, 1.2, 3, "wood_a")
    # Office C (x 6.55-9.9): desk on the east wall, bookshelf on the south wall,
    # a cabinet turned 30° in the north-east corner area (the one non-axis-aligned piece).
    boxes += desk_parts("desk_c1", 9.9 - 0.35, 1.6, 1.5, 0.7, 3)
    boxes += solid_block("shelf_c1", 7.4, 0.1 + 0.175, 1.4, 0.35, 1.9, 2, "poster_c")
    boxes.append(Box("cabinet_c2_body", 9.25, 2.6, 0.4, 0.225, 1.0, math.radians(30), "wood_b"))
    # Lab D (x 0.1-5.45, y 4.85-7.9): a lab bench along the north wall, two desks
    # back to back against the partition, a bookshelf on the west wall, a round pillar.
    boxes += solid_block("bench_d1", 2.0, 7.9 - 0.35, 2.0, 0.7, 0.9, 0, "plaster_b")
    boxes += desk_parts("desk_d1", 5.45 - 0.35, 7.9 - 0.7, 1.4, 0.7, 3)
    boxes += solid_block("shelf_d1", 0.1 + 0.175, 6.1, 1.0, 0.35, 1.8, 1, "poster_a")
    boxes += solid_block("cabinet_d1", 4.0, 4.85 + 0.225, 0.9, 0.45, 1.2, 2, "wood_a")
    # Office E (x 5.55-9.9): desk on the north wall, cabinet on the east wall, square pillar.
    boxes += desk_parts("desk_e1", 7.0, 7.9 - 0.35, 1.6, 0.7, 0)
    boxes += solid_block("shelf_e1", 9.9 - 0.175, 5.8, 1.2, 0.35, 1.9, 3, "poster_d")
    boxes.append(Box("pillar_e1", 8.3, 6.3, 0.15, 0.15, H, 0.0, "plaster_a"))
    cylinders = (Cylinder("pillar_d1", 3.3, 6.4, 0.18, H, "poster_b"),)

    rooms = (
        Room("corridor", t, yc_s + t / 2, W_ - t, yc_n - t / 2),
        Room("lab_a", t, t, 3.5 - t / 2, yc_s - t / 2),
        Room("office_b", 3.5 + t / 2, t, 6.5 - t / 2, yc_s - t / 2),
        Room("office_c", 6.5 + t / 2, t, W_ - t, yc_s - t / 2),
        Room("lab_d", t, yc_n + t / 2, 5.5 - t / 2, H_ - t),
        Room("office_e", 5.5 + t / 2, yc_n + t / 2, W_ - t, H_ - t),
    )
    doors = tuple(
        [Door(f"door_{r}", 0.5 * (a + b), yc_s, b - a, "x", (r, "corridor"))
         for r, (a, b) in doors_s.items()]
        + [Door(f"door_{r}", 0.5 * (a + b), yc_n, b - a, "x", (r, "corridor"))
           for r, (a, b) in doors_n.items()]
        + [Door("door_lab_a_office_b", 3.5, 1.4, 1.0, "y", ("lab_a", "office_b"))]
    )
    yc = 0.5 * (yc_s + yc_n)
    # Survey route: west end of the corridor, then into each room through its door and back.
    route = [
        (0.7, yc),
        (1.8, yc), (1.8, 5.6), (2.4, 5.8), (4.2, 5.8), (4.2, 7.0), (3.4, 7.0),  # lab D,
        (2.4, 6.6), (1.8, 5.6), (1.8, yc),                                     # round the pillar
        (2.7, yc), (2.7, 2.5), (2.0, 1.6), (2.7, 1.4), (4.3, 1.4),              # lab A -> B
        (5.0, 1.9), (5.0, yc),                                                  # office B
        (7.7, yc), (7.7, 2.4), (8.0, 1.3), (7.7, 2.4), (7.7, yc),               # office C
        (8.1, yc), (8.1, 5.6), (7.2, 6.4), (6.3, 5.8), (8.9, 5.6), (8.1, 5.6),  # office E
        (8.1, yc), (9.3, yc),
    ]
    return Layout(
        size=(W_, H_), boxes=tuple(boxes), cylinders=cylinders, rooms=rooms, doors=doors,
        route=tuple(route), start=(1.5, 1.8, math.pi / 2), goal=(7.0, 6.4),
        name="sonarsift_office", wall_height=H,
    )


# --------------------------------------------------------------------------- MJCF output

_ASSET_TEXTURES = ("poster_a", "poster_b", "poster_c", "poster_d", "plaster_a", "plaster_b",
                   "brick", "wood_a", "wood_b")

PERIODIC_MATERIALS = ("checker", "stripes")
"""Box materials with a periodic pattern (MuJoCo's builtin checker, no image file): small
black-and-white checks, or vertical stripes. One period of either is the stereo baseline, so
the right camera sees the pattern exactly as the left one does, shifted by one period: a
feature matches equally well at its true disparity and one period off, at every depth. Each
box gets its own repeat count (``layout_to_mjcf``), so the period holds on any panel size."""

#: One period of the periodic patterns, metres: the default stereo baseline (see above).
_PERIOD = WorldConfig().stereo_baseline


def _periodic_material(box: Box) -> tuple[str, str]:
    """Name and texrepeat of the material that gives ``box`` its periodic pattern."""
    nx = max(1, round(2 * max(box.hx, box.hy) / _PERIOD))
    if box.material == "stripes":
        # The builtin checker's first row only: alternating columns, no seam.
        return f"stripes_{nx}", f"{nx} 0.5"
    nz = max(1, round(box.height / _PERIOD))
    return f"checker_{nx}x{nz}", f"{nx} {nz}"


def _asset_block(indent: str = "  ", periodic: dict[str, str] | None = None) -> str:
    """Return the <asset> block of office.xml and every generated scene.

    ``periodic`` maps material names to texrepeat strings of the periodic materials the
    scene uses (none in the office and the random offices).
    """
    i1, i2 = indent, indent * 2
    lines = [f"{i1}<asset>"]
    lines.append(
        f'{i2}<texture name="floor_tiles" type="2d" builtin="checker" width="256" height="256" '
        'rgb1="0.62 0.6 0.56" rgb2="0.5 0.48 0.45" mark="random" random="0.08" '
        'markrgb="0.3 0.3 0.3"/>')
    for tex in _ASSET_TEXTURES:
        lines.append(f'{i2}<texture name="{tex}" type="cube" file="{tex}.png"/>')
    lines.append(f'{i2}<material name="floor" texture="floor_tiles" texuniform="true" '
                 'texrepeat="1 1" reflectance="0"/>')
    for tex in _ASSET_TEXTURES:
        lines.append(f'{i2}<material name="{tex}" texture="{tex}" texuniform="false" '
                     'specular="0.1" shininess="0.1"/>')
    if periodic:
        lines.append(f'{i2}<texture name="periodic" type="2d" builtin="checker" width="64" '
                     'height="64" rgb1="0.85 0.85 0.82" rgb2="0.1 0.1 0.1"/>')
        for name, repeat in sorted(periodic.items()):
            lines.append(f'{i2}<material name="{name}" texture="periodic" texuniform="false" '
                         f'texrepeat="{repeat}" specular="0.1" shininess="0.1"/>')
    lines.append(f"{i1}</asset>")
    return "\n".join(lines)


def _f(v: float) -> str:
    """Compact float formatting (mm precision is plenty for a building)."""
    s = f"{v:.4f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def layout_to_mjcf(layout: Layout, *, texturedir: str | Path | None = None,
                   header: str | None = None) -> str:
    """Write a :class:`Layout` as a static MJCF scene (MuJoCo XML text).

    Parameters
    ----------
    layout : Layout
        The scene.
    texturedir : str or Path, optional
        Where the PNG textures are; default the absolute :data:`TEXTURE_DIR`, so the text
        compiles from a string anywhere. ``assets/office.xml`` uses ``"textures"``, relative
        to its own folder.
    header : str, optional
        A comment put at the top of the file.

    Returns
    -------
    str
        The XML, 2-space indented, every texture, material, geom and light named.
    """
    tdir = str(TEXTURE_DIR if texturedir is None else texturedir)
    w, h = layout.size
    out = []
    if header:
        out.append("<!--\n" + header.rstrip() + "\n-->")
    out.append(f'<mujoco model="{escape(layout.name)}">')
    out.append(f'  <compiler angle="radian" texturedir="{escape(tdir)}"/>')
    out.append("")
    out.append("  <visual>")
    # Headlight plus one directional light, no shadows: cheap to render offscreen.
    out.append('    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" '
               'specular="0 0 0"/>')
    out.append('    <quality shadowsize="0"/>')
    out.append("  </visual>")
    out.append("")
    periodic = dict(_periodic_material(b) for b in layout.boxes
                    if b.material in PERIODIC_MATERIALS)
    out.append(_asset_block(periodic=periodic))
    out.append("")
    out.append("  <default>")
    out.append("    <default class=\"visual\">")
    out.append('      <geom contype="0" conaffinity="0" group="2"/>')
    out.append("    </default>")
    out.append("    <default class=\"collision\">")
    # Scene geoms are seen and felt: one geom both renders (group 0) and collides.
    out.append('      <geom group="0" contype="1" conaffinity="1" condim="3" friction="0.8"/>')
    out.append("    </default>")
    out.append("  </default>")
    out.append("")
    out.append("  <worldbody>")
    out.append(f'    <light name="sun" directional="true" castshadow="false" pos="{_f(w / 2)} '
               f'{_f(h / 2)} 6" dir="0.3 0.2 -1" diffuse="0.55 0.55 0.55" specular="0 0 0"/>')
    out.append(f'    <geom name="floor" class="collision" type="plane" '
               f'pos="{_f(w / 2)} {_f(h / 2)} 0" size="{_f(w / 2)} {_f(h / 2)} 0.05" '
               'material="floor"/>')
    for b in layout.boxes:
        rot = f' euler="0 0 {_f(b.yaw)}"' if abs(b.yaw) > 1e-12 else ""
        mat = _periodic_material(b)[0] if b.material in PERIODIC_MATERIALS else b.material
        out.append(
            f'    <geom name="{escape(b.name)}" class="collision" type="box" '
            f'pos="{_f(b.cx)} {_f(b.cy)} {_f(b.z0 + b.height / 2)}" '
            f'size="{_f(b.hx)} {_f(b.hy)} {_f(b.height / 2)}"{rot} material="{mat}"/>')
    for c in layout.cylinders:
        out.append(
            f'    <geom name="{escape(c.name)}" class="collision" type="cylinder" '
            f'pos="{_f(c.cx)} {_f(c.cy)} {_f(c.z0 + c.height / 2)}" '
            f'size="{_f(c.radius)} {_f(c.height / 2)}" material="{c.material}"/>')
    out.append("  </worldbody>")
    out.append("")
    out.append("  <custom>")
    if layout.route:
        route = " ".join(f"{_f(x)} {_f(y)}" for x, y in layout.route)
        out.append(f'    <numeric name="survey_route" data="{route}"/>')
    out.append(f'    <numeric name="start" data="{" ".join(_f(v) for v in layout.start)}"/>')
    out.append(f'    <numeric name="goal" data="{" ".join(_f(v) for v in layout.goal)}"/>')
    out.append("  </custom>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- rasterization


def layout_solids(layout: Layout) -> list[raster.Solid]:
    """Return the layout's boxes and cylinders as rasterizer solids (``sim.raster``)."""
    return [raster.upright_box(b.cx, b.cy, b.hx, b.hy, b.z0, b.height, b.yaw, b.name)
            for b in layout.boxes] + [
        raster.upright_cylinder(c.cx, c.cy, c.radius, c.z0, c.height, c.name)
        for c in layout.cylinders]


def rasterize(layout: Layout, resolution: float = CHECK_RESOLUTION, *,
              z_band: tuple[float, float] | None = None) -> np.ndarray:
    """Occupancy of the geoms that cut the height band ``z_band``, on a grid over the floor.

    Cell ``(row, col)`` has centre ``((col + 0.5) * res, (row + 0.5) * res)`` (GridSpec with
    origin (0, 0), row = y). A cell is occupied when it overlaps a footprint: the exact
    rasterizer of ``sim.raster``, so with the default band (:data:`TRUTH_BAND`) this is
    ``World.ground_truth(resolution)`` of the layout's scene, built without MuJoCo.

    Returns
    -------
    numpy.ndarray
        (rows, cols) bool.
    """
    try:
        res = float(resolution)
    except (TypeError, ValueError):
        raise ValueError(f"resolution must be a number, got {resolution!r}") from None
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"resolution must be positive, got {resolution!r}")
    w, h = layout.size
    spec = GridSpec.from_bounds(0.0, 0.0, w, h, res)
    return raster.rasterize(layout_solids(layout), spec, TRUTH_BAND if z_band is None else z_band)


def check_layout(layout: Layout, resolution: float = CHECK_RESOLUTION, *,
                 min_door: float | None = None) -> list[str]:
    """List what keeps ``layout`` from being connected for the robot (empty: nothing).

    On :func:`rasterize`'s grid: the cells whose centre lies more than the robot's
    circumscribed radius from every occupied cell's centre (where it can turn in place)
    must form one region (8-connected: diagonal steps count, as for the env's reachability
    and the planners' moves) holding the start, the goal, every door's centre and
    every survey waypoint; start, goal and waypoints keep :data:`ROUTE_CLEARANCE`; every
    route leg stays in that region; every door is at least ``min_door`` wide (default the
    robot's passage width on this grid, ``RobotGeometry.passage_width``).

    Returns
    -------
    list of str
        One line per problem.
    """
    res = float(resolution)
    occ = rasterize(layout, res)
    dist = raster.clearance(occ, res)
    passable = dist > ROBOT.circumscribed_radius
    labels, n = ndimage.label(passable, structure=np.ones((3, 3), bool))
    problems = []
    if n != 1:
        sizes = np.bincount(labels.ravel())[1:]
        problems.append(f"free space for the robot has {n} regions (cells {sorted(sizes)[::-1]})")
    rows, cols = occ.shape

    def cell(x: float, y: float) -> tuple[int, int]:
        return min(max(int(y / res), 0), rows - 1), min(max(int(x / res), 0), cols - 1)

    main = np.argmax(np.bincount(labels.ravel())[1:]) + 1 if n else 0
    points = [("start", layout.start[:2]), ("goal", layout.goal)]
    points += [(f"waypoint {k}", p) for k, p in enumerate(layout.route)]
    for what, (x, y) in points:
        r, c = cell(x, y)
        if labels[r, c] != main:
            problems.append(f"{what} ({x:.2f}, {y:.2f}) is not in the robot's free space")
        elif dist[r, c] < ROUTE_CLEARANCE:
            problems.append(f"{what} ({x:.2f}, {y:.2f}) is only {dist[r, c]:.2f} m clear "
                            f"(needs {ROUTE_CLEARANCE:.2f})")
    need = ROBOT.passage_width(res) if min_door is None else float(min_door)
    for d in layout.doors:
        if d.width < need - 1e-9:
            problems.append(f"{d.name} is {d.width:.3f} m wide (needs {need:.3f})")
        r, c = cell(d.x, d.y)
        if labels[r, c] != main:
            problems.append(f"{d.name} at ({d.x:.2f}, {d.y:.2f}) is blocked for the robot")
    # Every route leg keeps the robot clear (sampled every half cell).
    for (x0, y0), (x1, y1) in zip(layout.route[:-1], layout.route[1:], strict=True):
        n_s = max(2, int(math.hypot(x1 - x0, y1 - y0) / (res / 2)))
        t = np.linspace(0.0, 1.0, n_s)
        rr = ((y0 + t * (y1 - y0)) / res).astype(int)
        cc = ((x0 + t * (x1 - x0)) / res).astype(int)
        if np.any(labels[rr, cc] != main):
            problems.append(f"route leg ({x0:.2f}, {y0:.2f}) -> ({x1:.2f}, {y1:.2f}) "
                            "leaves the robot's free space")
    return problems


# --------------------------------------------------------------------------- the generator


def partition_widths(rng: np.random.Generator, length: float, wmin: float, wmax: float
                     ) -> list[float]:
    """Split ``length`` into room widths, each at least ``wmin`` and about at most ``wmax``."""
    n_lo = max(1, math.ceil(length / wmax))
    n_hi = max(n_lo, math.floor(length / wmin))
    n = int(rng.integers(n_lo, n_hi + 1))
    extra = length - n * wmin
    share = rng.dirichlet(np.full(n, 3.0)) if n > 1 else np.ones(1)
    return list(wmin + extra * share)


def rects_overlap(a: tuple[float, float, float, float], b: tuple[float, float, float, float],
                  margin: float) -> bool:
    """Axis-aligned rectangles (xmin, ymin, xmax, ymax) closer than ``margin``."""
    return not (a[2] + margin <= b[0] or b[2] + margin <= a[0]
                or a[3] + margin <= b[1] or b[3] + margin <= a[1])


def generate_layout(seed: int, *, size: tuple[float, float] = (10.0, 8.0),
                    furniture: bool = True) -> Layout:
    """Draw a connected office layout from ``seed``.

    A corridor (horizontal or vertical, 1.4-1.9 m wide) runs the full length of the building;
    rooms 2.5-4.5 m wide line one or both sides; each room has a door (0.9-1.2 m) onto the
    corridor at a random position, neighbouring rooms sometimes a connecting door; desks,
    cabinets and bookshelves stand against room walls outside the doors' and the room
    centre's clearance zones, and some rooms get a pillar. The survey route runs along the
    corridor and into every room through its door; start and goal lie in rooms on opposite
    sides of the corridor where there are two sides (else in two different rooms).

    Parameters
    ----------
    seed : int
        Seed of the ``numpy.random.Generator`` that draws everything.
    size : (float, float)
        Building size (W, H) in metres, each between 6 and 30.
    furniture : bool
        Place furniture (default True).

    Returns
    -------
    Layout
        Same seed and size, same layout.
    """
    w_req, h_req = (float(v) for v in size)
    if not (6.0 <= w_req <= 30.0 and 6.0 <= h_req <= 30.0):
        raise ValueError(f"size must be between 6 and 30 m on each side, got {size}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ValueError(f"seed must be an int, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    vertical = bool(rng.random() < 0.5)
    # Work in a frame where the corridor runs along x; transpose at the end if vertical.
    W, H = (h_req, w_req) if vertical else (w_req, h_req)
    t = WALL_T
    wh = float(rng.uniform(1.8, 2.5))
    cw = float(rng.uniform(1.4, 1.9))
    min_depth = 2.5
    both_ok = H - 2 * t - 2 * t - cw >= 2 * min_depth  # two corridor walls + outer walls
    both = both_ok and rng.random() < 0.8
    inner = H - 2 * t  # free span between outer walls
    if both:
        slack = inner - cw - 2 * t - 2 * min_depth
        south_depth = min_depth + slack * float(rng.uniform(0.3, 0.7))
        ys = t + south_depth + t / 2          # south corridor wall centreline
        yn = ys + t / 2 + cw + t / 2          # north corridor wall centreline
    else:
        # Rooms on one side; the corridor runs along an outer wall.
        if rng.random() < 0.5:  # rooms to the north, corridor along the south wall
            ys = None
            yn = t + cw + t / 2
        else:
            yn = None
            ys = H - t - cw - t / 2
    boxes: list[Box] = []
    boxes += wall_boxes("wall_south", 0.0, t / 2, W, t / 2, wh, mat_offset=0)
    boxes += wall_boxes("wall_north", 0.0, H - t / 2, W, H - t / 2, wh, mat_offset=3)
    boxes += wall_boxes("wall_west", t / 2, t, t / 2, H - t, wh, mat_offset=5)
    boxes += wall_boxes("wall_east", W - t / 2, t, W - t / 2, H - t, wh, mat_offset=2)
    corr = Room("corridor", t, (ys + t / 2) if ys is not None else t,
                W - t, (yn - t / 2) if yn is not None else H - t)
    rooms = [corr]
    doors: list[Door] = []
    sides = []  # (side name, wall centreline y, room ymin, room ymax)
    if ys is not None:
        sides.append(("s", ys, t, ys - t / 2))
    if yn is not None:
        sides.append(("n", yn, yn + t / 2, H - t))
    side_rooms: dict[str, list[Room]] = {}
    for side, ywall, r0, r1 in sides:
        widths = partition_widths(rng, W - 2 * t, 2.5, 4.5)
        xs = np.concatenate([[t], t + np.cumsum(widths)])
        gaps = []
        srooms = []
        for k in range(len(widths)):
            xa, xb = xs[k], xs[k + 1]
            room_x0 = xa + (t / 2 if k > 0 else 0.0)
            room_x1 = xb - (t / 2 if k < len(widths) - 1 else 0.0)
            room = Room(f"room_{side}{k}", room_x0, r0, room_x1, r1)
            srooms.append(room)
            dw = float(rng.uniform(MIN_DOOR, 1.2))
            lo, hi = room_x0 + 0.3 + dw / 2, room_x1 - 0.3 - dw / 2
            dx = float(rng.uniform(lo, hi))
            gaps.append((dx - dw / 2, dx + dw / 2))
            doors.append(Door(f"door_{room.name}", dx, ywall, dw, "x", (room.name, "corridor")))
        boxes += wall_boxes(f"wall_corridor_{side}", t, ywall, W - t, ywall, wh, gaps,
                       mat_offset=int(rng.integers(8)))
        # Partitions between neighbouring rooms, some with a connecting door.
        for k in range(1, len(widths)):
            xp = xs[k]
            pgaps = []
            if rng.random() < 0.35:
                dw = float(rng.uniform(MIN_DOOR, 1.1))
                dy = float(rng.uniform(r0 + 0.3 + dw / 2, r1 - 0.3 - dw / 2))
                pgaps.append((dy - dw / 2, dy + dw / 2))
                doors.append(Door(f"door_{srooms[k - 1].name}_{srooms[k].name}", xp, dy, dw, "y",
                                  (srooms[k - 1].name, srooms[k].name)))
            boxes += wall_boxes(f"wall_{side}{k - 1}_{side}{k}", xp, r0, xp, r1, wh, pgaps,
                           mat_offset=int(rng.integers(8)))
        rooms += srooms
        side_rooms[side] = srooms

    cylinders: list[Cylinder] = []
    furn_by_room: dict[str, list[Box | Cylinder]] = {}
    if furniture:
        for room in rooms[1:]:
            room_doors = [d for d in doors if room.name in d.rooms]
            furn_by_room[room.name] = furnish_room(rng, room, room_doors, wh)

    route, start, goal = _office_route(rng, rooms, doors, side_rooms, corr)

    def build(furn: dict[str, list[Box | Cylinder]]) -> Layout:
        fb = [p for ps in furn.values() for p in ps if isinstance(p, Box)]
        fc = [p for ps in furn.values() for p in ps if isinstance(p, Cylinder)]
        lay = Layout(size=(W, H), boxes=tuple(boxes + fb), cylinders=tuple(cylinders + fc),
                     rooms=tuple(rooms), doors=tuple(doors), route=tuple(route), start=start,
                     goal=goal, name=f"random_office_{int(seed)}", wall_height=wh, seed=int(seed))
        return transpose_layout(lay) if vertical else lay

    layout = build(furn_by_room)
    # Belt and braces: the construction rules should make this pass; if a rule was missed,
    # drop furniture (room by room, last placed first) until the checks hold.
    names = [n for n in furn_by_room if furn_by_room[n]]
    while check_layout(layout) and names:
        for n in names:
            if furn_by_room[n]:
                furn_by_room[n] = drop_last_piece(furn_by_room[n])
        names = [n for n in names if furn_by_room[n]]
        layout = build(furn_by_room)
    problems = check_layout(layout)
    if problems:
        raise RuntimeError(f"generate_layout({seed}) built a layout that fails its own checks: "
                           + "; ".join(problems))
    return layout


def drop_last_piece(parts: list[Box | Cylinder]) -> list[Box | Cylinder]:
    """Remove the last placed piece of furniture (all parts sharing its name prefix)."""
    prefix = parts[-1].name.rsplit("_", 1)[0]
    return [p for p in parts if p.name.rsplit("_", 1)[0] != prefix]


def furnish_room(rng: np.random.Generator, room: Room, doors: list[Door], wh: float
             ) -> list[Box | Cylinder]:
    """Furniture against the walls of ``room``, clear of its doors and its centre."""
    keep_out = []
    for d in doors:
        half = d.width / 2 + 0.4
        if d.axis == "x":
            keep_out.append((d.x - half, d.y - 1.3, d.x + half, d.y + 1.3))
        else:
            keep_out.append((d.x - 1.3, d.y - half, d.x + 1.3, d.y + half))
    cx, cy = room.centre
    keep_out.append((cx - 0.45 - ROUTE_CLEARANCE, cy - 0.45 - ROUTE_CLEARANCE,
                     cx + 0.45 + ROUTE_CLEARANCE, cy + 0.45 + ROUTE_CLEARANCE))
    placed: list[tuple[float, float, float, float]] = []
    parts: list[Box | Cylinder] = []
    catalogue = [  # kind, length range, depth, height range, material choices
        ("desk", (1.2, 1.6), 0.7, (0.75, 0.75), ("wood_a", "wood_b")),
        ("cabinet", (0.8, 1.0), 0.45, (1.0, 1.4), ("wood_a", "wood_b", "plaster_b")),
        ("shelf", (0.8, 1.4), 0.35, (1.7, 2.0), ("poster_a", "poster_b", "poster_c", "poster_d")),
    ]
    n_items = int(rng.integers(2, 5))
    k = 0
    for _ in range(40):
        if k >= n_items:
            break
        kind, (l0, l1), depth, (h0, h1), mats = catalogue[int(rng.integers(len(catalogue)))]
        length = float(rng.uniform(l0, l1))
        facing = int(rng.integers(4))  # back towards +y, -x, -y, +x
        wall_len = (room.xmax - room.xmin) if facing % 2 == 0 else (room.ymax - room.ymin)
        if length > wall_len - 0.1:
            continue
        # Flush into a corner, or at least MIN_GAP from the side walls.
        choice = rng.random()
        if choice < 0.25:
            off = 0.0
        elif choice < 0.5:
            off = wall_len - length
        else:
            if wall_len - length - 2 * MIN_GAP <= 0:
                continue
            off = float(rng.uniform(MIN_GAP, wall_len - length - MIN_GAP))
        if facing == 0:    # against the north wall
            x0, y1 = room.xmin + off, room.ymax
            rect = (x0, y1 - depth, x0 + length, y1)
        elif facing == 2:  # south wall
            x0, y0 = room.xmin + off, room.ymin
            rect = (x0, y0, x0 + length, y0 + depth)
        elif facing == 1:  # west wall
            x0, y0 = room.xmin, room.ymin + off
            rect = (x0, y0, x0 + depth, y0 + length)
        else:              # east wall
            x1, y0 = room.xmax, room.ymin + off
            rect = (x1 - depth, y0, x1, y0 + length)
        if any(rects_overlap(rect, z, 0.0) for z in keep_out):
            continue
        if any(rects_overlap(rect, p, MIN_GAP) for p in placed):
            continue
        mcx, mcy = 0.5 * (rect[0] + rect[2]), 0.5 * (rect[1] + rect[3])
        name = f"{kind}_{room.name}_{k}"
        mat = mats[int(rng.integers(len(mats)))]
        if kind == "desk":
            parts += desk_parts(name, mcx, mcy, length, depth, facing, mat)
        else:
            parts += solid_block(name, mcx, mcy, length, depth, float(rng.uniform(h0, h1)),
                                 facing, mat)
        placed.append(rect)
        k += 1
    # A pillar in some rooms: free-standing, MIN_GAP + its size away from everything.
    if rng.random() < 0.35:
        for _ in range(20):
            px = float(rng.uniform(room.xmin + 1.0, room.xmax - 1.0))
            py = float(rng.uniform(room.ymin + 1.0, room.ymax - 1.0))
            rect = (px - 0.2, py - 0.2, px + 0.2, py + 0.2)
            if any(rects_overlap(rect, z, 0.0) for z in keep_out):
                continue
            if any(rects_overlap(rect, p, MIN_GAP) for p in placed):
                continue
            if (px - room.xmin < 0.2 + MIN_GAP + 0.05 or room.xmax - px < 0.2 + MIN_GAP + 0.05
                    or py - room.ymin < 0.2 + MIN_GAP + 0.05
                    or room.ymax - py < 0.2 + MIN_GAP + 0.05):
                continue
            if rng.random() < 0.5:
                parts.append(Cylinder(f"pillar_{room.name}_body", px, py, 0.18, wh, "poster_b"))
            else:
                parts.append(Box(f"pillar_{room.name}_body", px, py, 0.15, 0.15, wh, 0.0,
                                 "plaster_a"))
            placed.append(rect)
            break
    return parts


def _office_route(rng: np.random.Generator, rooms: list[Room], doors: list[Door],
                  side_rooms: dict[str, list[Room]], corr: Room,
                  ) -> tuple[list[tuple[float, float]], tuple[float, float, float],
                             tuple[float, float]]:
    """Survey route along the corridor into every room via its door; start and goal."""
    yc = 0.5 * (corr.ymin + corr.ymax)
    entries = []  # (x along corridor, door, room)
    for d in doors:
        if d.rooms[1] == "corridor":
            room = next(r for r in rooms if r.name == d.rooms[0])
            entries.append((d.x, d, room))
    entries.sort(key=lambda e: e[0])
    route: list[tuple[float, float]] = [(corr.xmin + 0.6, yc)]
    for dx, d, room in entries:
        inside = 1.0 if room.ymin > d.y else -1.0
        cx, cy = room.centre
        p_in = (dx, d.y + inside * 0.8)
        route += [(dx, yc), p_in, (cx, cy), p_in, (dx, yc)]
    route.append((corr.xmax - 0.6, yc))
    # Start in a room on one side, goal in a room on the other (paper-style).
    if len(side_rooms) == 2:
        a = side_rooms["s"][int(rng.integers(len(side_rooms["s"])))]
        b = side_rooms["n"][int(rng.integers(len(side_rooms["n"])))]
    else:
        only = next(iter(side_rooms.values()))
        if len(only) >= 2:
            i, j = rng.choice(len(only), size=2, replace=False)
            a, b = only[int(i)], only[int(j)]
        else:
            a, b = only[0], corr
    sx, sy = a.centre
    gx, gy = b.centre
    theta = math.atan2(gy - sy, gx - sx)
    return route, (sx, sy, theta), (gx, gy)


def transpose_layout(lay: Layout) -> Layout:
    """Mirror a layout about the line y = x (a horizontal corridor becomes vertical)."""
    boxes = tuple(b._replace(cx=b.cy, cy=b.cx, hx=b.hy, hy=b.hx,
                             yaw=-b.yaw if b.yaw else 0.0)
                  for b in lay.boxes)
    cyls = tuple(c._replace(cx=c.cy, cy=c.cx) for c in lay.cylinders)
    rooms = tuple(Room(r.name, r.ymin, r.xmin, r.ymax, r.xmax) for r in lay.rooms)
    doors = tuple(d._replace(x=d.y, y=d.x, axis="y" if d.axis == "x" else "x") for d in lay.doors)
    route = tuple((y, x) for x, y in lay.route)
    sx, sy, th = lay.start
    start = (sy, sx, math.atan2(math.cos(th), math.sin(th)))
    goal = (lay.goal[1], lay.goal[0])
    return Layout(size=(lay.size[1], lay.size[0]), boxes=boxes, cylinders=cyls, rooms=rooms,
                  doors=doors, route=route, start=start, goal=goal, name=lay.name,
                  wall_height=lay.wall_height, seed=lay.seed)


def random_office(seed: int, *, size: tuple[float, float] = (10.0, 8.0),
                  furniture: bool = True) -> str:
    """MJCF text of the random office drawn from ``seed`` (see :func:`generate_layout`).

    Textures are referenced by absolute path (:data:`TEXTURE_DIR`), so the string compiles
    with ``mujoco.MjModel.from_xml_string`` or ``mujoco.MjSpec.from_string`` from anywhere.

    Examples
    --------
    >>> xml = random_office(3)
    >>> xml.startswith("<mujoco")
    True
    """
    return layout_to_mjcf(generate_layout(seed, size=size, furniture=furniture))


OFFICE_HEADER = """\
sonarsift built-in office/laboratory (static scene, no robot), after the paper's lab setting.

Written by `python -m sim.layout office > assets/office.xml` from sim.layout.office_layout();
edit that function, not this file (tests/sim/test_layout.py checks they agree).

Frame and units: metres, z up, yaw CCW about +z. The floor's lower-left corner is at the
origin: the map spans x in [0, 10], y in [0, 8]; the outer walls' outer faces lie on the border.
Walls: 0.1 m thick, 2.0 m tall, split into panels <= 1.5 m long (cube textures stretch one
image over each face, so short panels keep the texture detail ~1 cm at the cameras' range).

Plan (free interiors):
  corridor  x 0.10-9.90, y 3.25-4.75 (west-east)
  lab_a     x 0.10-3.45, y 0.10-3.15   door onto corridor x 2.2-3.2; door to office_b y 0.9-1.9
  office_b  x 3.55-6.45, y 0.10-3.15   door x 4.5-5.5
  office_c  x 6.55-9.90, y 0.10-3.15   door x 7.2-8.2; one cabinet turned 30 deg
  lab_d     x 0.10-5.45, y 4.85-7.90   door x 1.3-2.3; round pillar at (3.3, 6.4)
  office_e  x 5.55-9.90, y 4.85-7.90   door x 7.6-8.6; square pillar at (8.3, 6.3)
All doors are 1.0 m wide (robot 0.45 m).

Furniture, all cutting the sonar band z 0.15-0.25 m: desks are a 0.72-0.75 m top on a drawer
pedestal, a side panel and a modesty panel (those reach the floor; the knee space is open at
the front, as in a real desk); cabinets, bookshelves and the lab bench are solid blocks.

Textures: PNG images in textures/ made by assets/make_textures.py (seeded): blob posters,
plaster, brick, wood; the floor is a builtin checker with speckle. Every wall and furniture
face carries high-frequency detail for SIFT.

Classes: "collision" (group 0: renders and collides; every scene geom, the floor included,
uses it) and "visual" (group 2, no contacts: for decorations a user adds; unused here).

Custom numerics: survey_route (x y pairs through the corridor and every room via its door,
waypoints >= 0.4 m from obstacles), start (x y theta, in lab_a), goal (x y, in office_e).
"""


def _main(argv: list[str] | None = None) -> None:
    """Print office.xml, a random office or a family's layout as MJCF.

    ``python -m sonarsift.sim.layout office`` (assets/office.xml), ``... SEED`` (a random
    office) or ``... FAMILY SEED`` (e.g. ``maze 3``).
    """
    import sys

    from .families import family_mjcf

    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] == "office":
        sys.stdout.write(layout_to_mjcf(office_layout(), texturedir="textures",
                                        header=OFFICE_HEADER))
    elif len(args) == 2:
        sys.stdout.write(family_mjcf(args[0], int(args[1])))
    else:
        sys.stdout.write(random_office(int(args[0])))


if __name__ == "__main__":
    _main()
