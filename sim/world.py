"""The simulated world: a static scene, the Pioneer-like robot, its sonar ring and stereo pair.

``make_world`` builds the scene with the robot attached (``sim.scene``) and wraps the
compiled model in a :class:`World`, which drives the robot, reads its sensors and
rasterizes the ground truth (``sim.raster``). Everything it returns is plain numpy or a
``fusion.types`` container: ``sim`` never hands out MuJoCo objects except
``World.model`` / ``World.data`` for callers who want them.

Frames and units: world x, y metres on the floor, z up; headings θ radians
counter-clockwise from +x; camera poses world-from-camera in the OpenCV optical
frame (x right, y down, z forward). See docs/world.md.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence

import mujoco
import numpy as np

from ..fusion.types import GridSpec, SonarScan, StereoFrame
from . import raster
from .config import WorldConfig
from .robot import RobotGeometry
from .scene import (
    BUILTIN_SCENES,
    ROBOT_PREFIX,
    SCENE_FAMILIES,
    SONAR_NAMES,
    aabb_xy_bounds,
    as_start,
    build_model,
    is_floor,
    yaw_quat,
)

__all__ = [
    "BUILTIN_SCENES",
    "ROBOT_PREFIX",
    "SCENE_FAMILIES",
    "SONAR_NAMES",
    "World",
    "WorldConfig",
    "make_world",
]

#: How far past a sonar's last first echo its next fan is first cast, metres (see World.sonar).
_CUTOFF_MARGIN = 0.5

_OPENCV_FROM_MUJOCO_CAM = np.diag([1.0, -1.0, -1.0])

#: MuJoCo's primitive geom types as the rasterizer's solid kinds.
_SOLID_KIND = {
    int(mujoco.mjtGeom.mjGEOM_BOX): raster.BOX,
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): raster.CYLINDER,
    int(mujoco.mjtGeom.mjGEOM_SPHERE): raster.SPHERE,
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): raster.CAPSULE,
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): raster.ELLIPSOID,
}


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
        ``"office"`` (assets/office.xml); a family of :data:`SCENE_FAMILIES`
        (``"random"`` offices, ``"corridor"``, ``"clutter"``, ``"maze"``, ``"rooms"``:
        the layout that ``sim.families.generate_family(scene, seed)`` draws); or the path
        of an MJCF file with static geometry only (no joints, no robot; see docs/world.md).
    seed : int, optional
        Seeds the generated layout and the sonar noise (one ``numpy.random.Generator``).
        None: layout 0 and unseeded noise.
    start : (x, y, θ), optional
        Start pose of the robot; default the scene's ``<custom>`` numeric ``start``,
        else the free spot nearest the floor's centre with the robot's turning clearance
        (``RobotGeometry.turn_clearance`` for the config's sonar blind zone).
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
    model, scene_name = build_model(scene, seed=seed, start=start, config=config)
    return World(model, config=config, seed=seed, start=start, scene_name=scene_name)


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
        ``"office"``, ``"<family>:<seed>"`` (e.g. ``"maze:3"``) or the scene file's path.
    default_start : ndarray (3,) or None
        The scene's ``<custom>`` numeric ``start`` (x, y, θ).
    default_goal : ndarray (2,) or None
        The scene's ``<custom>`` numeric ``goal`` (x, y).
    start : ndarray (3,)
        The pose :meth:`reset` returns to by default.
    robot_geometry : RobotGeometry
        The robot's footprint, extents and radii in its own frame, from this world's
        compiled model: the robot geoms that can touch the scene (chassis, wheels, caster;
        not the visual-only ones). Equal to ``sim.robot_geometry()``, which needs no world.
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
        floor = np.array([is_floor(m, g) for g in range(m.ngeom)], bool) & static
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
        # The robot is attached level at its mount, so its frame is the base body's frame.
        collide = (m.geom_contype | m.geom_conaffinity) != 0
        self.robot_geometry = RobotGeometry.from_model(
            m, self.data, self._base, np.flatnonzero(robot & collide)
        )
        self._floor_rect = self._floor_extent()
        self.default_start = self._numeric("start", (2, 3))
        if self.default_start is not None and self.default_start.shape[0] == 2:
            self.default_start = np.append(self.default_start, 0.0)
        goal = self._numeric("goal", (2,))
        self.default_goal = goal
        if start is not None:
            self.start = as_start(start)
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
        bounds = aabb_xy_bounds(m, d, np.flatnonzero(self._obstacle_geom))
        if bounds is None:
            return (-5.0, -5.0, 5.0, 5.0)
        return (bounds[0] - 0.5, bounds[1] - 0.5, bounds[2] + 0.5, bounds[3] + 0.5)

    def _free_start(self) -> np.ndarray:
        occ, spec = self.ground_truth(0.05)
        # Centre-to-centre distance overstates the gap to a cell's edge by half a cell.
        clearance = raster.clearance(occ, spec.resolution) - spec.resolution / 2
        X, Y = spec.cell_centres()
        xmin, ymin, xmax, ymax = self._floor_rect
        edge = np.minimum.reduce([X - xmin, xmax - X, Y - ymin, ymax - Y])
        need = self.robot_geometry.turn_clearance(self.config.sonar_min_range)
        ok = (clearance >= need) & (edge >= need)
        if not ok.any():
            raise ValueError(
                f"scene {self.scene_name!r} has no free spot with {need:.3f} m clearance "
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
        pose = self.start if start is None else as_start(start)
        xmin, ymin, xmax, ymax = self._floor_rect
        if not (xmin <= pose[0] <= xmax and ymin <= pose[1] <= ymax):
            raise ValueError(
                f"start ({pose[0]:.3f}, {pose[1]:.3f}) is outside the floor "
                f"[{xmin:.2f}, {xmax:.2f}] x [{ymin:.2f}, {ymax:.2f}]"
            )
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._qadr : self._qadr + 3] = [pose[0], pose[1], self._floor_z]
        d.qpos[self._qadr + 3 : self._qadr + 7] = yaw_quat(pose[2])
        mujoco.mj_forward(m, d)
        hit = self._obstacle_contact()
        self._touched = hit  # until the first step, collided() reports the contact at rest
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
        # Contacts are checked after every physics step, not only the last: a
        # chassis pushed into a wall rocks off it and back within a command, and
        # a corner can graze a post and leave it between two checks.
        touched = None
        for _ in range(nstep):
            mujoco.mj_step(self.model, self.data)
            if touched is None:
                touched = self._obstacle_contact()
        self._touched = touched

    @property
    def robot_footprint(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)``: the robot's collision geoms in its own frame, metres.

        The xy bounding box of :attr:`robot_geometry`'s footprint (robot frame: x forward,
        y left). Safety checks such as the autopilot's use it.
        """
        g = self.robot_geometry
        return (-g.back, g.front, -g.right, g.left)

    def pose(self) -> np.ndarray:
        """Return the true robot pose (x, y, θ) of the wheel-axle midpoint, θ in (−π, π]."""
        q = self.data.qpos[self._qadr : self._qadr + 7]
        w, x, y, z = q[3:]
        theta = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.array([q[0], q[1], theta])

    def collided(self) -> bool:
        """Whether a robot geom touched a static geom other than the floor.

        During any physics step of the last :meth:`step`; before the first one
        after a reset, whether it touches one now.
        """
        return self._touched is not None

    @property
    def last_contact(self) -> str | None:
        """Name of the first static non-floor geom :meth:`collided` saw touched, or None."""
        return None if self._touched is None else self.model.geom(self._touched).name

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
            # Half a metre past the last echo: an echo seldom moves that far
            # between scans, so few fans need the second, full-range cast.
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

    @property
    def has_renderer(self) -> bool:
        """Whether this world holds a renderer (and so a GL context) now."""
        return self._renderer is not None

    @property
    def ray_directions(self) -> np.ndarray:
        """``(n_rays, 3)`` unit directions sampling each sonar cone, sonar frame (a copy)."""
        return self._ray_local.copy()

    def render_camera(self, index: int) -> np.ndarray:
        """Render one camera of the stereo pair (0 left, 1 right): ``(H, W, 3)`` uint8.

        Raises
        ------
        sim.GLUnavailableError
            No EGL/OSMesa context can be made (the message names the packages to install).
        """
        if self._renderer is None:
            self._renderer = self._make_renderer()
        self._renderer.update_scene(self.data, camera=self._cams[index],
                                    scene_option=self._scene_option)
        return self._renderer.render()

    def stereo(self) -> StereoFrame:
        """Render the stereo pair now (the renderer and its GL context are created on first call).

        Raises
        ------
        sim.GLUnavailableError
            No EGL/OSMesa context can be made (the message names the packages to install).
        """
        left_pose, right_pose = self.camera_poses()
        images = [self.render_camera(i) for i in range(len(self._cams))]
        return StereoFrame(
            left=images[0],
            right=images[1],
            intrinsics=self.intrinsics,
            baseline=self.config.stereo_baseline,
            left_pose=left_pose,
            right_pose=right_pose,
            time=self.time,
        )

    @property
    def low_band(self) -> tuple[float, float]:
        """Heights (m, world z) of the obstacle band below the sonar ring: ``[h − b, h)``.

        ``h`` is the ring's height and ``b`` the ``truth_band`` half-height:
        the band of heights in which a static geom is an obstacle for the
        robot's body. The ring's cones lie in its plane (one horizontal fan by
        default), so a geom that ends below ``h`` (a low box, a step) gives no
        echo at any range. ``fusion.Mapper(low_band=...)`` takes the stereo
        landmarks in this band as evidence the sonar cannot clear.
        """
        h = self._floor_z + self.config.sonar_height
        return (h - self.config.truth_band, h)

    # ----------------------------------------------------------------- ground truth

    def ground_truth(self, resolution: float = 0.05) -> tuple[np.ndarray, GridSpec]:
        """Occupancy grid of the static obstacles in the sonar's height band.

        A cell is occupied when it overlaps (shares a positive area with) the
        footprint of a static geom (not the floor, not the robot) cut to the band
        ``sonar_height ± truth_band``: the xy projection of geom ∩ band, exact for
        boxes and for upright cylinders and capsules and spheres (``sim.raster``, the
        rasterizer the layout generators check their scenes with). Mesh and height-field
        geoms are skipped with a warning. The grid covers the floor's extent (for an
        infinite plane: the static geoms' bounds plus 0.5 m).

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
        band = (
            self._floor_z + self.config.sonar_height - self.config.truth_band,
            self._floor_z + self.config.sonar_height + self.config.truth_band,
        )
        occ = raster.rasterize(self._static_solids(), spec, band)
        self._truth_cache[res] = (occ, spec)
        return occ.copy(), spec

    def _static_solids(self) -> list[raster.Solid]:
        """Return the static obstacle geoms as rasterizer solids (meshes, height fields skipped)."""
        m, d = self.model, self.data
        solids = []
        for g in np.flatnonzero(self._obstacle_geom):
            kind = _SOLID_KIND.get(int(m.geom_type[g]))
            if kind is None:
                if int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_PLANE):
                    warnings.warn(
                        f"ground_truth skips {m.geom(g).name or g!r}: "
                        "mesh/hfield geoms are not rasterized",
                        stacklevel=3,
                    )
                continue
            solids.append(raster.Solid(kind, m.geom_size[g].copy(), d.geom_xpos[g].copy(),
                                       d.geom_xmat[g].reshape(3, 3).copy(), m.geom(g).name))
        return solids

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
