"""The built-in office and the random office generator, checked on the compiled MuJoCo model.

Geometry is checked independently of ``sim.layout``'s own raster: obstacles are rasterized
here from the compiled model's geoms (``geom_type``, ``geom_size``, ``geom_pos``,
``geom_xmat``), dilated with a disk by the robot's circumscribed radius (the disc it sweeps
turning in place), and the free space is labelled.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import itertools
import math
from pathlib import Path

# isort: off
# sim first: it picks the headless GL backend (MUJOCO_GL) before mujoco is imported.
from sonarsift.sim import WorldConfig, make_world, robot_geometry
from sonarsift.sim import layout as L

import mujoco
import numpy as np
import pytest
from scipy import ndimage
# isort: on

ASSETS = Path(__file__).resolve().parents[2] / "assets"
OFFICE = ASSETS / "office.xml"
SEEDS = range(20)
RES = 0.05
ROBOT_R = robot_geometry().circumscribed_radius
_CFG = WorldConfig()
BAND = (_CFG.sonar_height - _CFG.truth_band, _CFG.sonar_height + _CFG.truth_band)


def _model(xml: str | None = None) -> mujoco.MjModel:
    if xml is None:
        return mujoco.MjModel.from_xml_path(str(OFFICE))
    return mujoco.MjModel.from_xml_string(xml)


def _numeric(m: mujoco.MjModel, name: str) -> np.ndarray:
    nid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    assert nid >= 0, f"custom numeric {name!r} missing"
    adr, size = m.numeric_adr[nid], m.numeric_size[nid]
    return np.array(m.numeric_data[adr:adr + size])


def _raster(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, float, float]:
    """Occupancy of geoms cutting the sonar band, from the compiled model (cell-centre test)."""
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    w, h = 2 * m.geom_size[floor, 0], 2 * m.geom_size[floor, 1]
    rows, cols = round(h / RES), round(w / RES)
    yy, xx = np.mgrid[0:rows, 0:cols]
    px, py = (xx + 0.5) * RES, (yy + 0.5) * RES
    occ = np.zeros((rows, cols), bool)
    for g in range(m.ngeom):
        if g == floor:
            continue
        pos, R, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        hz = size[2] if int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX) else size[1]
        z0, z1 = pos[2] - hz, pos[2] + hz
        if z1 < BAND[0] or z0 > BAND[1]:
            continue
        dx, dy = px - pos[0], py - pos[1]
        if int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX):
            u = R[0, 0] * dx + R[1, 0] * dy
            v = R[0, 1] * dx + R[1, 1] * dy
            occ |= (np.abs(u) <= size[0]) & (np.abs(v) <= size[1])
        else:
            occ |= dx**2 + dy**2 <= size[0] ** 2
    return occ, w, h


def _disk(radius_cells: int) -> np.ndarray:
    r = radius_cells
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return x**2 + y**2 <= r**2


def _cell(x: float, y: float) -> tuple[int, int]:
    return math.floor(y / RES), math.floor(x / RES)


def _check_scene(m: mujoco.MjModel) -> None:
    """One robot-passable component; route, start, goal in it, with clearance; legs clear."""
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    occ, _, _ = _raster(m, d)
    # Configuration space: obstacles grown by the robot radius; the border is a wall anyway.
    blocked = ndimage.binary_dilation(occ, structure=_disk(round(ROBOT_R / RES)))
    lab, n = ndimage.label(~blocked)
    assert n == 1, f"robot-passable free space has {n} components, sizes " \
        f"{np.bincount(lab.ravel())[1:].tolist()}"
    dist = ndimage.distance_transform_edt(~occ) * RES
    route = _numeric(m, "survey_route").reshape(-1, 2)
    start, goal = _numeric(m, "start"), _numeric(m, "goal")
    assert start.shape == (3,)
    assert goal.shape == (2,)
    for x, y in [*route, start[:2], goal]:
        r, c = _cell(x, y)
        assert lab[r, c] == 1, f"waypoint ({x}, {y}) is not in robot-passable free space"
        # The turning clearance, less one cell for the raster.
        assert dist[r, c] >= L.ROUTE_CLEARANCE - RES, \
            f"waypoint ({x}, {y}) only {dist[r, c]:.2f} m clear"
    for (x0, y0), (x1, y1) in itertools.pairwise(route):
        t = np.linspace(0.0, 1.0, max(2, int(math.hypot(x1 - x0, y1 - y0) / (RES / 2))))
        rr = np.floor((y0 + t * (y1 - y0)) / RES).astype(int)
        cc = np.floor((x0 + t * (x1 - x0)) / RES).astype(int)
        assert not blocked[rr, cc].any(), f"route leg ({x0},{y0})->({x1},{y1}) hits an obstacle"


def _check_conventions(m: mujoco.MjModel, size: tuple[float, float]) -> None:
    names = [m.geom(i).name for i in range(m.ngeom)]
    assert all(names), "unnamed geom"
    assert len(set(names)) == len(names)
    assert all(m.material(i).name for i in range(m.nmat))
    assert all(m.texture(i).name for i in range(m.ntex))
    assert all(m.light(i).name for i in range(m.nlight))
    assert m.nlight >= 1
    assert m.nbody == 1, "a static scene has no bodies besides the world"
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert floor >= 0
    assert int(m.geom_type[floor]) == int(mujoco.mjtGeom.mjGEOM_PLANE)
    # Floor's lower-left corner at the origin, size as requested.
    np.testing.assert_allclose(m.geom_pos[floor, :2], np.array(size) / 2, atol=1e-6)
    np.testing.assert_allclose(2 * m.geom_size[floor, :2], size, atol=1e-6)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    allowed = {int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CYLINDER)}
    for g in range(m.ngeom):
        if g == floor:
            continue
        assert int(m.geom_type[g]) in allowed, names[g]
        # Upright: the geom's z axis is world z (rotations about z only).
        np.testing.assert_allclose(d.geom_xmat[g].reshape(3, 3)[:, 2], [0, 0, 1], atol=1e-9)
        # Textured: a material with a texture (plain surfaces give SIFT nothing).
        mat = m.geom_matid[g]
        assert mat >= 0, f"{names[g]} has no material"
        assert (m.mat_texid[mat] >= 0).any(), f"{names[g]} material has no texture"
        # Inside the floor.
        x, y = d.geom_xpos[g, :2]
        assert -1e-6 <= x <= size[0] + 1e-6
        assert -1e-6 <= y <= size[1] + 1e-6
    # The outer walls reach the border: occupied cells touch all four edges.
    occ, _, _ = _raster(m, d)
    for edge in (occ[0], occ[-1], occ[:, 0], occ[:, -1]):
        assert edge.all()


def _step_warnings(m: mujoco.MjModel) -> None:
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, nstep=10)
    assert not np.any(d.warning.number), d.warning.number


# --------------------------------------------------------------------------- office.xml


def test_office_compiles_and_follows_conventions():
    m = _model()
    _check_conventions(m, (10.0, 8.0))
    _step_warnings(m)
    # Paper-style experiment: start in one room south of the corridor, goal in one north.
    lay = L.office_layout()
    corridor = next(r for r in lay.rooms if r.name == "corridor")
    assert _numeric(m, "start")[1] < corridor.ymin
    assert _numeric(m, "goal")[1] > corridor.ymax


def test_office_connected_route_clear():
    _check_scene(_model())


def test_office_xml_matches_its_description():
    # office.xml is written from office_layout(); a hand edit would make them drift.
    xml = L.layout_to_mjcf(L.office_layout(), texturedir="textures", header=L.OFFICE_HEADER)
    assert OFFICE.read_text() == xml


def test_office_has_the_paper_lab_features():
    lay = L.office_layout()
    m = _model()
    names = [m.geom(i).name for i in range(m.ngeom)]
    rooms = [r for r in lay.rooms if r.name != "corridor"]
    assert len(rooms) >= 4
    for kind in ("desk", "cabinet", "shelf", "pillar"):
        assert any(n.startswith(kind) for n in names), kind
    assert all(dr.width >= L.MIN_DOOR for dr in lay.doors)
    # Each room has a door onto the corridor and the route enters every room.
    route = np.array(lay.route)
    for r in rooms:
        assert any(dr.rooms == (r.name, "corridor") for dr in lay.doors), r.name
        inside = ((route[:, 0] > r.xmin) & (route[:, 0] < r.xmax)
                  & (route[:, 1] > r.ymin) & (route[:, 1] < r.ymax))
        assert inside.any(), f"route misses {r.name}"


def test_office_walls_in_range():
    m = _model()
    for i in range(m.ngeom):
        g = m.geom(i)
        if g.name.startswith("wall"):
            height = 2 * g.size[2]
            assert 1.2 <= height <= 2.5
            assert min(g.size[0], g.size[1]) * 2 == pytest.approx(0.1)


def test_every_furniture_piece_cuts_the_sonar_band():
    for lay in (L.office_layout(), L.generate_layout(4)):
        pieces: dict[str, list[tuple[float, float]]] = {}
        for b in lay.boxes:
            if not b.name.startswith("wall"):
                pieces.setdefault(b.name.rsplit("_", 1)[0], []).append((b.z0, b.z0 + b.height))
        for c in lay.cylinders:
            pieces.setdefault(c.name.rsplit("_", 1)[0], []).append((c.z0, c.z0 + c.height))
        assert pieces
        for name, spans in pieces.items():
            assert any(z0 <= BAND[0] and z1 >= BAND[1] for z0, z1 in spans), name


def test_office_loads_through_mjspec_with_something_attached():
    # make_world attaches the robot with MjSpec: textures must still resolve.
    spec = mujoco.MjSpec.from_file(str(OFFICE))
    child = mujoco.MjSpec.from_string(
        '<mujoco><worldbody><body name="bot"><freejoint name="j"/>'
        '<geom name="b" type="cylinder" size="0.2 0.1"/></body></worldbody></mujoco>')
    frame = spec.worldbody.add_frame(pos=[1.5, 1.8, 0.11])
    frame.attach_body(child.body("bot"), "robot_", "")
    m = spec.compile()
    assert m.ntex == _model().ntex
    assert m.nbody == 2


# --------------------------------------------------------------------------- random offices


@pytest.fixture(scope="module")
def random_models() -> dict[int, mujoco.MjModel]:
    return {s: _model(L.random_office(s)) for s in SEEDS}


def test_random_offices_compile_and_follow_conventions(random_models):
    for m in random_models.values():
        _check_conventions(m, (10.0, 8.0))
        _step_warnings(m)


def test_random_offices_connected(random_models):
    for seed, m in random_models.items():
        try:
            _check_scene(m)
        except AssertionError as e:
            raise AssertionError(f"seed {seed}: {e}") from e


def test_random_offices_deterministic_and_varied():
    xmls = [L.random_office(s) for s in SEEDS]
    assert xmls == [L.random_office(s) for s in SEEDS]
    assert len(set(xmls)) == len(xmls)
    assert L.generate_layout(7) == L.generate_layout(7)
    # Varied in structure, not only in names: room counts and corridor orientations differ.
    lays = [L.generate_layout(s) for s in SEEDS]
    assert len({len(lay.rooms) for lay in lays}) >= 2
    vertical = [c.ymax - c.ymin > c.xmax - c.xmin
                for c in (next(r for r in lay.rooms if r.name == "corridor") for lay in lays)]
    assert any(vertical)
    assert not all(vertical)


def test_random_office_rooms_doors_route():
    for s in SEEDS:
        lay = L.generate_layout(s)
        rooms = [r for r in lay.rooms if r.name != "corridor"]
        route = np.array(lay.route)
        assert len(rooms) >= 2
        for r in rooms:
            assert any(dr.rooms == (r.name, "corridor") for dr in lay.doors), (s, r.name)
            inside = ((route[:, 0] > r.xmin) & (route[:, 0] < r.xmax)
                      & (route[:, 1] > r.ymin) & (route[:, 1] < r.ymax))
            assert inside.any(), (s, r.name)
        assert all(dr.width >= L.MIN_DOOR for dr in lay.doors)
        # Start and goal in different rooms.
        def room_of(x, y, rooms=lay.rooms):
            return next(r.name for r in rooms if r.xmin < x < r.xmax and r.ymin < y < r.ymax)
        assert room_of(*lay.start[:2]) != room_of(*lay.goal)


@pytest.mark.parametrize("size", [(12.0, 6.0), (6.5, 10.0), (16.0, 12.0)])
def test_random_office_other_sizes(size):
    for s in range(3):
        m = _model(L.random_office(s, size=size))
        _check_conventions(m, size)
        _check_scene(m)


def test_generator_raster_is_the_ground_truth():
    # The generators check their layouts on World.ground_truth's raster (one rasterizer):
    # the layout's boxes and the compiled MJCF geoms give the same cells. Every cell whose
    # centre this file's raster puts inside a geom overlaps it, so it is marked too.
    for lay in (L.office_layout(), L.generate_layout(5), L.generate_layout(2)):
        ours = L.rasterize(lay, RES)
        scene = "office" if lay.seed is None else "random"
        with make_world(scene, seed=lay.seed) as w:
            truth, spec = w.ground_truth(RES)
        assert spec.origin == (0.0, 0.0)
        np.testing.assert_array_equal(ours, truth)
        m = _model(L.layout_to_mjcf(lay))
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        centre, _, _ = _raster(m, d)
        assert not np.any(centre & ~ours)


def test_bad_input():
    with pytest.raises(ValueError, match="size"):
        L.generate_layout(0, size=(3.0, 8.0))
    with pytest.raises(ValueError, match="seed"):
        L.generate_layout("1")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="resolution"):
        L.rasterize(L.office_layout(), 0.0)
    with pytest.raises(ValueError, match="start"):
        dataclasses.replace(L.office_layout(), start=(11.0, 1.0, 0.0))
    with pytest.raises(ValueError, match="goal"):
        dataclasses.replace(L.office_layout(), goal=(5.0, -1.0))


def test_check_layout_sees_a_blocked_corridor_and_a_narrow_door():
    lay = L.office_layout()
    assert L.check_layout(lay) == []
    # A wall across the corridor between office B's door (x 4.5-5.5) and office C's
    # (7.2-8.2): lab A, office B and lab D on one side, offices C and E on the other.
    wall = L.Box("wall_block", 6.4, 4.0, 0.05, 0.8, 2.0, 0.0, "brick")
    problems = L.check_layout(dataclasses.replace(lay, boxes=(*lay.boxes, wall)))
    assert any("2 regions" in p for p in problems), problems
    assert any(p.startswith("goal") for p in problems), problems
    narrow = robot_geometry().passage_width(L.CHECK_RESOLUTION) - 0.01
    doors = (lay.doors[0]._replace(width=narrow), *lay.doors[1:])
    problems = L.check_layout(dataclasses.replace(lay, doors=doors))
    assert problems == [f"{lay.doors[0].name} is {narrow:.3f} m wide (needs {narrow + 0.01:.3f})"]


def test_a_layout_without_survey_route_writes_none():
    lay = dataclasses.replace(L.office_layout(), route=())
    m = _model(L.layout_to_mjcf(lay))
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, "survey_route") < 0
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, "start") >= 0


# --------------------------------------------------------------------------- textures


def test_textures_reproducible_and_small(tmp_path):
    spec = importlib.util.spec_from_file_location("make_textures", ASSETS / "make_textures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    total = mod.main(tmp_path)
    assert total < 200_000
    for f in sorted(tmp_path.glob("*.png")):
        assert f.read_bytes() == (ASSETS / "textures" / f.name).read_bytes(), f.name
    committed = sum(f.stat().st_size for f in (ASSETS / "textures").iterdir())
    assert committed < 200_000


def _renderer_or_skip(m: mujoco.MjModel, h: int = 240, w: int = 320) -> mujoco.Renderer:
    try:
        return mujoco.Renderer(m, h, w)
    except Exception as e:  # no EGL/OSMesa here
        pytest.skip(f"no GL context: {e}")


@pytest.mark.gl
def test_walls_give_sift_features():
    cv2 = pytest.importorskip("cv2")
    spec = mujoco.MjSpec.from_file(str(OFFICE))
    # Robot-height views (0.35 m, looking horizontally) at 0.5-4 m from walls.
    views = [((1.5, 1.8), math.pi / 2), ((0.6, 4.0), 0.0), ((7.0, 5.6), math.pi / 2),
             ((5.0, 1.0), math.pi)]
    for i, ((x, y), th) in enumerate(views):
        spec.worldbody.add_camera(name=f"cam{i}", pos=[x, y, 0.35], fovy=60,
                                  xyaxes=[math.sin(th), -math.cos(th), 0, 0, 0, 1])
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    r = _renderer_or_skip(m)
    sift = cv2.SIFT_create()
    try:
        for i in range(len(views)):
            r.update_scene(d, camera=f"cam{i}")
            img = cv2.cvtColor(r.render(), cv2.COLOR_RGB2GRAY)
            kp = sift.detect(img, None)
            assert len(kp) >= 100, f"view {i}: only {len(kp)} SIFT keypoints"
    finally:
        r.close()
