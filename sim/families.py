"""Scene families beyond the office, each drawn from a seed: corridor, clutter, maze, rooms.

Every family returns a :class:`sim.layout.Layout` (upright boxes and cylinders, rooms, doors,
a start and a goal, and no survey route: the robot explores these scenes by itself) that is
connected for the robot by construction and then checked with
:func:`sim.layout.check_layout` on the exact-overlap raster ``World.ground_truth`` uses: the
cells where the robot can turn in place form one region holding the start, the goal and
every door, and every door is wider than the robot's passage width. If a check fails, the
last placed furniture is dropped until it holds.

- ``corridor``: a 12–18 m corridor with 3–5 furnished offices off one side through
  0.9–1.0 m doors; a run of the blank wall opposite is checkered or striped.
- ``clutter``: an open-plan hall with desks on 5 cm legs (their tops are far above the
  sonar plane, so the sonar and the ground truth see four legs), poles, a diagonal
  partition, cabinets and a low box that the horizontal sonar fan passes over.
- ``maze``: an 8–10 m perfect maze (recursive backtracker) of 1.3–1.5 m corridors, with
  dead ends; the goal is the cell farthest from the start along the maze.
- ``rooms``: 3–6 rooms from recursive splits, joined through narrow doors (a spanning tree,
  sometimes one more door), furnished.

Margins come from the robot (``sim.layout.ROBOT``) and the sensors (``sim.WorldConfig``
defaults); see the constants below. ``sim.make_world(family, seed=s)`` builds the scene.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from . import layout as L
from .config import WorldConfig
from .layout import Box, Cylinder, Door, Layout, Room
from .scene import SCENE_FAMILIES

__all__ = [
    "CORRIDOR_DOOR",
    "DESK_HALF_SIZE",
    "DESK_TOP_Z",
    "LEG_SIZE",
    "LOW_BOX_HEIGHT",
    "NARROW_DOOR",
    "SCENE_FAMILIES",
    "clutter_layout",
    "corridor_layout",
    "family_mjcf",
    "generate_family",
    "maze_layout",
    "rooms_layout",
    "thin_leg_desk",
]

_SENSORS = WorldConfig()

NARROW_DOOR = 2 * L.ROUTE_CLEARANCE
"""Narrowest door of the ``rooms`` family (m): twice the robot's turning clearance
(``RobotGeometry.turn_clearance``), so in the middle of the doorway it turns in place with
every sonar outside its blind zone of both jambs. Rooms doors lie in [NARROW_DOOR, MIN_DOOR)."""

CORRIDOR_DOOR = (L.MIN_DOOR, L.MIN_DOOR + 0.1)
"""Range of the corridor family's office doors (m): the office doors' minimum plus 10 cm."""

LEG_SIZE = 0.05
"""Side of the clutter desks' square legs (m)."""

DESK_TOP_Z = (0.70, 0.76)
"""Range of the clutter desks' top height (m): desk height, above the ground-truth band and
the robot's chassis, so the sonar fan and the ground truth meet the legs only (and the robot
fits between them)."""

LOW_BOX_HEIGHT = (L.TRUTH_BAND[0] + _SENSORS.sonar_height) / 2
"""Height of the clutter's low boxes (m): halfway between the ground-truth band's floor and
the sonar plane. The horizontal sonar fan passes over them, but they are in the ground truth
and they stop the chassis."""

_LEG_INSET = LEG_SIZE / 2 + 0.03  # leg centre to the desk top's edge

_HY_CLOSED = (L.ROBOT.circumscribed_radius - L.CHECK_RESOLUTION / math.sqrt(2) + LEG_SIZE / 2
              + _LEG_INSET)
DESK_HALF_SIZE = ((max(0.6, (L.MIN_GAP + LEG_SIZE) / 2 + _LEG_INSET), 0.8),
                  (min(0.3, _HY_CLOSED - 0.04), _HY_CLOSED - 0.005))
"""Ranges of the clutter desks' half length and half depth (m). Between the legs along a
desk's length the gap is at least ``MIN_GAP`` (the robot passes under the top); between the
two legs at either end it is narrower than the robot's turning diameter by more than a check
cell's diagonal, so no raster mistakes it for a way through (a gap within a cell of the
threshold leaves specks of "passable" cells cut off from the rest)."""

_WALL_HEIGHT = (1.8, 2.5)
_MAZE_CORRIDOR = (1.3, 1.5)
_MIN_ROOM = 2.5  # narrowest room interior, as in the random offices
_MAX_OFFICE = 6.0  # widest office off the corridor
_DOOR_INSET = 0.3  # door jamb to the nearest perpendicular wall face


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int, got {seed!r}")
    return int(seed)


def generate_family(family: str, seed: int) -> Layout:
    """Layout ``seed`` of scene family ``family`` (one of :data:`SCENE_FAMILIES`).

    ``"random"`` is ``sim.layout.generate_layout``'s random office.

    Raises
    ------
    ValueError
        An unknown family or a seed that is not an int.
    """
    if family not in _GENERATORS:
        raise ValueError(f"unknown scene family {family!r}; known: {', '.join(SCENE_FAMILIES)}")
    return _GENERATORS[family](_check_seed(seed))


def family_mjcf(family: str, seed: int) -> str:
    """MJCF text of :func:`generate_family` ``(family, seed)`` (textures by absolute path)."""
    return L.layout_to_mjcf(generate_family(family, seed))


# --------------------------------------------------------------------------- shared pieces


def _outer_walls(W: float, H: float, wh: float) -> list[Box]:
    t = L.WALL_T
    return (L.wall_boxes("wall_south", 0.0, t / 2, W, t / 2, wh, mat_offset=0)
            + L.wall_boxes("wall_north", 0.0, H - t / 2, W, H - t / 2, wh, mat_offset=3)
            + L.wall_boxes("wall_west", t / 2, t, t / 2, H - t, wh, mat_offset=5)
            + L.wall_boxes("wall_east", W - t / 2, t, W - t / 2, H - t, wh, mat_offset=2))


def _periodic_run(boxes: list[Box], prefix: str, rng: np.random.Generator,
                  fraction: tuple[float, float]) -> list[Box]:
    """Give a contiguous run of the wall panels named ``prefix_*`` a periodic material."""
    idx = [i for i, b in enumerate(boxes) if b.name.startswith(prefix + "_")]
    if not idx:
        return boxes
    n = max(1, round(len(idx) * float(rng.uniform(*fraction))))
    first = int(rng.integers(len(idx) - n + 1))
    pattern = L.PERIODIC_MATERIALS[int(rng.integers(len(L.PERIODIC_MATERIALS)))]
    out = list(boxes)
    for i in idx[first:first + n]:
        out[i] = out[i]._replace(material=pattern)
    return out


def _finish(build: Callable[[dict[str, list[Box | Cylinder]]], Layout],
            furniture: dict[str, list[Box | Cylinder]], what: str, *,
            by_room: bool = True) -> Layout:
    """Build the layout; drop furniture until it checks, last placed first.

    ``by_room``: ``furniture`` maps rooms to their pieces, and each round drops the last
    piece of every room; else it maps each piece to its parts, and each round drops the
    last piece placed.
    """
    lay = build(furniture)
    problems = L.check_layout(lay)
    names = [n for n in furniture if furniture[n]]
    while problems and names:
        for n in (names if by_room else names[-1:]):
            furniture[n] = L.drop_last_piece(furniture[n])
        names = [n for n in names if furniture[n]]
        lay = build(furniture)
        problems = L.check_layout(lay)
    if problems:
        raise RuntimeError(f"{what} fails its own checks: " + "; ".join(problems))
    return lay


def _split(furniture: dict[str, list[Box | Cylinder]]) -> tuple[list[Box], list[Cylinder]]:
    parts = [p for ps in furniture.values() for p in ps]
    return ([p for p in parts if isinstance(p, Box)],
            [p for p in parts if isinstance(p, Cylinder)])


def _heading(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


# --------------------------------------------------------------------------- corridor


def corridor_layout(seed: int) -> Layout:
    """Draw a long corridor with furnished offices off one side (see the module docstring).

    The corridor is 12–18 m long and 1.4–2.0 m wide; 3–5 offices 2.5–6 m wide and 3–4.5 m
    deep line one side, each with a door of :data:`CORRIDOR_DOOR` onto the corridor; the
    other side is the outer wall, with a run of checkered or striped panels. Half the seeds
    run the corridor along y. Start at one end of the corridor facing along it, goal in the
    middle of the office farthest from it.
    """
    seed = _check_seed(seed)
    rng = np.random.default_rng([seed, 1])
    t = L.WALL_T
    vertical = bool(rng.random() < 0.5)
    length = float(rng.uniform(12.0, 18.0))
    cw = float(rng.uniform(1.4, 2.0))
    depth = float(rng.uniform(3.0, 4.5))
    wh = float(rng.uniform(*_WALL_HEIGHT))
    W, H = length + 2 * t, depth + cw + 3 * t
    rooms_north = bool(rng.random() < 0.5)
    if rooms_north:
        y_wall = t + cw + t / 2
        corr = Room("corridor", t, t, W - t, y_wall - t / 2)
        r0, r1, blank = y_wall + t / 2, H - t, "wall_south"
    else:
        y_wall = H - t - cw - t / 2
        corr = Room("corridor", t, y_wall + t / 2, W - t, H - t)
        r0, r1, blank = t, y_wall - t / 2, "wall_north"
    n_lo, n_hi = max(3, math.ceil(length / _MAX_OFFICE)), min(5, math.floor(length / _MIN_ROOM))
    n = int(rng.integers(n_lo, n_hi + 1))
    for _ in range(1000):
        widths = _MIN_ROOM + (length - n * _MIN_ROOM) * rng.dirichlet(np.full(n, 3.0))
        if widths.max() <= _MAX_OFFICE:
            break
    xs = np.concatenate([[t], t + np.cumsum(widths)])
    rooms, doors, gaps = [corr], [], []
    boxes = _outer_walls(W, H, wh)
    for k in range(n):
        x0 = xs[k] + (t / 2 if k > 0 else 0.0)
        x1 = xs[k + 1] - (t / 2 if k < n - 1 else 0.0)
        room = Room(f"office_{k}", x0, r0, x1, r1)
        rooms.append(room)
        dw = float(rng.uniform(*CORRIDOR_DOOR))
        dx = float(rng.uniform(x0 + _DOOR_INSET + dw / 2, x1 - _DOOR_INSET - dw / 2))
        gaps.append((dx - dw / 2, dx + dw / 2))
        doors.append(Door(f"door_{room.name}", dx, y_wall, dw, "x", (room.name, "corridor")))
        if k > 0:
            boxes += L.wall_boxes(f"wall_{k - 1}_{k}", xs[k], r0, xs[k], r1, wh,
                                  mat_offset=int(rng.integers(8)))
    boxes += L.wall_boxes("wall_corridor", t, y_wall, W - t, y_wall, wh, gaps,
                          mat_offset=int(rng.integers(8)))
    boxes = _periodic_run(boxes, blank, rng, (0.4, 0.8))
    furniture = {r.name: L.furnish_room(rng, r, [d for d in doors if r.name in d.rooms], wh)
                 for r in rooms[1:]}
    yc = 0.5 * (corr.ymin + corr.ymax)
    west = bool(rng.random() < 0.5)
    sx = corr.xmin + 0.8 if west else corr.xmax - 0.8
    target = rooms[-1] if west else rooms[1]
    goal = target.centre
    start = (sx, yc, 0.0 if west else math.pi)

    def build(furn: dict[str, list[Box | Cylinder]]) -> Layout:
        fb, fc = _split(furn)
        lay = Layout(size=(W, H), boxes=tuple(boxes + fb), cylinders=tuple(fc),
                     rooms=tuple(rooms), doors=tuple(doors), route=(), start=start, goal=goal,
                     name=f"corridor_{seed}", wall_height=wh, seed=seed)
        return L.transpose_layout(lay) if vertical else lay

    return _finish(build, furniture, f"corridor_layout({seed})")


# --------------------------------------------------------------------------- clutter


def _edges(poly: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(poly[k], poly[(k + 1) % len(poly)]) for k in range(len(poly))]


def _separated(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether some edge normal of polygon ``a`` or ``b`` separates them (SAT)."""
    for poly in (a, b):
        for p0, p1 in _edges(poly):
            axis = np.array([p1[1] - p0[1], p0[0] - p1[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return True
    return False


def _point_gap(pts: np.ndarray, poly: np.ndarray) -> float:
    """Smallest distance from ``pts`` to the boundary of ``poly`` (a point or a polygon)."""
    d = np.roll(poly, -1, axis=0) - poly  # (E, 2); a single point is one zero-length edge
    den = np.maximum(np.einsum("ej,ej->e", d, d), 1e-300)
    rel = pts[:, None, :] - poly[None, :, :]  # (K, E, 2)
    t = np.clip(np.einsum("kej,ej->ke", rel, d) / den, 0.0, 1.0)
    return float(np.hypot(*(rel - t[..., None] * d).transpose(2, 0, 1)).min())


def _convex_gap(a: np.ndarray, ra: float, b: np.ndarray, rb: float, enough: float) -> float:
    """Gap between convex shapes ``a``, ``b`` grown by ``ra``, ``rb``; 0 where they overlap.

    Each shape is (K, 2): one point or a convex polygon. A gap of at least ``enough`` may be
    reported as any value ``>= enough`` (the bounding boxes' gap, which is cheaper).
    """
    lo_a, hi_a = a.min(0) - ra, a.max(0) + ra
    lo_b, hi_b = b.min(0) - rb, b.max(0) + rb
    box_gap = float(np.max(np.maximum(lo_b - hi_a, lo_a - hi_b)))
    if box_gap >= enough:
        return box_gap
    if len(a) >= 3 or len(b) >= 3:
        if not _separated(a, b):
            return 0.0
    return max(min(_point_gap(a, b), _point_gap(b, a)) - ra - rb, 0.0)


def _rect(cx: float, cy: float, hx: float, hy: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ np.array([[c, s], [-s, c]]) + [cx, cy]


def thin_leg_desk(name: str, cx: float, cy: float, hx: float, hy: float, yaw: float,
                   top: float, mat: str) -> list[Box]:
    """Build a desk top on four :data:`LEG_SIZE` legs inset from its corners."""
    leg = LEG_SIZE / 2
    inset = _LEG_INSET
    parts = [Box(f"{name}_top", cx, cy, hx, hy, 0.03, yaw, mat, top - 0.03)]
    c, s = math.cos(yaw), math.sin(yaw)
    for i, (ux, uy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
        lx, ly = ux * (hx - inset), uy * (hy - inset)
        parts.append(Box(f"{name}_leg{i}", cx + c * lx - s * ly, cy + s * lx + c * ly, leg, leg,
                         top - 0.03, yaw, "wood_b"))
    return parts


def clutter_layout(seed: int) -> Layout:
    """Draw an open-plan hall cluttered with thin-legged desks, poles, a partition, low boxes.

    The hall is 8–12 m by 6–9 m. A partition wall 2–3.5 m long stands at 30–60° to the walls
    (checkered or striped on half the seeds); 3–6 desks on :data:`LEG_SIZE` legs with tops at
    :data:`DESK_TOP_Z`, 2–5 poles of radius 3–8 cm, 0–2 cabinets and 1–2 boxes
    :data:`LOW_BOX_HEIGHT` tall stand anywhere, at any yaw. Every piece keeps ``MIN_GAP``
    from the walls, from every other piece and (plus the turning clearance) from the start,
    near the west wall, and the goal, near the east wall.
    """
    seed = _check_seed(seed)
    rng = np.random.default_rng([seed, 2])
    t = L.WALL_T
    W, H = float(rng.uniform(8.0, 12.0)), float(rng.uniform(6.0, 9.0))
    wh = float(rng.uniform(*_WALL_HEIGHT))
    boxes = _outer_walls(W, H, wh)
    lo_x, lo_y, hi_x, hi_y = t + L.MIN_GAP, t + L.MIN_GAP, W - t - L.MIN_GAP, H - t - L.MIN_GAP
    start_xy = (t + 0.8, float(rng.uniform(t + 1.0, H - t - 1.0)))
    goal = (W - t - 0.8, float(rng.uniform(t + 1.0, H - t - 1.0)))
    # Start and goal as points that every piece keeps its clearance (and a gap) from.
    placed: list[tuple[np.ndarray, float]] = [
        (np.array([start_xy]), L.ROUTE_CLEARANCE), (np.array([goal]), L.ROUTE_CLEARANCE)]
    furniture: dict[str, list[Box | Cylinder]] = {}

    def fits(shape: np.ndarray, r: float) -> bool:
        if (shape[:, 0].min() - r < lo_x or shape[:, 0].max() + r > hi_x
                or shape[:, 1].min() - r < lo_y or shape[:, 1].max() + r > hi_y):
            return False
        return all(_convex_gap(shape, r, q, rq, L.MIN_GAP) >= L.MIN_GAP for q, rq in placed)

    def place(kind: str, count: int, draw: Callable[[], tuple[np.ndarray, float, list]]) -> None:
        k = 0
        for _ in range(60 * count):
            if k >= count:
                break
            shape, r, parts = draw()
            if fits(shape, r):
                placed.append((shape, r))
                furniture[f"{kind}_{k}"] = parts
                k += 1

    def yaw() -> float:
        return float(rng.uniform(0.0, math.pi)) if rng.random() < 0.5 else \
            float(rng.integers(2)) * math.pi / 2

    def partition():
        half = float(rng.uniform(1.0, 1.75))
        a = math.radians(float(rng.uniform(30.0, 60.0))) * (1 if rng.random() < 0.5 else -1)
        cx, cy = float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y))
        periodic = rng.random() < 0.5
        mat = (L.PERIODIC_MATERIALS[int(rng.integers(2))] if periodic else
               L.WALL_MATERIALS[int(rng.integers(len(L.WALL_MATERIALS)))])
        height = float(rng.uniform(1.2, wh))
        return (_rect(cx, cy, half, t / 2, a), 0.0,
                [Box("partition_0_body", cx, cy, half, t / 2, height, a, mat)])

    def desk():
        hx, hy = (float(rng.uniform(*r)) for r in DESK_HALF_SIZE)
        cx, cy, a = float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y)), yaw()
        top = float(rng.uniform(*DESK_TOP_Z))
        mat = ("wood_a", "wood_b")[int(rng.integers(2))]
        name = f"desk_{len([n for n in furniture if n.startswith('desk')])}"
        return _rect(cx, cy, hx, hy, a), 0.0, thin_leg_desk(name, cx, cy, hx, hy, a, top, mat)

    def pole():
        r = float(rng.uniform(0.03, 0.08))
        cx, cy = float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y))
        name = f"pole_{len([n for n in furniture if n.startswith('pole')])}_body"
        return np.array([[cx, cy]]), r, [Cylinder(name, cx, cy, r, wh, "poster_b")]

    def cabinet():
        hx, hy = float(rng.uniform(0.4, 0.5)), 0.225
        cx, cy, a = float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y)), yaw()
        mat = ("wood_a", "wood_b", "plaster_b")[int(rng.integers(3))]
        name = f"cabinet_{len([n for n in furniture if n.startswith('cabinet')])}_body"
        return (_rect(cx, cy, hx, hy, a), 0.0,
                [Box(name, cx, cy, hx, hy, float(rng.uniform(1.0, 1.4)), a, mat)])

    def low_box():
        hx, hy = float(rng.uniform(0.2, 0.4)), float(rng.uniform(0.15, 0.3))
        cx, cy, a = float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y)), yaw()
        name = f"lowbox_{len([n for n in furniture if n.startswith('lowbox')])}_body"
        return _rect(cx, cy, hx, hy, a), 0.0, [Box(name, cx, cy, hx, hy, LOW_BOX_HEIGHT, a,
                                                   "brick")]

    place("partition", 1, partition)
    place("lowbox", int(rng.integers(1, 3)), low_box)
    place("desk", int(rng.integers(3, 7)), desk)
    place("pole", int(rng.integers(2, 6)), pole)
    place("cabinet", int(rng.integers(0, 3)), cabinet)
    start = (*start_xy, _heading(start_xy, goal))
    hall = Room("hall", t, t, W - t, H - t)

    def build(furn: dict[str, list[Box | Cylinder]]) -> Layout:
        fb, fc = _split(furn)
        return Layout(size=(W, H), boxes=tuple(boxes + fb), cylinders=tuple(fc), rooms=(hall,),
                      doors=(), route=(), start=start, goal=goal, name=f"clutter_{seed}",
                      wall_height=wh, seed=seed)

    return _finish(build, furniture, f"clutter_layout({seed})", by_room=False)


# --------------------------------------------------------------------------- maze


def _maze_grids() -> list[tuple[int, int, float, float]]:
    """Cell counts (nx, ny) and the corridor widths that make both sides 8–10 m across."""
    t = L.WALL_T
    out = []
    for nx in range(3, 12):
        for ny in range(3, 12):
            lo = max(_MAZE_CORRIDOR[0], *((8.0 - t) / n - t for n in (nx, ny)))
            hi = min(_MAZE_CORRIDOR[1], *((10.0 - t) / n - t for n in (nx, ny)))
            if hi > lo:
                out.append((nx, ny, lo, hi))
    return out


def _backtracker(nx: int, ny: int, rng: np.random.Generator, first: tuple[int, int]
                 ) -> set[frozenset[tuple[int, int]]]:
    """Open edges of a perfect maze on an nx × ny grid (iterative recursive backtracker)."""
    seen = {first}
    stack = [first]
    open_edges: set[frozenset[tuple[int, int]]] = set()
    while stack:
        i, j = stack[-1]
        nbrs = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                if 0 <= i + di < nx and 0 <= j + dj < ny and (i + di, j + dj) not in seen]
        if not nbrs:
            stack.pop()
            continue
        nxt = nbrs[int(rng.integers(len(nbrs)))]
        open_edges.add(frozenset(((i, j), nxt)))
        seen.add(nxt)
        stack.append(nxt)
    return open_edges


def maze_layout(seed: int) -> Layout:
    """Draw a perfect maze 8–10 m across of 1.3–1.5 m corridors (see the module docstring).

    Cells are ``cw + WALL_T`` apart; the maze is a spanning tree of the cell grid drawn by a
    recursive backtracker, so there is exactly one way between any two cells and every
    branch off it is a dead end. Start in a random cell, facing an open side; goal in the
    cell farthest from it along the maze. A run of wall panels is checkered or striped.
    """
    seed = _check_seed(seed)
    rng = np.random.default_rng([seed, 3])
    t = L.WALL_T
    grids = _maze_grids()
    nx, ny, cw_lo, cw_hi = grids[int(rng.integers(len(grids)))]
    cw = float(rng.uniform(cw_lo, cw_hi))
    p = cw + t
    W, H = nx * p + t, ny * p + t
    wh = float(rng.uniform(*_WALL_HEIGHT))
    first = (int(rng.integers(nx)), int(rng.integers(ny)))
    edges = _backtracker(nx, ny, rng, first)

    def line(k: int) -> float:  # centreline of grid line k
        return t / 2 + k * p

    boxes = _outer_walls(W, H, wh)
    for j in range(1, ny):  # horizontal lines between rows j-1 and j
        gaps = [(line(i) + t / 2, line(i + 1) - t / 2) for i in range(nx)
                if frozenset(((i, j - 1), (i, j))) in edges]
        boxes += L.wall_boxes(f"wall_h{j}", t, line(j), W - t, line(j), wh, gaps,
                              mat_offset=int(rng.integers(8)))
    for i in range(1, nx):  # vertical edges between columns i-1 and i, junctions left out
        for j in range(ny):
            if frozenset(((i - 1, j), (i, j))) not in edges:
                boxes += L.wall_boxes(f"wall_v{i}_{j}", line(i), line(j) + t / 2, line(i),
                                      line(j + 1) - t / 2, wh, mat_offset=int(rng.integers(8)))
    for _ in range(2):
        row = int(rng.integers(1, ny)) if ny > 1 else 0
        boxes = _periodic_run(boxes, f"wall_h{row}", rng, (0.5, 1.0))
    # Goal: the cell farthest from the start along the tree.
    adj: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for e in edges:
        a, b = tuple(e)
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    depth = {first: 0}
    frontier = [first]
    while frontier:
        nxt = []
        for c in frontier:
            for d in adj.get(c, []):
                if d not in depth:
                    depth[d] = depth[c] + 1
                    nxt.append(d)
        frontier = nxt
    far = max(depth, key=lambda c: (depth[c], c))

    def centre(c: tuple[int, int]) -> tuple[float, float]:
        return (line(c[0]) + p / 2, line(c[1]) + p / 2)

    sxy = centre(first)
    start = (*sxy, _heading(sxy, centre(adj[first][0])))
    return _finish(
        lambda furn: Layout(size=(W, H), boxes=tuple(boxes), cylinders=(),
                            rooms=(Room("maze", t, t, W - t, H - t),), doors=(), route=(),
                            start=start, goal=centre(far), name=f"maze_{seed}", wall_height=wh,
                            seed=seed),
        {}, f"maze_layout({seed})")


# --------------------------------------------------------------------------- rooms


def rooms_layout(seed: int) -> Layout:
    """3–6 furnished rooms joined through narrow doors (see the module docstring).

    The building (8–12 m by 6–10 m) is split recursively, the largest room first, across its
    longer side at 35–65 %, each room at least 2.5 m across inside. Doors of
    [:data:`NARROW_DOOR`, ``MIN_DOOR``) join the rooms along a random spanning tree of their
    shared walls, plus one more door on half the seeds; a third of the inner walls are
    checkered or striped. Start in the middle of one room, goal in the middle of the room
    most doors away.
    """
    seed = _check_seed(seed)
    rng = np.random.default_rng([seed, 4])
    t = L.WALL_T
    W, H = float(rng.uniform(8.0, 12.0)), float(rng.uniform(6.0, 10.0))
    wh = float(rng.uniform(*_WALL_HEIGHT))
    target = int(rng.integers(3, 7))
    # Rooms and walls in centreline coordinates: (x0, y0, x1, y1).
    cells = [(t / 2, t / 2, W - t / 2, H - t / 2)]
    walls: list[tuple[str, float, float, float]] = []  # (axis of the wall, at, lo, hi)
    span = _MIN_ROOM + t  # centreline-to-centreline size of the narrowest room
    while len(cells) < target:
        order = sorted(range(len(cells)), key=lambda k: -(cells[k][2] - cells[k][0])
                       * (cells[k][3] - cells[k][1]))
        for k in order:
            x0, y0, x1, y1 = cells[k]
            along_x = (x1 - x0) >= (y1 - y0)
            a, b = (x0, x1) if along_x else (y0, y1)
            if b - a < 2 * span:
                continue
            at = float(np.clip(a + (b - a) * rng.uniform(0.35, 0.65), a + span, b - span))
            if along_x:  # a wall along y at x = at
                cells[k:k + 1] = [(x0, y0, at, y1), (at, y0, x1, y1)]
                walls.append(("y", at, y0, y1))
            else:
                cells[k:k + 1] = [(x0, y0, x1, at), (x0, at, x1, y1)]
                walls.append(("x", at, x0, x1))
            break
        else:
            break
    rooms = [Room(f"room_{k}", x0 + t / 2, y0 + t / 2, x1 - t / 2, y1 - t / 2)
             for k, (x0, y0, x1, y1) in enumerate(cells)]
    # Candidate doors: shared wall stretches long enough for the widest door and its insets.
    room_door = (NARROW_DOOR, L.MIN_DOOR)
    need = room_door[1] + 2 * (_DOOR_INSET + t / 2)
    cand = []
    for i in range(len(cells)):
        for j in range(i + 1, len(cells)):
            a, b = cells[i], cells[j]
            for p, q in ((a, b), (b, a)):
                # The splits copy one coordinate into both rooms: equal floats mean shared.
                if p[2] == q[0]:  # p west of q: a wall along y
                    lo, hi = max(a[1], b[1]), min(a[3], b[3])
                    if hi - lo >= need:
                        cand.append((i, j, "y", p[2], lo, hi))
                if p[3] == q[1]:  # p south of q: a wall along x
                    lo, hi = max(a[0], b[0]), min(a[2], b[2])
                    if hi - lo >= need:
                        cand.append((i, j, "x", p[3], lo, hi))
    # A random spanning tree (Kruskal on shuffled candidates), then maybe one more door.
    parent = list(range(len(cells)))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    chosen, spare = [], []
    for c in (cand[k] for k in rng.permutation(len(cand))):
        ri, rj = root(c[0]), root(c[1])
        if ri != rj:
            parent[ri] = rj
            chosen.append(c)
        else:
            spare.append(c)
    if len({root(k) for k in range(len(cells))}) != 1:
        raise RuntimeError(f"rooms_layout({seed}): the rooms' shared walls do not connect them")
    if spare and rng.random() < 0.5:
        chosen.append(spare[0])
    doors: list[Door] = []
    gaps: dict[tuple[str, float], list[tuple[float, float]]] = {}
    for i, j, axis, at, lo, hi in chosen:
        dw = float(rng.uniform(*room_door))
        c = float(rng.uniform(lo + t / 2 + _DOOR_INSET + dw / 2, hi - t / 2 - _DOOR_INSET - dw / 2))
        x, y = (at, c) if axis == "y" else (c, at)
        doors.append(Door(f"door_{rooms[i].name}_{rooms[j].name}", x, y, dw, axis,
                          (rooms[i].name, rooms[j].name)))
        gaps.setdefault((axis, at), []).append((c - dw / 2, c + dw / 2))
    boxes = _outer_walls(W, H, wh)
    for k, (axis, at, lo, hi) in enumerate(walls):
        g = gaps.get((axis, at), [])
        mat = int(rng.integers(8))
        if axis == "y":
            part = L.wall_boxes(f"wall_{k}", at, lo + t / 2, at, hi - t / 2, wh, g, mat)
        else:
            part = L.wall_boxes(f"wall_{k}", lo + t / 2, at, hi - t / 2, at, wh, g, mat)
        boxes += part
        if rng.random() < 1 / 3:
            boxes = _periodic_run(boxes, f"wall_{k}", rng, (1.0, 1.0))
    furniture = {r.name: L.furnish_room(rng, r, [d for d in doors if r.name in d.rooms], wh)
                 for r in rooms}
    # Start in one room, goal in the room the most doors away.
    adj: dict[int, list[int]] = {}
    for i, j, *_ in chosen:
        adj.setdefault(i, []).append(j)
        adj.setdefault(j, []).append(i)
    first = int(rng.integers(len(rooms)))
    hops = {first: 0}
    frontier = [first]
    while frontier:
        nxt = []
        for a in frontier:
            for b in adj.get(a, []):
                if b not in hops:
                    hops[b] = hops[a] + 1
                    nxt.append(b)
        frontier = nxt
    far = max(hops, key=lambda k: (hops[k], -k))
    sxy, goal = rooms[first].centre, rooms[far].centre
    start = (*sxy, _heading(sxy, goal))

    def build(furn: dict[str, list[Box | Cylinder]]) -> Layout:
        fb, fc = _split(furn)
        return Layout(size=(W, H), boxes=tuple(boxes + fb), cylinders=tuple(fc),
                      rooms=tuple(rooms), doors=tuple(doors), route=(), start=start, goal=goal,
                      name=f"rooms_{seed}", wall_height=wh, seed=seed)

    return _finish(build, furniture, f"rooms_layout({seed})")


_GENERATORS: dict[str, Callable[[int], Layout]] = {
    "random": L.generate_layout,
    "corridor": corridor_layout,
    "clutter": clutter_layout,
    "maze": maze_layout,
    "rooms": rooms_layout,
}
