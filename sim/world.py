"""The simulated office world: a static MJCF scene, a Pioneer-like robot, sonars and cameras.

``make_world`` loads a static scene (a built-in one or a user's MJCF file),
attaches ``assets/pioneer.xml`` to it with :class:`mujoco.MjSpec`, and wraps the
compiled model in a :class:`World`, which drives the robot, reads its sensors
and rasterizes the ground truth. Everything it returns is plain numpy or a
``fusion.types`` container: ``sim`` never hands out MuJoCo objects except
``World.model`` / ``World.data`` for callers who want them.

Frames and units: world x, y metres on the floor, z up; headings θ radians
counter-clockwise from +x; camera poses world-from-camera in the OpenCV optical
frame (x right, y down, z forward). See docs/world.md.
"""

from __future__ import annotations

import functools
import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

try:
    import mujoco
except (ImportError, AttributeError, RuntimeError) as _exc:  # pragma: no cover - bad GL set-up
    # mujoco imports its GL backend eagerly: a MUJOCO_GL naming a backend whose
    # library is missing fails here with PyOpenGL's own obscure message.
    from ._gl import INSTALL_HINT, GLUnavailableError

    raise GLUnavailableError(
        f"importing mujoco failed with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} "
        f"({type(_exc).__name__}: {_exc}); {INSTALL_HINT}"
    ) from _exc
import numpy as np

from ..fusion.types import GridSpec, SonarScan, StereoFrame
from ._assets import asset_path, assets_dir
from .config import WorldConfig

__all__ = ["BUILTIN_SCENES", "ROBOT_PREFIX", "SONAR_NAMES", "World", "make_world"]

#: Scene names make_world understands besides a file path.
BUILTIN_SCENES = ("office", "random")

#: Prefix of every robot element once attached ("pioneer/base", "pioneer/sonar_03", ...).
ROBOT_PREFIX = "pioneer/"

#: Sonar sites in ring order (ARIA numbering: 0 is the front-left side sonar, clockwise).
SONAR_NAMES = tuple(f"sonar_{i:02d}" for i in range(16))

#: Names in pioneer.xml that mark a scene file as already holding our robot.
_ROBOT_MARKERS = {"left_wheel", "right_wheel", "left_motor", "right_motor", "sonar_00"}

#: Clearance a default start pose keeps from every obstacle, metres (chassis half-diagonal
#: is about 0.3 m from the axle; a little more so the first turn is free).
_START_CLEARANCE = 0.4

#: Sampling of the capsule axis when rasterizing a tilted capsule (vertical ones are exact).
_CAPSULE_SAMPLES = 65

#: Sides of the prism that stands in for a tilted cylinder's footprint.
_CYLINDER_SIDES = 48

#: How far past a sonar's last first echo its next fan is first cast, metres (see World.sonar).
_CUTOFF_MARGIN = 0.5

_OPENCV_FROM_MUJOCO_CAM = np.diag([1.0, -1.0, -1.0])


def _yaw_quat(theta: float) -> list[float]:
    return [math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)]


# --------------------------------------------------------------------------- loading


def _load_scene(scene: str | os.PathLike, seed: int | None) -> tuple[mujoco.MjSpec, str]:
    """Parse the static scene into an MjSpec; clear errors for missing and malformed files."""
    if isinstance(scene, str) and scene == "random":
        from . import layout  # lazily: the generator is only needed for random scenes

        layout_seed = 0 if seed is None else int(seed)
        xml = layout.random_office(layout_seed)
        try:
            spec = mujoco.MjSpec.from_string(xml)
        except Exception as exc:
            raise ValueError(
                f"random layout (seed {layout_seed}) is not valid MJCF: {exc}"
            ) from None
        # The generated XML names textures relative to the built-in assets folder.
        spec.modelfiledir = str(assets_dir())
        return spec, f"random:{layout_seed}"
    if isinstance(scene, str) and scene == "office":
        path = asset_path("office.xml")
        name = "office"
    else:
        if not isinstance(scene, (str, os.PathLike)):
            raise ValueError(
                f"scene must be one of {BUILTIN_SCENES} or a path to an MJCF file, got {scene!r}"
            )
        path = Path(scene).expanduser()
        if not path.is_file():
            raise FileNotFoundError(
                f"scene file {str(path)!r} not found (built-in scenes: {', '.join(BUILTIN_SCENES)})"
            )
        name = str(path)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:
        raise ValueError(f"scene file {str(path)!r} could not be parsed: {exc}") from None
    return spec, name


def _check_static(spec: mujoco.MjSpec, scene_name: str) -> None:
    """Refuse scenes that hold a robot (ours or any jointed body): static geometry only."""
    names = set()
    for group in (spec.bodies, spec.joints, spec.actuators, spec.sites, spec.cameras):
        names.update(el.name for el in group if el.name)
    if names & _ROBOT_MARKERS or any(n.startswith(ROBOT_PREFIX) for n in names):
        raise ValueError(
            f"scene {scene_name!r} already contains a Pioneer robot of ours "
            "(pass the static scene, e.g. assets/office.xml, not assets/scene.xml): "
            "make_world attaches the robot itself"
        )
    if spec.joints:
        raise ValueError(
            f"scene {scene_name!r} must hold static geometry only, but has joint "
            f"{spec.joints[0].name or '(unnamed)'!r}"
        )
    if spec.actuators:
        raise ValueError(f"scene {scene_name!r} must hold static geometry only, but has actuators")


def _compile(spec: mujoco.MjSpec, scene_name: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as exc:
        raise ValueError(f"scene {scene_name!r} does not compile: {exc}") from None


def _is_floor(model: mujoco.MjModel, g: int) -> bool:
    return model.geom(g).name == "floor" or model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE


_BOX_SIGNS = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T


def _aabb_xy_bounds(
    model: mujoco.MjModel, data: mujoco.MjData, geoms
) -> tuple[float, float, float, float] | None:
    """World (xmin, ymin, xmax, ymax) of the given geoms' bounding boxes; None if no geoms."""
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for g in geoms:
        corners = _BOX_SIGNS * model.geom_aabb[g, 3:] + model.geom_aabb[g, :3]
        world = corners @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        lo = np.minimum(lo, world[:, :2].min(0))
        hi = np.maximum(hi, world[:, :2].max(0))
    if not np.all(np.isfinite(lo)):
        return None
    return (lo[0], lo[1], hi[0], hi[1])


def _static_bounds(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...] | None:
    """World (xmin, ymin, xmax, ymax) of the static non-floor geoms, from their AABBs."""
    return _aabb_xy_bounds(model, data, [g for g in range(model.ngeom) if not _is_floor(model, g)])


def _add_floor_and_light(spec: mujoco.MjSpec, scene_name: str) -> None:
    """Give a scene without a floor plane a checker floor, and one without lights a lamp."""
    model = _compile(spec, scene_name)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    has_floor = any(_is_floor(model, g) for g in range(model.ngeom))
    bounds = _static_bounds(model, data) or (-5.0, -5.0, 5.0, 5.0)
    cx, cy = (bounds[0] + bounds[2]) / 2, (bounds[1] + bounds[3]) / 2
    if not has_floor:
        # One metre beyond the furthest geom: a start pose must be on the floor.
        hx = (bounds[2] - bounds[0]) / 2 + 1.0
        hy = (bounds[3] - bounds[1]) / 2 + 1.0
        spec.add_texture(
            name="sim_floor_tex",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            width=256,
            height=256,
            rgb1=[0.55, 0.5, 0.45],
            rgb2=[0.35, 0.32, 0.3],
            mark=mujoco.mjtMark.mjMARK_RANDOM,
            random=0.05,
            markrgb=[0.8, 0.8, 0.8],
        )
        mat = spec.add_material(name="sim_floor_mat", texrepeat=[hx, hy])
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "sim_floor_tex"
        spec.worldbody.add_geom(
            name="floor",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[hx, hy, 0.05],
            pos=[cx, cy, 0.0],
            material="sim_floor_mat",
        )
    if not spec.lights:
        spec.worldbody.add_light(
            name="sim_light",
            pos=[cx, cy, 6.0],
            dir=[0.0, 0.0, -1.0],
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
            castshadow=False,
            diffuse=[0.7, 0.7, 0.7],
            ambient=[0.3, 0.3, 0.3],
        )


def _robot_spec(config: WorldConfig) -> mujoco.MjSpec:
    """assets/pioneer.xml with the sonar height, cameras and speed limits of ``config``."""
    robot = mujoco.MjSpec.from_file(str(asset_path("pioneer.xml")))
    for name in SONAR_NAMES:
        site = robot.site(name)
        site.pos = [site.pos[0], site.pos[1], config.sonar_height]
    half_b = config.stereo_baseline / 2
    for cam_name, side in (("left_cam", 1.0), ("right_cam", -1.0)):
        cam = robot.camera(cam_name)
        cam.pos = [cam.pos[0], side * half_b, config.camera_mount_height]
        cam.fovy = config.camera_fovy_deg
    radius, track = _wheel_geometry(robot)
    wheel_max = (config.max_linear_speed + config.max_angular_speed * track / 2) / radius
    for act in robot.actuators:
        act.ctrlrange = [-wheel_max, wheel_max]
    return robot


def _wheel_geometry(robot: mujoco.MjSpec) -> tuple[float, float]:
    """Wheel radius and track (distance between the wheel contact lines), metres."""
    radius = float(robot.geom("left_wheel").size[0])
    track = float(robot.body("left_wheel").pos[1] - robot.body("right_wheel").pos[1])
    return radius, track


def make_world(
    scene: str | os.PathLike = "office",
    *,
    seed: int | None = None,
    start: Sequence[float] | None = None,
    config: WorldConfig | None = None,
) -> World:
    """Build a world: a static scene with the Pioneer-like robot attached.

    Parameters
    ----------
    scene : str or path-like, default "office"
        ``"office"`` (assets/office.xml), ``"random"`` (a layout generated from
        ``seed`` by :func:`sim.layout.random_office`) or the path of an MJCF file
        with static geometry only (no joints, no robot; see docs/world.md).
    seed : int, optional
        Seeds the random layout and the sonar noise (one ``numpy.random.Generator``).
        None: layout 0 and unseeded noise.
    start : (x, y, θ), optional
        Start pose of the robot; default the scene's ``<custom>`` numeric ``start``,
        else the free spot nearest the floor's centre with 0.4 m clearance.
    config : WorldConfig, optional
        Robot, sensor and physics settings (default ``WorldConfig()``).

    Returns
    -------
    World

    Raises
    ------
    FileNotFoundError
        The scene file does not exist.
    ValueError
        Malformed or non-compiling MJCF, a scene that already holds our robot
        or any joint, or a start pose inside an obstacle or off the floor.
    """
    if config is None:
        config = WorldConfig()
    if not isinstance(config, WorldConfig):
        raise ValueError(f"config must be a sim.WorldConfig, got {type(config).__name__}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
        raise ValueError(f"seed must be an int or None, got {seed!r}")
    spec, scene_name = _load_scene(scene, seed)
    _check_static(spec, scene_name)
    _add_floor_and_light(spec, scene_name)
    spec.option.timestep = config.timestep
    # implicitfast integrates the velocity actuators' damping implicitly: stable up to 10 ms.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Elliptic friction cones: the default pyramidal cone's edges lie along the world axes,
    # so tyre grip depended on the heading and a straight command at 0.75 m/s curved by up
    # to 0.05 rad in 2.5 s; elliptic cones are isotropic (no curving) at about the same cost.
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    glob = spec.visual.global_
    glob.offwidth = max(int(glob.offwidth), config.camera_width)
    glob.offheight = max(int(glob.offheight), config.camera_height)
    # No multisampling: llvmpipe shades every sample on the CPU, and SIFT wants crisp
    # texels rather than smoothed edges.
    spec.visual.quality.offsamples = 0
    robot = _robot_spec(config)
    mount = spec.worldbody.add_frame(name="pioneer_mount")
    if start is not None:
        start_pose = _as_start(start)
        mount.pos = [start_pose[0], start_pose[1], 0.0]
        mount.quat = _yaw_quat(start_pose[2])
    spec.attach(robot, prefix=ROBOT_PREFIX, frame=mount)
    model = _compile(spec, scene_name)
    return World(model, config=config, seed=seed, start=start, scene_name=scene_name)


def _as_start(start: Sequence[float]) -> np.ndarray:
    try:
        arr = np.asarray(start, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"start must be (x, y) or (x, y, theta), got {start!r}") from None
    if arr.shape[0] == 2:
        arr = np.append(arr, 0.0)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"start must be (x, y) or (x, y, theta) finite numbers, got {start!r}")
    return arr


# --------------------------------------------------------------------------- ground truth


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of 2-D points (Andrew's monotone chain)."""
    pts = np.unique(np.round(points, 12), axis=0)
    if len(pts) < 3:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _slab_polygon(verts: np.ndarray, edges: np.ndarray, lo: float, hi: float) -> np.ndarray | None:
    """Footprint (convex polygon) of a convex polytope clipped to the slab lo <= z <= hi.

    The vertices of polytope ∩ slab are the polytope's vertices inside the slab
    and the crossings of its edges with the two planes; their xy convex hull is
    the exact footprint.
    """
    z = verts[:, 2]
    pts = [verts[(z >= lo) & (z <= hi), :2]]
    a, b = verts[edges[:, 0]], verts[edges[:, 1]]
    for plane in (lo, hi):
        za, zb = a[:, 2] - plane, b[:, 2] - plane
        cut = za * zb < 0
        if np.any(cut):
            t = za[cut] / (za[cut] - zb[cut])
            pts.append(a[cut, :2] + t[:, None] * (b[cut, :2] - a[cut, :2]))
    pts = np.concatenate(pts)
    if len(pts) < 3:
        return None
    hull = _convex_hull(pts)
    return hull if len(hull) >= 3 else None


def _box_polytope(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    edges = np.array(
        [(i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(signs[i] != signs[j]) == 1]
    )
    return signs * half, edges


def _prism_polytope(radius: float, half_len: float, sides: int) -> tuple[np.ndarray, np.ndarray]:
    # Circumscribed polygon: the prism contains the cylinder (errs on the occupied side).
    ang = np.arange(sides) * 2 * np.pi / sides
    r = radius / math.cos(math.pi / sides)
    ring = np.stack([r * np.cos(ang), r * np.sin(ang)], 1)
    verts = np.concatenate(
        [np.c_[ring, np.full(sides, -half_len)], np.c_[ring, np.full(sides, half_len)]]
    )
    k = np.arange(sides)
    edges = np.concatenate(
        [np.c_[k, (k + 1) % sides], np.c_[k + sides, (k + 1) % sides + sides], np.c_[k, k + sides]]
    )
    return verts, edges


#: Overlaps thinner than this (metres) do not count: a face lying exactly on a
#: cell boundary does not mark the neighbouring cell.
_TOUCH = 1e-9


def _overlaps_polygon(poly: np.ndarray, x: np.ndarray, y: np.ndarray, h: float) -> np.ndarray:
    """Cells (centres x, y, half-size h) that overlap a convex CCW polygon: exact SAT test.

    Separating-axis theorem for two convex sets: the cell's two axes, then each
    polygon edge's normal (the cell is cut off by an edge when even its corner
    furthest inside lies outside).
    """
    out = (x - h < poly[:, 0].max() - _TOUCH) & (x + h > poly[:, 0].min() + _TOUCH)
    out &= (y - h < poly[:, 1].max() - _TOUCH) & (y + h > poly[:, 1].min() + _TOUCH)
    for i in range(len(poly)):
        ax, ay = poly[i]
        bx, by = poly[(i + 1) % len(poly)]
        ex, ey = bx - ax, by - ay
        reach = h * (abs(ex) + abs(ey))
        out &= ex * (y - ay) - ey * (x - ax) + reach > _TOUCH * math.hypot(ex, ey)
    return out


def _overlaps_disc(cx: float, cy: float, r2: float, x: np.ndarray, y: np.ndarray, h: float):
    """Cells (centres x, y, half-size h) that overlap the disc of squared radius r2."""
    dx = np.maximum(np.abs(x - cx) - h, 0.0)
    dy = np.maximum(np.abs(y - cy) - h, 0.0)
    return dx * dx + dy * dy < r2 - _TOUCH


def _rasterize_geom(
    gtype: int,
    size: np.ndarray,
    pos: np.ndarray,
    rot: np.ndarray,
    lo: float,
    hi: float,
    X: np.ndarray,
    Y: np.ndarray,
    half_cell: float,
) -> np.ndarray | None:
    """Cells (centres X, Y, half-size half_cell) overlapping the geom's footprint in the band.

    The footprint is the xy projection of geom ∩ {lo <= z <= hi}; a cell is
    marked when it shares a positive area with it (an occupancy cell holds an
    obstacle if any part of it does, so a 3 cm desk panel is never lost between
    cell centres). Exact for boxes (any rotation), vertical cylinders, spheres
    and vertical capsules; tilted cylinders use a circumscribed 48-gon prism and
    tilted capsules 65 spheres along the axis. Ellipsoids alone still use the
    cell-centre rule (no closed-form overlap test). None if the geom misses the band.
    """
    G = mujoco.mjtGeom
    if gtype == G.mjGEOM_BOX:
        v, e = _box_polytope(size[:3])
        poly = _slab_polygon(v @ rot.T + pos, e, lo, hi)
        return None if poly is None else _overlaps_polygon(poly, X, Y, half_cell)
    if gtype == G.mjGEOM_CYLINDER:
        r, h = size[0], size[1]
        axis = rot[:, 2]
        if abs(axis[2]) > 1 - 1e-9:
            if pos[2] + h < lo or pos[2] - h > hi:
                return None
            return _overlaps_disc(pos[0], pos[1], r * r, X, Y, half_cell)
        v, e = _prism_polytope(r, h, _CYLINDER_SIDES)
        poly = _slab_polygon(v @ rot.T + pos, e, lo, hi)
        return None if poly is None else _overlaps_polygon(poly, X, Y, half_cell)
    if gtype == G.mjGEOM_SPHERE:
        dz = max(lo - pos[2], 0.0, pos[2] - hi)
        if dz > size[0]:
            return None
        return _overlaps_disc(pos[0], pos[1], size[0] ** 2 - dz**2, X, Y, half_cell)
    if gtype == G.mjGEOM_ELLIPSOID:
        # (p-c)^T A (p-c) <= 1, minimized over z in the band in closed form.
        A = rot @ np.diag(1.0 / size[:3] ** 2) @ rot.T
        dx, dy = X - pos[0], Y - pos[1]
        dz = np.clip(-(A[0, 2] * dx + A[1, 2] * dy) / A[2, 2], lo - pos[2], hi - pos[2])
        q = (
            A[0, 0] * dx * dx
            + A[1, 1] * dy * dy
            + A[2, 2] * dz * dz
            + 2 * (A[0, 1] * dx * dy + A[0, 2] * dx * dz + A[1, 2] * dy * dz)
        )
        out = q <= 1.0
        return out if out.any() else None
    if gtype == G.mjGEOM_CAPSULE:
        r, h = size[0], size[1]
        axis = rot[:, 2]
        if abs(axis[2]) > 1 - 1e-9:
            # Vertical: the segment point nearest the band gives the widest circle.
            seg_lo, seg_hi = pos[2] - h, pos[2] + h
            dz = max(lo - seg_hi, 0.0, seg_lo - hi)
            ts = [0.0]
            centres = [(pos[0], pos[1], dz)]
        else:
            ts = np.linspace(-h, h, _CAPSULE_SAMPLES)
            centres = [
                (
                    pos[0] + t * axis[0],
                    pos[1] + t * axis[1],
                    max(lo - (pos[2] + t * axis[2]), 0.0, pos[2] + t * axis[2] - hi),
                )
                for t in ts
            ]
        out = np.zeros(X.shape, bool)
        for cx, cy, dz in centres:
            if dz <= r:
                out |= _overlaps_disc(cx, cy, r * r - dz * dz, X, Y, half_cell)
        return out if out.any() else None
    return None


# --------------------------------------------------------------------------- the world


class World:
    """A compiled scene with the robot: drive it, read its sonar ring and cameras, get the truth.

    Build one with :func:`make_world`. Use as a context manager (or call
    :meth:`close`) so the renderer's GL context is released.

    Attributes
    ----------
    config : WorldConfig
    model : mujoco.MjModel
    data : mujoco.MjData
    scene_name : str
        ``"office"``, ``"random:<seed>"`` or the scene file's path.
    default_start : ndarray (3,) or None
        The scene's ``<custom>`` numeric ``start`` (x, y, θ).
    default_goal : ndarray (2,) or None
        The scene's ``<custom>`` numeric ``goal`` (x, y).
    start : ndarray (3,)
        The pose :meth:`reset` returns to by default.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        config: WorldConfig,
        seed: int | None = None,
        start: Sequence[float] | None = None,
        scene_name: str = "",
    ) -> None:
        self.config = config
        self.model = model
        self.data = mujoco.MjData(model)
        self.scene_name = scene_name
        self._rng = np.random.default_rng(seed)
        self._renderer = None
        self._truth_cache: dict[float, tuple[np.ndarray, GridSpec]] = {}
        m = model
        name2id = mujoco.mj_name2id
        obj = mujoco.mjtObj
        self._base = name2id(m, obj.mjOBJ_BODY, ROBOT_PREFIX + "base")
        root = name2id(m, obj.mjOBJ_JOINT, ROBOT_PREFIX + "root")
        self._qadr = int(m.jnt_qposadr[root])
        self._vadr = int(m.jnt_dofadr[root])
        self._act = [
            name2id(m, obj.mjOBJ_ACTUATOR, ROBOT_PREFIX + n) for n in ("left_motor", "right_motor")
        ]
        self._ctrl_max = np.array([m.actuator_ctrlrange[a, 1] for a in self._act])
        self._wheel_radius = float(
            m.geom_size[name2id(m, obj.mjOBJ_GEOM, ROBOT_PREFIX + "left_wheel"), 0]
        )
        lw = name2id(m, obj.mjOBJ_BODY, ROBOT_PREFIX + "left_wheel")
        rw = name2id(m, obj.mjOBJ_BODY, ROBOT_PREFIX + "right_wheel")
        self._track = float(m.body_pos[lw, 1] - m.body_pos[rw, 1])
        self._sonar_sites = np.array(
            [name2id(m, obj.mjOBJ_SITE, ROBOT_PREFIX + n) for n in SONAR_NAMES]
        )
        self._cams = [
            name2id(m, obj.mjOBJ_CAMERA, ROBOT_PREFIX + n) for n in ("left_cam", "right_cam")
        ]
        robot = m.body_rootid[m.geom_bodyid] == self._base
        static = (m.body_weldid[m.geom_bodyid] == 0) & ~robot
        floor = np.array([_is_floor(m, g) for g in range(m.ngeom)], bool) & static
        self._robot_geom = robot
        self._floor_geom = floor
        self._obstacle_geom = static & ~floor
        # Rays skip geom groups that only the robot uses (bodyexclude covers the chassis body
        # alone, not the wheels); groups shared with the scene stay visible.
        robot_groups = set(m.geom_group[robot].tolist()) - set(m.geom_group[static].tolist())
        self._ray_groups = np.array([0 if g in robot_groups else 1 for g in range(6)], np.uint8)
        half = config.sonar_aperture / 2
        az = np.linspace(-half, half, config.sonar_rays) if config.sonar_rays > 1 else np.zeros(1)
        el = np.radians(np.asarray(config.sonar_elevations_deg))
        A, E = np.meshgrid(az, el)
        self._ray_local = np.stack(
            [np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1
        ).reshape(-1, 3)
        self._ray_local_t = np.ascontiguousarray(self._ray_local.T)  # (3, nray)
        nray, nsonar = self._ray_local.shape[0], len(self._sonar_sites)
        self._ray_geom = np.zeros((nsonar, nray), np.int32)
        self._ray_dist = np.zeros((nsonar, nray), np.float64)
        self._ray_normal = np.zeros((nsonar, 3 * nray), np.float64)
        # Rays whose nearest hit is not an echo: floor geoms, and (index -1) no hit at all.
        self._ray_ignored = np.append(floor, True)
        # Per-sonar cutoff of the next scan's first ray pass (see sonar()). Only
        # for fans that never point down: MuJoCo's cutoff culls a plane by its
        # centre (bounding radius 0), so a floor hit could appear in one pass
        # and not the other, and floor hits are not echoes.
        self._cutoff_shortcut = min(config.sonar_elevations_deg) >= 0.0
        self._ray_cutoff = np.full(nsonar, config.sonar_max_range)
        self._floor_z = self._floor_height()
        mujoco.mj_kinematics(m, self.data)
        self._floor_rect = self._floor_extent()
        self.default_start = self._numeric("start", (2, 3))
        if self.default_start is not None and self.default_start.shape[0] == 2:
            self.default_start = np.append(self.default_start, 0.0)
        goal = self._numeric("goal", (2,))
        self.default_goal = goal
        if start is not None:
            self.start = _as_start(start)
        elif self.default_start is not None:
            self.start = self.default_start.copy()
        else:
            self.start = self._free_start()
        self.reset(self.start)
        # pioneer.xml's "home" keyframe holds the robot at the origin: move it to the start.
        home = mujoco.mj_name2id(m, obj.mjOBJ_KEY, ROBOT_PREFIX + "home")
        if home >= 0:
            m.key_qpos[home, self._qadr : self._qadr + 7] = self.data.qpos[
                self._qadr : self._qadr + 7
            ]

    # ----------------------------------------------------------------- scene facts

    def _numeric(self, name: str, sizes: tuple[int, ...]) -> np.ndarray | None:
        i = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
        if i < 0:
            return None
        adr, size = self.model.numeric_adr[i], self.model.numeric_size[i]
        values = np.array(self.model.numeric_data[adr : adr + size], dtype=np.float64)
        if sizes and size not in sizes:
            raise ValueError(
                f"scene {self.scene_name!r}: custom numeric {name!r} must have "
                f"{' or '.join(map(str, sizes))} values, got {size}"
            )
        return values

    def _floor_height(self) -> float:
        m = self.model
        tops = []
        for g in np.flatnonzero(self._floor_geom):
            top = (
                m.geom_pos[g, 2]
                if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
                else (m.geom_pos[g, 2] + m.geom_size[g, 2])
            )
            tops.append(float(top))
        return max(tops) if tops else 0.0

    def _floor_extent(self) -> tuple[float, float, float, float]:
        """World AABB (xmin, ymin, xmax, ymax) of the floor (static geoms' bounds if infinite)."""
        m, d = self.model, self.data
        lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
        for g in np.flatnonzero(self._floor_geom):
            sx, sy = m.geom_size[g, 0], m.geom_size[g, 1]
            if sx <= 0 or sy <= 0:
                continue
            corners = np.array([[sx, sy, 0], [-sx, sy, 0], [sx, -sy, 0], [-sx, -sy, 0]])
            world = corners @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
            lo, hi = np.minimum(lo, world[:, :2].min(0)), np.maximum(hi, world[:, :2].max(0))
        if np.all(np.isfinite(lo)):
            return (lo[0], lo[1], hi[0], hi[1])
        bounds = _aabb_xy_bounds(m, d, np.flatnonzero(self._obstacle_geom))
        if bounds is None:
            return (-5.0, -5.0, 5.0, 5.0)
        return (bounds[0] - 0.5, bounds[1] - 0.5, bounds[2] + 0.5, bounds[3] + 0.5)

    def _free_start(self) -> np.ndarray:
        from scipy import ndimage

        occ, spec = self.ground_truth(0.05)
        # Centre-to-centre distance overstates the gap to a cell's edge by half a cell.
        clearance = (ndimage.distance_transform_edt(~occ) - 0.5) * spec.resolution
        X, Y = spec.cell_centres()
        xmin, ymin, xmax, ymax = self._floor_rect
        edge = np.minimum.reduce([X - xmin, xmax - X, Y - ymin, ymax - Y])
        ok = (clearance >= _START_CLEARANCE) & (edge >= _START_CLEARANCE)
        if not ok.any():
            raise ValueError(
                f"scene {self.scene_name!r} has no free spot with {_START_CLEARANCE} m clearance "
                "for the robot: pass start=(x, y, theta)"
            )
        cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
        d2 = np.where(ok, (X - cx) ** 2 + (Y - cy) ** 2, np.inf)
        r, c = np.unravel_index(np.argmin(d2), d2.shape)
        return np.array([X[r, c], Y[r, c], 0.0])

    def survey_route(self) -> np.ndarray | None:
        """Return the scene's ``<custom>`` numeric ``survey_route`` as (N, 2) waypoints, or None."""
        route = self._numeric("survey_route", ())
        if route is None:
            return None
        if route.size % 2:
            raise ValueError(
                f"scene {self.scene_name!r}: survey_route needs x y pairs, got {route.size} values"
            )
        return route.reshape(-1, 2)

    # ----------------------------------------------------------------- driving

    @property
    def time(self) -> float:
        """Simulated time since the last reset, seconds."""
        return float(self.data.time)

    def seed(self, seed: int | None) -> None:
        """Restart the sensor-noise generator from ``seed``.

        ``make_world(seed=...)`` seeds both a random layout and the noise; this
        reseeds the noise alone, so one layout can be driven under many noise
        draws (the env reuses its World across resets, the sweep its layouts).
        """
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an int or None, got {seed!r}")
        self._rng = np.random.default_rng(seed)

    def reset(self, start: Sequence[float] | None = None) -> None:
        """Put the robot at ``start`` (x, y, θ) (default: :attr:`start`), at rest, time 0.

        Raises
        ------
        ValueError
            The pose is off the floor or inside an obstacle.
        """
        pose = self.start if start is None else _as_start(start)
        xmin, ymin, xmax, ymax = self._floor_rect
        if not (xmin <= pose[0] <= xmax and ymin <= pose[1] <= ymax):
            raise ValueError(
                f"start ({pose[0]:.3f}, {pose[1]:.3f}) is outside the floor "
                f"[{xmin:.2f}, {xmax:.2f}] x [{ymin:.2f}, {ymax:.2f}]"
            )
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._qadr : self._qadr + 3] = [pose[0], pose[1], self._floor_z]
        d.qpos[self._qadr + 3 : self._qadr + 7] = _yaw_quat(pose[2])
        mujoco.mj_forward(m, d)
        hit = self._obstacle_contact()
        occ, spec = self.ground_truth(0.05)
        inside = bool(spec.contains(pose[0], pose[1])) and bool(
            occ[spec.world_to_cell(pose[0], pose[1])]
        )
        if hit is not None or inside:
            what = m.geom(hit).name if hit is not None else "an obstacle"
            raise ValueError(
                f"start ({pose[0]:.3f}, {pose[1]:.3f}, {pose[2]:.3f}) puts the robot inside "
                f"{what!r}"
            )

    def _obstacle_contact(self) -> int | None:
        """Id of a static non-floor geom touching the robot in the current contacts, or None."""
        d = self.data
        if d.ncon == 0:
            return None
        pairs = d.contact.geom[: d.ncon]
        a, b = pairs[:, 0], pairs[:, 1]
        hit_a = self._robot_geom[a] & self._obstacle_geom[b]
        hit_b = self._robot_geom[b] & self._obstacle_geom[a]
        if hit_a.any():
            return int(b[np.argmax(hit_a)])
        if hit_b.any():
            return int(a[np.argmax(hit_b)])
        return None

    def step(self, v: float, omega: float, duration: float = 0.1) -> None:
        """Drive with forward speed ``v`` (m/s) and turn rate ``omega`` (rad/s) for ``duration`` s.

        Differential-drive kinematics: wheel angular velocity targets
        ``(v ∓ ω·track/2) / wheel_radius`` for the left/right wheel after clipping
        ``v`` and ``ω`` to the config's limits. The physics advances
        ``round(duration / timestep)`` steps (at least one); the wheels' velocity
        actuators and tyre friction do the rest, so the robot accelerates, and
        slips if it hits something.
        """
        try:
            v, omega, duration = float(v), float(omega), float(duration)
        except (TypeError, ValueError):
            raise ValueError(f"step needs numbers, got v={v!r}, omega={omega!r}") from None
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"step got non-finite command v={v}, omega={omega}")
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"step duration must be > 0 s, got {duration}")
        cfg = self.config
        v = min(max(v, -cfg.max_linear_speed), cfg.max_linear_speed)
        omega = min(max(omega, -cfg.max_angular_speed), cfg.max_angular_speed)
        half = omega * self._track / 2
        wheels = np.array([v - half, v + half]) / self._wheel_radius
        self.data.ctrl[self._act] = np.clip(wheels, -self._ctrl_max, self._ctrl_max)
        nstep = max(1, round(duration / self.model.opt.timestep))
        mujoco.mj_step(self.model, self.data, nstep)

    @functools.cached_property
    def robot_footprint(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)``: the robot's collision geoms in its own frame, metres.

        The xy bounding box of every robot geom that can touch the scene (the
        chassis, wheels and caster; not the visual-only geoms), in the robot
        frame (x forward, y left). Safety checks such as the autopilot's use it.
        """
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        R0, p0 = d.xmat[self._base].reshape(3, 3), d.xpos[self._base]
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        pts = []
        for g in np.flatnonzero(self._robot_geom & ((m.geom_contype | m.geom_conaffinity) != 0)):
            centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
            corners = centre + signs * half
            world = d.geom_xpos[g] + corners @ d.geom_xmat[g].reshape(3, 3).T
            pts.append((world - p0) @ R0)
        xy = np.concatenate(pts)[:, :2]
        return (float(xy[:, 0].min()), float(xy[:, 0].max()),
                float(xy[:, 1].min()), float(xy[:, 1].max()))

    def pose(self) -> np.ndarray:
        """Return the true robot pose (x, y, θ) of the wheel-axle midpoint, θ in (−π, π]."""
        q = self.data.qpos[self._qadr : self._qadr + 7]
        w, x, y, z = q[3:]
        theta = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.array([q[0], q[1], theta])

    def collided(self) -> bool:
        """Whether any robot geom touches a static geom other than the floor (last physics step)."""
        return self._obstacle_contact() is not None

    # ----------------------------------------------------------------- sensors

    def _sync_kinematics(self) -> None:
        # After mj_step, positions in data lag qpos by one integration step.
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)

    def sonar(self) -> SonarScan:
        """Read the 16-sonar ring now.

        Each cone is sampled by ``sonar_rays`` × ``len(sonar_elevations_deg)`` rays
        from the transducer (``mujoco.mj_multiRay``, robot excluded, floor hits
        ignored: at grazing incidence the floor reflects the ping away) and
        reduced to the first echo, the minimum distance. No echo within
        ``max_range`` reads ``max_range`` with ``no_echo`` True. Readings below
        ``min_range`` are reported as measured (fusion treats r < μ as invalid).
        The optional noise (config) is applied in this order: specular misses on
        oblique echoes, dropouts, then Gaussian range noise σ = range_sigma_rel·r
        (a noisy range at or beyond ``max_range`` becomes no echo; ranges are clipped at 0).

        Notes
        -----
        Speed, with readings unchanged: ``mj_multiRay`` spends most of a call
        bounding every geom within its ``cutoff``, so each fan is first cast
        with a cutoff just past this sonar's previous first echo. The cutoff
        drops only geoms whose bounding sphere lies wholly beyond it, so a
        first echo found at or inside it is the one a ``max_range`` cast finds;
        a fan that finds none there is cast again with ``max_range``. Surface
        normals are only computed when specular misses are on.
        """
        m, d, cfg = self.model, self.data, self.config
        self._sync_kinematics()
        sites = self._sonar_sites
        n, nray = len(sites), self._ray_local.shape[0]
        R = cfg.sonar_max_range
        pnts = d.site_xpos[sites]
        rots = d.site_xmat[sites].reshape(n, 3, 3)
        dirs = np.matmul(rots, self._ray_local_t).transpose(0, 2, 1)  # (n, nray, 3) world
        flat_dirs = dirs.reshape(n, 3 * nray)
        geom, dist = self._ray_geom, self._ray_dist
        normal = self._ray_normal if cfg.specular_prob > 0 else None
        cutoff = self._ray_cutoff if self._cutoff_shortcut else np.full(n, R)
        groups, base = self._ray_groups, self._base

        def cast(i: int, cut: float) -> None:
            mujoco.mj_multiRay(
                m,
                d,
                pnts[i],
                flat_dirs[i],
                groups,
                1,
                base,
                geom[i],
                dist[i],
                None if normal is None else normal[i],
                nray,
                cut,
            )

        for i in range(n):
            cast(i, cutoff[i])
        dist_hit = np.where(self._ray_ignored[geom], np.inf, dist)
        k = np.argmin(dist_hit, axis=1)
        rows = np.arange(n)
        ranges = dist_hit[rows, k]
        redo = np.flatnonzero(~(ranges <= cutoff) & (cutoff < R))
        if redo.size:
            for i in redo:
                cast(i, R)
            dist_hit[redo] = np.where(self._ray_ignored[geom[redo]], np.inf, dist[redo])
            k[redo] = np.argmin(dist_hit[redo], axis=1)
            ranges[redo] = dist_hit[redo, k[redo]]
        no_echo = ~(ranges < R)
        if self._cutoff_shortcut:
            # Half a metre past the last echo: measured on the office drive
            # (benchmarks/bench_world.py), fewer than one fan in 50 is cast twice.
            self._ray_cutoff = np.where(no_echo, R, np.minimum(ranges + _CUTOFF_MARGIN, R))
        poses = np.column_stack([pnts[:, 0], pnts[:, 1], np.arctan2(rots[:, 1, 0], rots[:, 0, 0])])
        if cfg.specular_prob > 0 or cfg.dropout_prob > 0 or cfg.range_sigma_rel > 0:
            # Fixed draws per scan, so the stream does not depend on what was seen.
            u_spec, u_drop = self._rng.random(n), self._rng.random(n)
            z = self._rng.standard_normal(n)
            if normal is not None:
                nrm = normal.reshape(n, nray, 3)[rows, k]
                cos_inc = np.abs(np.einsum("si,si->s", nrm, dirs[rows, k]))
                incidence = np.where(no_echo, 0.0, np.arccos(np.minimum(cos_inc, 1.0)))
                oblique = incidence > math.radians(cfg.specular_incidence_deg)
                no_echo |= oblique & (u_spec < cfg.specular_prob)
            no_echo |= u_drop < cfg.dropout_prob
            noisy = np.maximum(
                ranges + cfg.range_sigma_rel * np.where(no_echo, 0.0, ranges) * z, 0.0
            )
            ranges = np.where(no_echo, ranges, noisy)
            no_echo |= ~(ranges < R)
        ranges = np.where(no_echo, R, ranges)
        return SonarScan(
            ranges=ranges,
            poses=poses,
            aperture=cfg.sonar_aperture,
            min_range=cfg.sonar_min_range,
            max_range=R,
            no_echo=no_echo,
            time=self.time,
        )

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) of both cameras, pixels, OpenCV convention (pixel centres at integers).

        MuJoCo's perspective projection maps the optical axis to the image centre
        W/2, H/2 measured from the image corner; in OpenCV's convention, where
        pixel (0, 0) has its centre at (0, 0), that is (W−1)/2, (H−1)/2.
        f = (H/2) / tan(fovy/2), square pixels.
        """
        cfg = self.config
        f = (cfg.camera_height / 2) / math.tan(math.radians(cfg.camera_fovy_deg) / 2)
        return (f, f, (cfg.camera_width - 1) / 2, (cfg.camera_height - 1) / 2)

    def camera_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World-from-camera 4×4 of the left and right cameras, OpenCV optical frame."""
        self._sync_kinematics()
        out = []
        for cam in self._cams:
            T = np.eye(4)
            T[:3, :3] = self.data.cam_xmat[cam].reshape(3, 3) @ _OPENCV_FROM_MUJOCO_CAM
            T[:3, 3] = self.data.cam_xpos[cam]
            out.append(T)
        return out[0], out[1]

    def _make_renderer(self):
        from ._gl import check_gl

        check_gl()
        cfg = self.config
        renderer = mujoco.Renderer(self.model, cfg.camera_height, cfg.camera_width)
        opt = mujoco.MjvOption()
        # The sonar rays and sites must never appear in the images.
        opt.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = 0
        opt.sitegroup[:] = 0
        self._scene_option = opt
        return renderer

    def stereo(self) -> StereoFrame:
        """Render the stereo pair now (the renderer and its GL context are created on first call).

        Raises
        ------
        sim.GLUnavailableError
            No EGL/OSMesa context can be made (the message names the packages to install).
        """
        if self._renderer is None:
            self._renderer = self._make_renderer()
        left_pose, right_pose = self.camera_poses()
        images = []
        for cam in self._cams:
            self._renderer.update_scene(self.data, camera=cam, scene_option=self._scene_option)
            images.append(self._renderer.render())
        return StereoFrame(
            left=images[0],
            right=images[1],
            intrinsics=self.intrinsics,
            baseline=self.config.stereo_baseline,
            left_pose=left_pose,
            right_pose=right_pose,
            time=self.time,
        )

    # ----------------------------------------------------------------- ground truth

    def ground_truth(self, resolution: float = 0.05) -> tuple[np.ndarray, GridSpec]:
        """Occupancy grid of the static obstacles in the sonar's height band.

        A cell is occupied when it overlaps (shares a positive area with) the
        footprint of a static geom (not the floor, not the robot) cut to the band
        ``sonar_height ± truth_band``: the xy projection of geom ∩ band, exact for
        boxes and for upright cylinders and capsules, spheres and ellipsoids (see
        ``_rasterize_geom``). Mesh and height-field geoms are skipped with a warning.
        The grid covers the floor's extent (for an infinite plane: the static geoms'
        bounds plus 0.5 m).

        Returns
        -------
        occupied : (rows, cols) bool
        spec : fusion.GridSpec
        """
        try:
            res = float(resolution)
        except (TypeError, ValueError):
            raise ValueError(f"resolution must be a number, got {resolution!r}") from None
        if not (math.isfinite(res) and res > 0):
            raise ValueError(f"resolution must be > 0, got {resolution!r}")
        if res in self._truth_cache:
            occ, spec = self._truth_cache[res]
            return occ.copy(), spec
        xmin, ymin, xmax, ymax = self._floor_rect
        spec = GridSpec.from_bounds(xmin, ymin, xmax, ymax, res)
        occ = np.zeros(spec.shape, bool)
        m, d = self.model, self.data
        lo = self._floor_z + self.config.sonar_height - self.config.truth_band
        hi = self._floor_z + self.config.sonar_height + self.config.truth_band
        G = mujoco.mjtGeom
        for g in np.flatnonzero(self._obstacle_geom):
            gtype = int(m.geom_type[g])
            if gtype in (G.mjGEOM_MESH, G.mjGEOM_HFIELD, G.mjGEOM_SDF):
                warnings.warn(
                    f"ground_truth skips {m.geom(g).name or g!r}: "
                    "mesh/hfield geoms are not rasterized",
                    stacklevel=2,
                )
                continue
            if gtype == G.mjGEOM_PLANE:
                continue
            pos = d.geom_xpos[g].copy()
            rot = d.geom_xmat[g].reshape(3, 3).copy()
            # Window of cells under the geom's bounding radius.
            rad = float(m.geom_rbound[g]) + res
            r0, c0 = spec.world_to_cell(pos[0] - rad, pos[1] - rad, check=False)
            r1, c1 = spec.world_to_cell(pos[0] + rad, pos[1] + rad, check=False)
            r0, c0 = max(int(r0), 0), max(int(c0), 0)
            r1, c1 = min(int(r1) + 1, spec.shape[0]), min(int(c1) + 1, spec.shape[1])
            if r0 >= r1 or c0 >= c1:
                continue
            rows, cols = np.mgrid[r0:r1, c0:c1]
            X, Y = spec.cell_to_world(rows, cols)
            mask = _rasterize_geom(gtype, m.geom_size[g], pos, rot, lo, hi, X, Y, res / 2)
            if mask is not None:
                occ[r0:r1, c0:c1] |= mask
        self._truth_cache[res] = (occ, spec)
        return occ.copy(), spec

    # ----------------------------------------------------------------- lifetime

    def close(self) -> None:
        """Release the renderer and its GL context (the world stays usable; stereo() reopens)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        x, y, t = self.pose()
        return (
            f"World(scene={self.scene_name!r}, pose=({x:.2f}, {y:.2f}, {t:.2f}), "
            f"time={self.time:.2f})"
        )
