"""Scene families (corridor, clutter, maze, rooms): many seeds each, checked without MuJoCo.

Geometry is checked on this file's own raster, not ``sim.raster``'s: the cell-centre rule on a
grid twice as fine as the generators' (2.5 cm: every wall panel, desk panel and table leg is
thicker than a cell, so none falls between centres), grown by the robot's circumscribed
radius through a Euclidean distance transform. One MuJoCo smoke test per family compiles the
scene with the robot and reads the sonar.
"""

from __future__ import annotations

import math
from collections import Counter

# isort: off
# sim first: it picks the headless GL backend (MUJOCO_GL) before mujoco is imported, and
# this module may be the first of the run to import either.
from sonarsift import sim
from sonarsift.sim import SCENE_FAMILIES, WorldConfig, make_world, robot_geometry
from sonarsift.sim import families as F
from sonarsift.sim import layout as L

import mujoco
import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
# isort: on

FAMILIES = ("corridor", "clutter", "maze", "rooms")
SEEDS = range(20)
RES = 0.025
CFG = WorldConfig()
BAND = (CFG.sonar_height - CFG.truth_band, CFG.sonar_height + CFG.truth_band)
ROBOT = robot_geometry()


@pytest.fixture(scope="module")
def layouts() -> dict[tuple[str, int], L.Layout]:
    return {(f, s): F.generate_family(f, s) for f in FAMILIES for s in SEEDS}


@pytest.fixture(scope="module")
def rasters(layouts) -> dict[tuple[str, int], np.ndarray]:
    return {key: centre_raster(lay) for key, lay in layouts.items()}


def centre_raster(lay: L.Layout) -> np.ndarray:
    """Cells whose centre lies inside a box or cylinder cutting the sonar band."""
    w, h = lay.size
    rows, cols = math.floor(h / RES), math.floor(w / RES)  # cells wholly on the floor
    xs, ys = (np.arange(cols) + 0.5) * RES, (np.arange(rows) + 0.5) * RES
    occ = np.zeros((rows, cols), bool)
    for b in lay.boxes:
        if b.z0 > BAND[1] or b.z0 + b.height < BAND[0]:
            continue
        X, Y = np.meshgrid(xs - b.cx, ys - b.cy)
        c, s = math.cos(b.yaw), math.sin(b.yaw)
        occ |= (np.abs(c * X + s * Y) <= b.hx) & (np.abs(-s * X + c * Y) <= b.hy)
    for cy in lay.cylinders:
        if cy.z0 > BAND[1] or cy.z0 + cy.height < BAND[0]:
            continue
        X, Y = np.meshgrid(xs - cy.cx, ys - cy.cy)
        occ |= X**2 + Y**2 <= cy.radius**2
    return occ


def cell(x: float, y: float) -> tuple[int, int]:
    return math.floor(y / RES), math.floor(x / RES)


def path_lengths(passable: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Shortest 8-connected path length (m) from ``start`` to every passable cell (inf: none)."""
    idx = -np.ones(passable.shape, int)
    idx[passable] = np.arange(passable.sum())
    rows, cols, weights = [], [], []
    h, w = passable.shape
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        c0, c1 = (0, w - dc) if dc >= 0 else (-dc, w)
        a = idx[0:h - dr, c0:c1]
        b = idx[dr:h, c0 + dc:c1 + dc]
        ok = (a >= 0) & (b >= 0)
        rows.append(a[ok])
        cols.append(b[ok])
        weights.append(np.full(ok.sum(), RES * math.hypot(dr, dc)))
    n = int(passable.sum())
    graph = csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n, n))
    dist = dijkstra(graph, directed=False, indices=int(idx[start]))
    out = np.full(passable.shape, np.inf)
    out[passable] = dist
    return out


def robot_regions(occ: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Clearance (m) of every cell centre and the 8-connected regions where the robot turns."""
    clear = ndimage.distance_transform_edt(~occ) * RES
    labels, n = ndimage.label(clear > ROBOT.circumscribed_radius, structure=np.ones((3, 3)))
    return clear, labels, n


def test_families_are_the_ones_make_world_knows():
    assert set(FAMILIES) | {"random"} == set(SCENE_FAMILIES)
    assert set(SCENE_FAMILIES) <= set(sim.BUILTIN_SCENES)
    for name in SCENE_FAMILIES:
        assert isinstance(F.generate_family(name, 0), L.Layout)


@pytest.mark.parametrize("family", FAMILIES)
def test_connected_with_clear_start_goal_and_doors(layouts, rasters, family):
    for seed in SEEDS:
        lay = layouts[family, seed]
        occ = rasters[family, seed]
        clear, labels, n = robot_regions(occ)
        assert n == 1, (family, seed, sorted(np.bincount(labels.ravel())[1:]))
        main = 1
        for what, (x, y) in (("start", lay.start[:2]), ("goal", lay.goal)):
            r, c = cell(x, y)
            assert labels[r, c] == main, (family, seed, what)
            assert clear[r, c] >= L.ROUTE_CLEARANCE - RES, (family, seed, what, clear[r, c])
        for d in lay.doors:
            assert labels[cell(d.x, d.y)] == main, (family, seed, d.name)
        assert lay.route == ()
        # The goal is a drive away: at least 2 m along the free space (in a maze: the far end).
        along = path_lengths(labels == main, cell(*lay.start[:2]))
        to_goal = along[cell(*lay.goal)]
        assert to_goal >= 2.0, (family, seed, to_goal)



@pytest.mark.parametrize("family", FAMILIES)
def test_inside_the_floor_with_outer_walls_on_the_border(layouts, rasters, family):
    for seed in SEEDS:
        lay = layouts[family, seed]
        w, h = lay.size
        for b in lay.boxes:
            c, s = abs(math.cos(b.yaw)), abs(math.sin(b.yaw))
            ex, ey = c * b.hx + s * b.hy, s * b.hx + c * b.hy
            assert -1e-9 <= b.cx - ex, (family, seed, b.name)
            assert b.cx + ex <= w + 1e-9, (family, seed, b.name)
            assert -1e-9 <= b.cy - ey, (family, seed, b.name)
            assert b.cy + ey <= h + 1e-9, (family, seed, b.name)
        for cy in lay.cylinders:
            assert cy.radius <= cy.cx <= w - cy.radius
            assert cy.radius <= cy.cy <= h - cy.radius
        occ = rasters[family, seed]
        for edge in (occ[0], occ[-1], occ[:, 0], occ[:, -1]):
            assert edge.all(), (family, seed)
        names = [b.name for b in lay.boxes] + [c.name for c in lay.cylinders]
        assert len(set(names)) == len(names)


def _opening(occ: np.ndarray, d: L.Door) -> float:
    """Free run through the door's centre along its wall, metres, on the test raster."""
    r, c = cell(d.x, d.y)
    line = occ[r, :] if d.axis == "x" else occ[:, c]
    k = c if d.axis == "x" else r
    lo, hi = k, k
    while lo > 0 and not line[lo - 1]:
        lo -= 1
    while hi < len(line) - 1 and not line[hi + 1]:
        hi += 1
    return (hi - lo + 1) * RES


@pytest.mark.parametrize("family", ["corridor", "rooms"])
def test_doors_are_wider_than_the_robot_with_margin(layouts, rasters, family):
    lo, hi = (F.CORRIDOR_DOOR if family == "corridor" else (F.NARROW_DOOR, L.MIN_DOOR))
    # The narrowest door lets the robot turn in place in the doorway with every sonar at
    # least the blind zone from the jambs: twice (circumscribed radius + blind zone).
    assert F.NARROW_DOOR >= 2 * (ROBOT.circumscribed_radius + CFG.sonar_min_range) - 1e-9
    assert F.NARROW_DOOR >= ROBOT.passage_width(0.1) - 1e-9
    for seed in SEEDS:
        lay = layouts[family, seed]
        occ = rasters[family, seed]
        assert lay.doors
        for d in lay.doors:
            assert lo <= d.width <= hi + 1e-9, (family, seed, d.name, d.width)
            opening = _opening(occ, d)
            # The wall's own raster takes at most a cell off each jamb.
            assert d.width - 2 * RES <= opening <= d.width + 2 * RES, (seed, d.name, opening)
            assert opening - ROBOT.width > 2 * CFG.sonar_min_range


def test_corridor_is_long_with_offices_off_it(layouts):
    for seed in SEEDS:
        lay = layouts["corridor", seed]
        corr = next(r for r in lay.rooms if r.name == "corridor")
        assert 12.0 - 1e-9 <= max(corr.xmax - corr.xmin, corr.ymax - corr.ymin) <= 18.0 + 1e-9
        offices = [r for r in lay.rooms if r.name != "corridor"]
        assert 3 <= len(offices) <= 5
        for r in offices:
            assert any(d.rooms == (r.name, "corridor") for d in lay.doors)
        kinds = Counter(b.name.split("_")[0] for b in lay.boxes if not b.name.startswith("wall"))
        assert kinds, f"seed {seed}: no furniture"


def test_clutter_has_thin_legs_in_the_ground_truth_not_tops(layouts):
    for seed in SEEDS:
        lay = layouts["clutter", seed]
        occ = L.rasterize(lay)  # the generator's raster = World.ground_truth's
        legs = [b for b in lay.boxes if "_leg" in b.name]
        tops = [b for b in lay.boxes if b.name.endswith("_top")]
        assert len(tops) >= 3
        assert len(legs) == 4 * len(tops)
        for b in legs:
            assert 2 * b.hx == pytest.approx(F.LEG_SIZE)
            assert occ[int(b.cy / L.CHECK_RESOLUTION), int(b.cx / L.CHECK_RESOLUTION)], b.name
        for b in tops:
            assert b.z0 > BAND[1]  # the top is above the band: the sonar sees the legs
            assert not occ[int(b.cy / L.CHECK_RESOLUTION), int(b.cx / L.CHECK_RESOLUTION)]
        low = [b for b in lay.boxes if b.name.startswith("lowbox")]
        assert low, f"seed {seed}: no low box"
        for b in low:
            assert BAND[0] < b.z0 + b.height < CFG.sonar_height
            assert occ[int(b.cy / L.CHECK_RESOLUTION), int(b.cx / L.CHECK_RESOLUTION)]
        assert any(b.name.startswith("partition") and 0.4 < abs(b.yaw) % (math.pi / 2) < 1.2
                   for b in lay.boxes)
        assert any(c.name.startswith("pole") for c in lay.cylinders)


def test_sonar_sees_desk_legs_not_tops_and_passes_over_low_boxes(tmp_path):
    """In MuJoCo: the front sonars meet a leg's face, not the top above it; they read
    through the gap between legs and over a low box to the far wall."""
    t, wh = L.WALL_T, 2.0
    W, H = 6.0, 6.0
    walls = [L.Box("wall_s", W / 2, t / 2, W / 2, t / 2, wh, 0.0, "brick"),
             L.Box("wall_n", W / 2, H - t / 2, W / 2, t / 2, wh, 0.0, "brick"),
             L.Box("wall_w", t / 2, H / 2, t / 2, H / 2 - t, wh, 0.0, "brick"),
             L.Box("wall_e", W - t / 2, H / 2, t / 2, H / 2 - t, wh, 0.0, "brick")]
    # A long desk across the view: its legs lie outside the front cones from the start.
    hx, hy, top = 0.3, 0.9, F.DESK_TOP_Z[0]
    desk = F.thin_leg_desk("desk_0", 3.0, 4.2, hx, hy, 0.0, top, "wood_a")
    low = L.Box("lowbox_0_body", 4.5, 1.8, 0.2, 0.3, F.LOW_BOX_HEIGHT, 0.0, "brick")
    lay = L.Layout(size=(W, H), boxes=(*walls, *desk, low), cylinders=(), rooms=(), doors=(),
                   route=(), start=(1.5, 4.2, 0.0), goal=(5.0, 3.0), name="legs")
    path = tmp_path / "legs.xml"
    path.write_text(L.layout_to_mjcf(lay))
    front = (3, 4)  # the ±10° sonars, 0.166 m ahead of the axle
    far_wall = W - t - 1.5 - 0.166  # from the front transducers at x = 1.5 + 0.166
    with make_world(path) as w:
        # Facing the desk's middle: no leg in the front cones, the top is above the fan.
        assert w.sonar().ranges[list(front)] == pytest.approx([far_wall] * 2, abs=0.01)
        # Facing a leg: the nearest echo is the leg's face, not the top's edge nearer still.
        leg = next(b for b in desk if b.name == "desk_0_leg0")
        w.reset((1.5, leg.cy, 0.0))
        face = leg.cx - leg.hx - 1.5 - 0.166
        assert min(w.sonar().ranges[list(front)]) == pytest.approx(face, abs=0.01)
        assert face > 3.0 - hx - 1.5 - 0.166 + 0.02
        # Facing the low box: the fan passes over it to the far wall; the truth holds it.
        w.reset((1.5, low.cy, 0.0))
        assert w.sonar().ranges[list(front)] == pytest.approx([far_wall] * 2, abs=0.01)
        occ, spec = w.ground_truth(0.05)
        assert occ[spec.world_to_cell(low.cx, low.cy)]
        assert occ[spec.world_to_cell(leg.cx, leg.cy)]
        assert not occ[spec.world_to_cell(3.0, 4.2)]


def _maze_grid(lay: L.Layout) -> tuple[int, int, float]:
    cw = 2 * next(max(b.hx, b.hy) for b in lay.boxes if b.name.startswith("wall_v"))
    p = cw + L.WALL_T
    return round((lay.size[0] - L.WALL_T) / p), round((lay.size[1] - L.WALL_T) / p), p


def test_maze_is_a_perfect_maze_with_dead_ends(layouts, rasters):
    t = L.WALL_T
    for seed in SEEDS:
        lay = layouts["maze", seed]
        assert 8.0 <= lay.size[0] <= 10.0
        assert 8.0 <= lay.size[1] <= 10.0
        nx, ny, p = _maze_grid(lay)
        assert 1.3 - 1e-9 <= p - t <= 1.5 + 1e-9
        occ = rasters["maze", seed]

        def free(x: float, y: float, occ=occ) -> bool:
            return not occ[cell(x, y)]

        openings = np.zeros((nx, ny), int)
        adj: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for i in range(nx):
            for j in range(ny):
                x, y = t / 2 + (i + 0.5) * p, t / 2 + (j + 0.5) * p
                assert free(x, y)
                for di, dj in ((1, 0), (0, 1)):
                    if i + di < nx and j + dj < ny and free(x + di * p / 2, y + dj * p / 2):
                        openings[i, j] += 1
                        openings[i + di, j + dj] += 1
                        adj.setdefault((i, j), []).append((i + di, j + dj))
                        adj.setdefault((i + di, j + dj), []).append((i, j))
        # A spanning tree of the cells: connected (checked above) with cells − 1 openings.
        assert openings.sum() // 2 == nx * ny - 1, (seed, openings.sum() // 2, nx * ny)
        assert (openings == 1).sum() >= 2, f"seed {seed}: no dead ends"

        # The goal is the cell the most steps from the start's.
        def of(xy, p=p):
            return int((xy[0] - t / 2) // p), int((xy[1] - t / 2) // p)

        seen, frontier = {of(lay.start)}, [of(lay.start)]
        while frontier:
            last = frontier
            frontier = list({c for a in frontier for c in adj[a] if c not in seen})
            seen.update(frontier)
        assert of(lay.goal) in last, (seed, of(lay.goal), last)


def test_some_walls_carry_periodic_textures(layouts):
    for family in FAMILIES:
        periodic = [any(b.material in L.PERIODIC_MATERIALS for b in layouts[family, s].boxes)
                    for s in SEEDS]
        assert sum(periodic) >= len(SEEDS) // 4, family
        assert not all(
            b.material in L.PERIODIC_MATERIALS for s in SEEDS for b in layouts[family, s].boxes
        )


def test_deterministic_and_varied(layouts):
    for family in FAMILIES:
        assert F.generate_family(family, 3) == layouts[family, 3]
        assert len({layouts[family, s].size for s in SEEDS}) > len(SEEDS) // 2


@pytest.mark.parametrize("family", FAMILIES)
def test_mjcf_compiles_and_follows_conventions(layouts, family):
    m = mujoco.MjModel.from_xml_string(L.layout_to_mjcf(layouts[family, 0]))
    names = [m.geom(i).name for i in range(m.ngeom)]
    assert all(names)
    assert len(set(names)) == len(names)
    assert m.nbody == 1
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, "survey_route") < 0
    for g in range(m.ngeom):
        mat = m.geom_matid[g]
        assert mat >= 0, names[g]
        assert (m.mat_texid[mat] >= 0).any(), names[g]


@pytest.mark.parametrize("family", FAMILIES)
def test_world_builds_and_its_truth_is_the_generators_raster(family):
    with make_world(family, seed=2) as w:
        assert w.scene_name == f"{family}:2"
        assert w.survey_route() is None
        lay = F.generate_family(family, 2)
        np.testing.assert_allclose(w.start, lay.start, atol=1e-4)  # MJCF keeps 0.1 mm
        np.testing.assert_array_equal(w.ground_truth(0.05)[0], L.rasterize(lay, 0.05))
        for _ in range(5):
            w.step(0.3, 0.5, 0.1)
            scan = w.sonar()
            assert np.all(np.isfinite(scan.ranges))
            assert (~scan.no_echo).any()
        assert not w.collided()


def test_bad_input():
    with pytest.raises(ValueError, match="family"):
        F.generate_family("castle", 0)
    with pytest.raises(ValueError, match="seed"):
        F.generate_family("maze", 1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed"):
        F.maze_layout(True)  # type: ignore[arg-type]
