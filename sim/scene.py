"""Scene loading: a static MJCF scene (built-in, generated or a user's file) plus the robot.

:func:`build_model` parses the scene, checks that it holds static geometry only (no joints,
no actuators, no robot of ours), gives it a floor and a light if it lacks them, attaches
``assets/pioneer.xml`` with :class:`mujoco.MjSpec` (prefix :data:`ROBOT_PREFIX`, sonars and
cameras moved to the config's heights) and compiles the result for :class:`sim.World`.
The static-scene rules are listed in docs/world.md ("Bring your own scene").
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from ._assets import asset_path, assets_dir
from .config import WorldConfig

__all__ = [
    "BUILTIN_SCENES",
    "ROBOT_MARKERS",
    "ROBOT_PREFIX",
    "SCENE_FAMILIES",
    "SONAR_NAMES",
    "aabb_xy_bounds",
    "add_floor_and_light",
    "as_start",
    "build_model",
    "check_static",
    "compile_spec",
    "is_floor",
    "load_scene",
    "robot_spec",
    "static_bounds",
    "wheel_geometry",
    "yaw_quat",
]

#: Seeded scene families: ``make_world(name, seed=s)`` builds layout ``s`` of the family
#: (``sim.families.generate_family``; "random" is the random office of ``sim.layout``).
SCENE_FAMILIES = ("random", "corridor", "clutter", "maze", "rooms")

#: Scene names make_world understands besides a file path: the built-in office and the
#: seeded families of :data:`SCENE_FAMILIES`.
BUILTIN_SCENES = ("office", *SCENE_FAMILIES)

#: Prefix of every robot element once attached ("pioneer/base", "pioneer/sonar_03", ...).
ROBOT_PREFIX = "pioneer/"

#: Sonar sites in ring order (ARIA numbering: 0 is the front-left side sonar, clockwise).
SONAR_NAMES = tuple(f"sonar_{i:02d}" for i in range(16))

#: Names in pioneer.xml that mark a scene file as already holding our robot.
ROBOT_MARKERS = frozenset({"left_wheel", "right_wheel", "left_motor", "right_motor", "sonar_00"})


def yaw_quat(theta: float) -> list[float]:
    """Quaternion (w, x, y, z) of a turn by ``theta`` radians about +z."""
    return [math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)]


def as_start(start: Sequence[float]) -> np.ndarray:
    """``(x, y)`` or ``(x, y, θ)`` as a float (3,) pose; ``ValueError`` if it is not one."""
    try:
        arr = np.asarray(start, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"start must be (x, y) or (x, y, theta), got {start!r}") from None
    if arr.shape[0] == 2:
        arr = np.append(arr, 0.0)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"start must be (x, y) or (x, y, theta) finite numbers, got {start!r}")
    return arr


def load_scene(scene: str | os.PathLike, seed: int | None) -> tuple[mujoco.MjSpec, str]:
    """Parse the static scene into an MjSpec and name it; clear errors for bad scenes.

    ``"office"`` is ``assets/office.xml``; a name in :data:`SCENE_FAMILIES` generates that
    family's layout ``seed`` (None: 0), named ``"<family>:<seed>"``; anything else is the
    path of an MJCF file.
    """
    if isinstance(scene, str) and scene in SCENE_FAMILIES:
        # Lazily: the generators (and the robot geometry they compile) only for these scenes.
        from .families import family_mjcf

        layout_seed = 0 if seed is None else int(seed)
        xml = family_mjcf(scene, layout_seed)
        try:
            spec = mujoco.MjSpec.from_string(xml)
        except Exception as exc:
            raise ValueError(
                f"{scene} layout (seed {layout_seed}) is not valid MJCF: {exc}"
            ) from None
        # The generated XML names textures relative to the built-in assets folder.
        spec.modelfiledir = str(assets_dir())
        return spec, f"{scene}:{layout_seed}"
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


def check_static(spec: mujoco.MjSpec, scene_name: str) -> None:
    """Refuse scenes that hold a robot (ours or any jointed body): static geometry only."""
    names = set()
    for group in (spec.bodies, spec.joints, spec.actuators, spec.sites, spec.cameras):
        names.update(el.name for el in group if el.name)
    if names & ROBOT_MARKERS or any(n.startswith(ROBOT_PREFIX) for n in names):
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


def compile_spec(spec: mujoco.MjSpec, scene_name: str) -> mujoco.MjModel:
    """Compile ``spec``; a failure is a ``ValueError`` naming the scene and MuJoCo's reason."""
    try:
        return spec.compile()
    except Exception as exc:
        raise ValueError(f"scene {scene_name!r} does not compile: {exc}") from None


def is_floor(model: mujoco.MjModel, g: int) -> bool:
    """Whether geom ``g`` is the floor: named ``"floor"`` or any plane."""
    return model.geom(g).name == "floor" or model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE


_BOX_SIGNS = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T


def aabb_xy_bounds(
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


def static_bounds(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...] | None:
    """World (xmin, ymin, xmax, ymax) of the static non-floor geoms, from their AABBs."""
    return aabb_xy_bounds(model, data, [g for g in range(model.ngeom) if not is_floor(model, g)])


def add_floor_and_light(spec: mujoco.MjSpec, scene_name: str) -> None:
    """Give a scene without a floor plane a checker floor, and one without lights a lamp."""
    model = compile_spec(spec, scene_name)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    has_floor = any(is_floor(model, g) for g in range(model.ngeom))
    bounds = static_bounds(model, data) or (-5.0, -5.0, 5.0, 5.0)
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


def robot_spec(config: WorldConfig) -> mujoco.MjSpec:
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
    radius, track = wheel_geometry(robot)
    wheel_max = (config.max_linear_speed + config.max_angular_speed * track / 2) / radius
    for act in robot.actuators:
        act.ctrlrange = [-wheel_max, wheel_max]
    return robot


def wheel_geometry(robot: mujoco.MjSpec) -> tuple[float, float]:
    """Wheel radius and track (distance between the wheel contact lines), metres."""
    radius = float(robot.geom("left_wheel").size[0])
    track = float(robot.body("left_wheel").pos[1] - robot.body("right_wheel").pos[1])
    return radius, track




def build_model(
    scene: str | os.PathLike,
    *,
    seed: int | None,
    start: Sequence[float] | None,
    config: WorldConfig,
) -> tuple[mujoco.MjModel, str]:
    """Load, check and complete the static scene, attach the robot and compile.

    Parameters are those of :func:`sim.make_world`. The robot is attached at ``start`` when
    given (else at the origin; :class:`sim.World` moves it to its start pose).

    Returns
    -------
    model : mujoco.MjModel
    scene_name : str
        ``"office"``, ``"<family>:<seed>"`` or the scene file's path.
    """
    spec, scene_name = load_scene(scene, seed)
    check_static(spec, scene_name)
    add_floor_and_light(spec, scene_name)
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
    robot = robot_spec(config)
    mount = spec.worldbody.add_frame(name="pioneer_mount")
    if start is not None:
        start_pose = as_start(start)
        mount.pos = [start_pose[0], start_pose[1], 0.0]
        mount.quat = yaw_quat(start_pose[2])
    spec.attach(robot, prefix=ROBOT_PREFIX, frame=mount)
    return compile_spec(spec, scene_name), scene_name
