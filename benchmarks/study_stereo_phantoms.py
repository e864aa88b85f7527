"""Phantom stereo landmarks and stereo coverage per scene family (``StereoConfig``'s gates).

Puts the robot at seeded random collision-free poses 0.8-3.5 m from a wall or a piece of
furniture, facing it, in the built-in office and in generated scenes of every family
(``sim.families``), half of the views aimed at a periodic (checker or stripes) panel where
the scene has one; renders the stereo pair and runs ``fusion.detect_landmarks`` on it with
each setting compared. Every setting of a part sees the same images.

The truth is the scene's layout (``sim.layout``), not the renderer: its upright boxes and
cylinders with their true bottoms and tops, and the floor. Per landmark:

- ``ph3d``: farther than 0.1 m from every surface in 3-D (exact distance to the solids
  and the floor plane): a **phantom**, nothing is there. A desk top is a surface; the air
  above a low box is not.
- ``wrong``: the match is wrong: projected back into the left image, no pixel within one
  of the landmark's has a true disparity (a ray cast through the layout, checked against
  MuJoCo's own ray casts to 0.01 px) within 1 px of the measured one. Unlike ``ph3d``
  this separates matching errors from depth noise, which at 4-5 m alone moves a landmark
  by more than 0.1 m (``sigma_Z = Z² sigma_d / (f b)``).
- ``ph>3s``: phantoms farther from every surface than 3 of the depth standard deviations
  the landmark itself states along its camera ray (so its grid footprint is confidently
  wrong).
- ``ph2d``: planar distance over 0.1 m to the nearest occupied cell of a 1 cm raster of
  the solids cut to the landmark height band ``[z_lo, z_hi]`` (``sim.raster``: a cell is
  occupied when any part of a solid in the band overlaps it, so every solid is a vertical
  extrusion over the whole band). This is how ``landmark_evidence`` uses a landmark
  (heights dropped): an obstacle in the grid where there is none. Lenient above low boxes
  and under desk tops, which the extrusion fills, and strict at the floor.

Coverage (``cover``, ``cells``): from the left camera, the obstacle cells of a 5 cm raster
of the band that the camera sees (the first occupied cell along one horizontal ray per
image column, up to ``z_max`` in depth), and the share and number of them with a
non-phantom landmark in the cell or a neighbour. Frame time (``ms``): the median over the views of
``detect_landmarks``'s wall time per pair in this run (in the ``gates`` and ``features``
parts the fastest of three runs per view), OpenCV's threads left at their default; the
other columns depend only on the images.

Parts (``--part``):

- ``gates``: the match gates: the matcher before 0.2.0 (nearest neighbour over the whole
  right image, gated afterwards) against each option and the defaults; per family, split
  into periodic and other views.
- ``patch``: half-size and margin of the dense epipolar patch check.
- ``features``: SIFT's keypoint cap and contrast threshold, default gates.
- ``fov``: the cameras' vertical field of view (``sim.WorldConfig.camera_fovy_deg``; the
  images are rendered again per value), default gates and features.
- ``rate``: the stereo frame rate on a survey per family (:func:`survey_rate`; the first
  of ``--seeds``); not part of ``all``, it drives six surveys (ten minutes or more).

Run ``python -m sonarsift.benchmarks.study_stereo_phantoms`` (all parts: about ten
minutes on 2 cores; ``--part`` picks one, ``--seeds`` and ``--views`` trade time for
sample size).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from typing import NamedTuple

import numpy as np

#: Scenes: the built-in office and every generated family.
FAMILIES = ("office", "random", "corridor", "clutter", "maze", "rooms")
#: Layout seeds of the generated families. Corridor and maze scenes have periodic panels
#: on every seed; clutter on seeds 0, 4, 5 and rooms on 0, 3, 4, 5 (random offices never):
#: these seeds give every family that has them periodic views.
SEEDS = (0, 3, 4, 5)
#: A landmark farther than this from every surface is a phantom, metres.
PHANTOM_M = 0.1
#: Cell size of the fine rasters the planar distances use, metres.
FINE_RES = 0.01
#: Cell size of the coverage raster (the map's resolution), metres.
COVER_RES = 0.05

#: The settings of the ``gates`` part; "old" is the matcher before 0.2.0, "new" the defaults.
_OLD = dict(epipolar_search=False, cross_check=False, uniqueness="off", patch_check=0)
GATES = {
    "old": _OLD,
    "unique": {**_OLD, "uniqueness": "best"},
    "cross": {**_OLD, "cross_check": True},
    "band": {**_OLD, "epipolar_search": True},
    "band+cross": {**_OLD, "epipolar_search": True, "cross_check": True},
    "patch": {**_OLD, "patch_check": 5},
    "new": {},
    "new m0.15": {"patch_margin": 0.15},
    "new z4": {"z_max": 4.0},
}
#: The ``patch`` part: half-size and margin of the dense epipolar patch check.
PATCHES = {f"h{h} m{m:g}": dict(patch_check=h, patch_margin=m)
           for h in (2, 3, 5) for m in (0.0, 0.05, 0.1, 0.15)}
#: The settings of the ``features`` part (keypoint cap, contrast threshold).
FEATURES = {
    "n400 c0.04": dict(n_features=400, contrast_threshold=0.04),
    "n800 c0.04": dict(n_features=800, contrast_threshold=0.04),
    "n400 c0.02": dict(n_features=400, contrast_threshold=0.02),
    "n800 c0.02": dict(n_features=800, contrast_threshold=0.02),
    "n800 c0.01": dict(n_features=800, contrast_threshold=0.01),
    "all c0.02": dict(n_features=0, contrast_threshold=0.02),
}
#: Vertical fields of view of the ``fov`` part, degrees (60 is the robot's default).
FOVS = (60.0, 75.0, 90.0)
#: The ``rate`` part keeps every k-th frame of a survey that read the pair every step.
RATE_EVERY = (1, 2, 4, 8)


class View(NamedTuple):
    """One rendered pair: the frame, the scene and whether it aims at a periodic panel."""

    family: str
    seed: int
    periodic: bool
    frame: object  # fusion.StereoFrame


class Truth:
    """Distances from points to one scene's surfaces (see the module docstring).

    Parameters
    ----------
    layout : sim.layout.Layout
        The scene.
    band : (lo, hi)
        The landmark height band, metres.
    """

    def __init__(self, layout, band: tuple[float, float]):
        from ..fusion import GridSpec
        from ..sim import layout as L
        from ..sim import raster

        self.boxes = np.array([(b.cx, b.cy, b.hx, b.hy, b.yaw, b.z0, b.height)
                               for b in layout.boxes], float).reshape(-1, 7)
        self.cyls = np.array([(c.cx, c.cy, c.radius, c.z0, c.height) for c in layout.cylinders],
                             float).reshape(-1, 5)
        w, h = layout.size
        solids = L.layout_solids(layout)
        self.fine = GridSpec.from_bounds(0.0, 0.0, w, h, FINE_RES)
        self.cover = GridSpec.from_bounds(0.0, 0.0, w, h, COVER_RES)
        self.band_occ = raster.rasterize(solids, self.fine, band)
        self.edt_band = raster.clearance(self.band_occ, FINE_RES)
        self.cover_occ = raster.rasterize(solids, self.cover, band)

    def distance_3d(self, p: np.ndarray) -> np.ndarray:
        """Euclidean distance of each point ``(k, 3)`` to the nearest surface (floor included)."""
        p = np.asarray(p, float).reshape(-1, 3)
        best = np.abs(p[:, 2])  # the floor plane z = 0
        if len(self.boxes):
            cx, cy, hx, hy, yaw, z0, hz = self.boxes.T
            dx, dy = p[:, None, 0] - cx, p[:, None, 1] - cy
            c, s = np.cos(yaw), np.sin(yaw)
            q = np.stack([np.abs(c * dx + s * dy) - hx, np.abs(-s * dx + c * dy) - hy,
                          np.abs(p[:, None, 2] - (z0 + hz / 2)) - hz / 2], -1)
            best = np.minimum(best, np.abs(_sdf(q)).min(axis=1))
        if len(self.cyls):
            cx, cy, r, z0, hz = self.cyls.T
            q = np.stack([np.hypot(p[:, None, 0] - cx, p[:, None, 1] - cy) - r,
                          np.abs(p[:, None, 2] - (z0 + hz / 2)) - hz / 2], -1)
            best = np.minimum(best, np.abs(_sdf(q)).min(axis=1))
        return best

    def ray_depth(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """First-hit parameter ``s >= 0`` of rays ``origin + s * dirs`` (``(k, 3)``); inf: none.

        Exact for the layout's upright boxes (slabs in the box frame), upright cylinders
        (side and caps) and the floor plane z = 0. With ``dirs`` the camera rays
        ``R (x, y, 1)``, ``s`` is the depth along the optical axis.
        """
        o = np.asarray(origin, float).reshape(1, 3)
        v = np.asarray(dirs, float).reshape(-1, 3)
        with np.errstate(divide="ignore", invalid="ignore"):
            best = np.where(v[:, 2] < 0, -o[0, 2] / v[:, 2], np.inf)
            if len(self.boxes):
                cx, cy, hx, hy, yaw, z0, hz = self.boxes.T
                c, s_ = np.cos(yaw), np.sin(yaw)
                ox, oy = o[0, 0] - cx, o[0, 1] - cy
                lo_ = [-hx, -hy, z0]
                hi_ = [hx, hy, z0 + hz]
                oo = [c * ox + s_ * oy, -s_ * ox + c * oy, np.full_like(cx, o[0, 2])]
                vv = [v[:, None, 0] * c + v[:, None, 1] * s_, -v[:, None, 0] * s_
                      + v[:, None, 1] * c, np.repeat(v[:, None, 2], len(cx), 1)]
                t0 = np.zeros((len(v), len(cx)))
                t1 = np.full((len(v), len(cx)), np.inf)
                for a in range(3):
                    ta = (lo_[a] - oo[a]) / vv[a]
                    tb = (hi_[a] - oo[a]) / vv[a]
                    par = vv[a] == 0
                    inside = (oo[a] >= lo_[a]) & (oo[a] <= hi_[a])
                    ta = np.where(par, np.where(inside, -np.inf, np.inf), ta)
                    tb = np.where(par, np.where(inside, np.inf, -np.inf), tb)
                    t0 = np.maximum(t0, np.minimum(ta, tb))
                    t1 = np.minimum(t1, np.maximum(ta, tb))
                hit = t0 <= t1
                best = np.minimum(best, np.where(hit, t0, np.inf).min(axis=1))
            if len(self.cyls):
                cx, cy, r, z0, hz = self.cyls.T
                ox, oy = o[0, 0] - cx, o[0, 1] - cy
                a = v[:, None, 0] ** 2 + v[:, None, 1] ** 2
                b = 2 * (ox * v[:, None, 0] + oy * v[:, None, 1])
                cc = ox**2 + oy**2 - r**2
                disc = b * b - 4 * a * cc
                ts = (-b - np.sqrt(disc)) / (2 * a)
                zs = o[0, 2] + ts * v[:, None, 2]
                side = (disc >= 0) & (ts >= 0) & (zs >= z0) & (zs <= z0 + hz)
                t = np.where(side, ts, np.inf)
                for zc in (z0, z0 + hz):
                    tc = (zc - o[0, 2]) / v[:, None, 2]
                    xc = ox + tc * v[:, None, 0]
                    yc = oy + tc * v[:, None, 1]
                    cap = (tc >= 0) & (xc**2 + yc**2 <= r**2)
                    t = np.minimum(t, np.where(cap, tc, np.inf))
                best = np.minimum(best, t.min(axis=1))
        return np.where(best >= 0, best, np.inf)

    def distance_2d(self, p: np.ndarray) -> np.ndarray:
        """Planar distance of each point to the nearest occupied cell of the fine band raster."""
        edt = self.edt_band
        r, c = self.fine.world_to_cell(p[:, 0], p[:, 1], check=False)
        r = np.asarray(r, np.int64)
        c = np.asarray(c, np.int64)
        on = (r >= 0) & (r < edt.shape[0]) & (c >= 0) & (c < edt.shape[1])
        out = np.full(len(p), np.inf)
        out[on] = edt[r[on], c[on]]
        return out

    def visible_cells(self, frame, z_max: float) -> np.ndarray:
        """Flat indices of the coverage raster's obstacle cells the left camera sees."""
        fx, _, cx, _ = frame.intrinsics
        width = frame.left.shape[1]
        T = np.asarray(frame.left_pose)
        cam = T[:3, 3]
        u = np.arange(width, dtype=float)
        rays_c = np.stack([(u - cx) / fx, np.zeros(width), np.ones(width)], 1)
        rays_w = rays_c @ T[:3, :3].T
        dirs = rays_w[:, :2] / np.linalg.norm(rays_w[:, :2], axis=1, keepdims=True)
        # Depth along the optical axis <= z_max: range <= z_max / cos(angle off the axis).
        reach = z_max * np.linalg.norm(rays_c, axis=1)
        step = COVER_RES / 4
        s = np.arange(0.0, float(reach.max()) + step, step)
        x = cam[0] + dirs[:, None, 0] * s[None]
        y = cam[1] + dirs[:, None, 1] * s[None]
        r, c = self.cover.world_to_cell(x, y, check=False)
        r, c = np.asarray(r, np.int64), np.asarray(c, np.int64)
        rows, cols = self.cover.shape
        on = (r >= 0) & (r < rows) & (c >= 0) & (c < cols) & (s[None] <= reach[:, None])
        hit = np.zeros(on.shape, bool)
        hit[on] = self.cover_occ[r[on], c[on]]
        first = np.argmax(hit, axis=1)
        seen = hit[np.arange(width), first]
        return np.unique(r[seen, first[seen]] * cols + c[seen, first[seen]])


def _sdf(q: np.ndarray) -> np.ndarray:
    """Signed distance from the per-axis excess ``q`` (last axis) of a box-like solid."""
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def scene_layout(family: str, seed: int):
    """Return the layout of scene ``family`` (``"office"`` or a family) drawn from ``seed``."""
    from ..sim import layout as L
    from ..sim.families import generate_family

    return L.office_layout() if family == "office" else generate_family(family, seed)


def _periodic_solids(layout):
    from ..sim import layout as L

    return [s for s, b in zip(L.layout_solids(layout), layout.boxes, strict=False)
            if b.material in L.PERIODIC_MATERIALS]


def _faces(occ: np.ndarray) -> np.ndarray:
    """Occupied cells with a free 4-neighbour (the surfaces a camera can look at)."""
    pad = np.pad(occ, 1, constant_values=True)
    free_nb = ~pad[:-2, 1:-1] | ~pad[2:, 1:-1] | ~pad[1:-1, :-2] | ~pad[1:-1, 2:]
    return np.flatnonzero(occ & free_nb)


def sample_poses(world, layout, truth: Truth, rng: np.random.Generator, n: int,
                 periodic_share: float = 0.5) -> list[tuple[np.ndarray, bool]]:
    """``n`` collision-free robot poses facing a surface 0.8–3.5 m away, seeded.

    A target is drawn on the faces of the band raster (of the periodic panels for a
    ``periodic_share`` of the views, where the scene has any), then a robot position at
    a random bearing and distance from it with the robot's turning clearance and a clear
    line of sight from the camera, heading at the target ±0.25 rad.
    """
    from ..sim import raster

    occ5, spec5 = world.ground_truth(0.05)
    clear = raster.clearance(occ5, 0.05)
    need = world.robot_geometry.circumscribed_radius + 0.05
    fine = truth.fine
    faces = _faces(truth.band_occ)
    per = _periodic_solids(layout)
    per_faces = None
    if per:
        per_occ = raster.rasterize(per, fine, (world.config.camera_mount_height - 0.2,
                                               world.config.camera_mount_height + 0.2))
        per_faces = np.intersect1d(_faces(per_occ), faces)
        if per_faces.size == 0:
            per_faces = None
    fwd = 0.15  # camera ahead of the base (assets/pioneer.xml), for the line of sight
    out: list[tuple[np.ndarray, bool]] = []
    for _ in range(200 * n):
        if len(out) >= n:
            break
        want_periodic = per_faces is not None and len(out) < round(periodic_share * n)
        pool = per_faces if want_periodic else faces
        cell = int(pool[rng.integers(pool.size)])
        tr, tc = divmod(cell, fine.shape[1])
        tx, ty = (float(v) for v in fine.cell_to_world(tr, tc))
        dist = float(rng.uniform(0.8, 3.5))
        bearing = float(rng.uniform(-math.pi, math.pi))
        x, y = tx + dist * math.cos(bearing), ty + dist * math.sin(bearing)
        if not spec5.contains(x, y):
            continue
        r5, c5 = spec5.world_to_cell(x, y)
        if clear[r5, c5] < need:
            continue
        heading = math.atan2(ty - y, tx - x)
        camx, camy = x + fwd * math.cos(heading), y + fwd * math.sin(heading)
        if not _line_of_sight(truth, (camx, camy), (tx, ty)):
            continue
        theta = heading + float(rng.uniform(-0.25, 0.25))
        try:
            world.reset((x, y, theta))
        except ValueError:
            continue
        out.append((np.array([x, y, theta]), want_periodic))
    return out


def _line_of_sight(truth: Truth, a, b) -> bool:
    """No band obstacle between ``a`` and ``b`` except within 3 cm of ``b``."""
    length = math.dist(a, b)
    s = np.arange(0.0, max(length - 0.03, 0.0), FINE_RES / 2)
    x = a[0] + (b[0] - a[0]) * s / length
    y = a[1] + (b[1] - a[1]) * s / length
    r, c = truth.fine.world_to_cell(x, y, check=False)
    r, c = np.asarray(r, np.int64), np.asarray(c, np.int64)
    rows, cols = truth.band_occ.shape
    if np.any((r < 0) | (r >= rows) | (c < 0) | (c >= cols)):
        return False
    return not bool(truth.band_occ[r, c].any())


def render_views(scenes, n_views: int, *, fovy: float = 60.0, seed: int = 0,
                 stereo_config=None) -> tuple[list[View], dict]:
    """Render ``n_views`` pairs per scene; returns the views and each scene's :class:`Truth`."""
    from .. import fusion, sim

    cfg = fusion.StereoConfig() if stereo_config is None else stereo_config
    views: list[View] = []
    truths: dict = {}
    wcfg = dataclasses.replace(sim.WorldConfig(), camera_fovy_deg=float(fovy))
    truth_band = (wcfg.sonar_height - wcfg.truth_band, wcfg.sonar_height + wcfg.truth_band)
    for k, (family, layout_seed) in enumerate(scenes):
        layout = scene_layout(family, layout_seed)
        world = sim.make_world(family, seed=None if family == "office" else layout_seed,
                               config=wcfg)
        try:
            truth = Truth(layout, (cfg.z_lo, cfg.z_hi))
            # The layout is the world's scene: the same raster from both (a check that the
            # distances are measured to what was rendered). The MJCF rounds coordinates to
            # 0.1 mm, which can flip a cell a face barely touches, so allow one cell.
            occ_w, spec_w = world.ground_truth(0.05)
            occ_l = raster_of(layout, spec_w, truth_band)
            if not (_within_one_cell(occ_w, occ_l) and _within_one_cell(occ_l, occ_w)):
                raise RuntimeError(f"{family}:{layout_seed}: layout and world truth differ")
            truths[(family, layout_seed)] = truth
            rng = np.random.default_rng([seed, k, layout_seed])
            for pose, periodic in sample_poses(world, layout, truth, rng, n_views):
                world.reset(pose)
                views.append(View(family, layout_seed, periodic, world.stereo()))
        finally:
            world.close()
    return views, truths


def _within_one_cell(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether every occupied cell of ``a`` is within one cell of an occupied cell of ``b``."""
    from scipy import ndimage

    return not bool((a & ~ndimage.binary_dilation(b, np.ones((3, 3), bool))).any())


def raster_of(layout, spec, band) -> np.ndarray:
    """Rasterize the layout's solids on ``spec`` in ``band`` (``sim.raster``)."""
    from ..sim import layout as L
    from ..sim import raster

    return raster.rasterize(L.layout_solids(layout), spec, band)


def evaluate(views: list[View], truths: dict, cfg, repeats: int = 1) -> list[dict]:
    """Per view: landmarks, phantoms by each distance, frame time, coverage.

    The frame time is the fastest of ``repeats`` runs (the result is the same each time:
    SIFT is deterministic), which takes out most of a shared host's scatter.
    """
    from .. import fusion

    rows = []
    for v in views:
        truth = truths[(v.family, v.seed)]
        ms = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            lm = fusion.landmarks_from_frame(v.frame, cfg)
            ms = min(ms, 1e3 * (time.perf_counter() - t0))
        p = lm.points
        d3 = truth.distance_3d(p)
        d2 = truth.distance_2d(p)
        good = d3 <= PHANTOM_M
        wrong = _wrong_matches(truth, v.frame, lm)
        # Depth standard deviation the landmark states, along its camera ray: a phantom
        # farther off than 3 of them is not explained by the depth noise model.
        ray = p - lm.camera
        ray /= np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-12)
        s_ray = np.sqrt(np.einsum("ni,nij,nj->n", ray, lm.cov, ray))
        visible = truth.visible_cells(v.frame, cfg.z_max)
        cols = truth.cover.shape[1]
        covered = 0
        if visible.size and good.any():
            r, c = truth.cover.world_to_cell(p[good, 0], p[good, 1], check=False)
            r, c = np.asarray(r, np.int64), np.asarray(c, np.int64)
            near = {int((r_ + dr) * cols + (c_ + dc)) for r_, c_ in zip(r, c, strict=True)
                    for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
            covered = int(np.isin(visible, np.fromiter(near, np.int64)).sum())
        rows.append(dict(family=v.family, seed=v.seed, periodic=v.periodic, n=len(lm),
                         ph3=int((d3 > PHANTOM_M).sum()), ph2=int((d2 > PHANTOM_M).sum()),
                         wrong=int(wrong.sum()),
                         phs=int((d3 > np.maximum(PHANTOM_M, 3 * s_ray)).sum()),
                         ms=ms, visible=int(visible.size),
                         covered=covered))
    return rows


#: A match is wrong when no pixel within this many of its left pixel has a true disparity
#: within :data:`WRONG_PX` of the measured one (the neighbourhood forgives a keypoint on a
#: depth edge, where the nearest pixel may see the other side).
_EDGE_PX = 1
#: Disparity error that makes a match wrong, pixels: SIFT's keypoint disparities on these
#: renders are good to a few hundredths of a pixel (median), a wrong match is off by a
#: texture period.
WRONG_PX = 1.0


def _wrong_matches(truth: Truth, frame, lm) -> np.ndarray:
    """Per landmark: whether its disparity is off the true one (ray cast in the layout)."""
    if len(lm) == 0:
        return np.zeros(0, bool)
    fx, fy, cx, cy = frame.intrinsics
    T = np.asarray(frame.left_pose)
    pc = (lm.points - T[:3, 3]) @ T[:3, :3]  # camera frame
    z = pc[:, 2]
    u, v = fx * pc[:, 0] / z + cx, fy * pc[:, 1] / z + cy
    fb = fx * frame.baseline
    d = fb / z
    offs = np.arange(-_EDGE_PX, _EDGE_PX + 1)
    du, dv = (a.ravel() for a in np.meshgrid(offs, offs))
    uu = (np.rint(u)[:, None] + du[None]).ravel()
    vv = (np.rint(v)[:, None] + dv[None]).ravel()
    rays = np.stack([(uu - cx) / fx, (vv - cy) / fy, np.ones_like(uu)], 1) @ T[:3, :3].T
    zt = truth.ray_depth(T[:3, 3], rays).reshape(len(lm), -1)
    err = np.abs(d[:, None] - fb / zt)
    return ~np.any(err <= WRONG_PX, axis=1)


def summarize(rows: list[dict], key) -> list[dict]:
    """Pool per-view rows by ``key(row)``: rates over all landmarks of the group."""
    groups: dict = {}
    for r in rows:
        groups.setdefault(key(r), []).append(r)
    out = []
    for k, g in groups.items():
        n = sum(r["n"] for r in g)
        vis = sum(r["visible"] for r in g)
        out.append(dict(group=k, views=len(g), landmarks=n / len(g),
                        ph3=sum(r["ph3"] for r in g) / max(n, 1),
                        ph2=sum(r["ph2"] for r in g) / max(n, 1),
                        wrong=sum(r["wrong"] for r in g) / max(n, 1),
                        phs=sum(r["phs"] for r in g) / max(n, 1),
                        coverage=sum(r["covered"] for r in g) / max(vis, 1),
                        covered=sum(r["covered"] for r in g) / len(g),
                        ms=float(np.median([r["ms"] for r in g]))))
    return out


def survey_rate(family: str, seed: int) -> list[dict]:
    """SIFT-only map coverage against the stereo frame rate, on one survey (``rate`` part).

    Drives the fast preset's survey with the stereo pair read at every control step
    (``survey="route"``: the scene's route, or coverage waypoints planned on the ground
    truth for the families, so the path does not depend on the stereo), then maps the
    landmarks of every k-th frame alone into a fresh ``fusion.Mapper`` for k in
    :data:`RATE_EVERY` (k = 4 is the fast preset's ``stereo_every``). Per k: frames,
    landmarks per frame, the SIFT map's coverage (share of the free space it observed),
    its Brier score and the share of observed free cells it calls occupied (P > 0.5),
    and the stereo cost per second of driving (median ms per frame x frames per second).
    The matcher before 0.2.0 is replayed at k = 4 for comparison.
    """
    from .. import fusion
    from ..experiment.survey import PRESETS, make_survey_world, run_survey

    pre = dataclasses.replace(PRESETS["fast"], stereo_every=1, survey="route")
    world = make_survey_world(family, seed=0, layout_seed=None if family == "office" else seed,
                              preset=pre)
    try:
        res = run_survey(world, pre, keep_frames=True, progress=False)
    finally:
        world.close()
    frames = res.recording.frames
    out = []
    for name, cfg, every in ([("new", fusion.StereoConfig(), k) for k in RATE_EVERY]
                             + [("old", fusion.StereoConfig(**GATES["old"]), 4)]):
        mapper = fusion.Mapper(res.spec, stereo_config=cfg)
        times, n_lm = [], 0
        for frame in frames[::every]:
            t0 = time.perf_counter()
            lm = fusion.landmarks_from_frame(frame, cfg)
            times.append(time.perf_counter() - t0)
            n_lm += len(lm)
            mapper.add_landmarks(lm)
        obs = mapper.observed("sift")
        prob = mapper.maps()["bayes_sift"]
        m = fusion.map_metrics(prob, res.truth, obs)
        free = obs & ~res.truth
        ms = 1e3 * float(np.median(times))
        out.append(dict(scene=f"{family}:{seed}" if family != "office" else "office",
                        setting=name, every=every, frames=len(frames[::every]),
                        landmarks=n_lm / max(len(frames[::every]), 1),
                        coverage=float(m["coverage"]), brier=float(m["brier"]),
                        false_occ=float((prob[free] > 0.5).mean()) if free.any() else 0.0,
                        ms=ms, ms_per_s=ms / (every * pre.control_dt)))
    return out


def _scenes(seeds) -> list[tuple[str, int]]:
    return [("office", 0)] + [(f, s) for f in FAMILIES[1:] for s in seeds]


def _group(r: dict) -> str:
    return f"{r['family']}/{'periodic' if r['periodic'] else 'other'}"


def _print(title: str, table: dict[str, list[dict]]) -> None:
    print(f"\n## {title}")
    print(f"{'setting':<12} {'group':<18} {'views':>5} {'lm/fr':>6} {'ph3d%':>6} "
          f"{'wrong%':>6} {'ph>3s%':>6} {'ph2d%':>6} {'cover':>6} {'cells':>6} {'ms':>6}")
    for name, summary in table.items():
        for s in sorted(summary, key=lambda s: s["group"]):
            print(f"{name:<12} {s['group']:<18} {s['views']:>5} {s['landmarks']:6.1f} "
                  f"{100 * s['ph3']:6.2f} {100 * s['wrong']:6.2f} {100 * s['phs']:6.2f} "
                  f"{100 * s['ph2']:6.2f} {s['coverage']:6.3f} {s['covered']:6.1f} "
                  f"{s['ms']:6.1f}")


def run(part: str = "all", seeds=SEEDS, n_views: int = 8, seed: int = 0) -> dict:
    """Run the study's parts; return ``{part: {setting: summary rows}}`` (module docstring)."""
    import cv2

    from .. import fusion

    print(f"OpenCV threads: {cv2.getNumThreads()} (left at the default)")
    results: dict = {}
    scenes = _scenes(seeds)
    views = truths = None
    if part in ("gates", "patch", "features", "all"):
        views, truths = render_views(scenes, n_views, seed=seed)
    if part in ("gates", "all"):
        table = {}
        for name, kw in GATES.items():
            rows = evaluate(views, truths, fusion.StereoConfig(**kw), repeats=3)
            table[name] = (summarize(rows, _group) + summarize(rows, lambda r: r["family"])
                           + summarize(rows, lambda r: "periodic" if r["periodic"] else "other")
                           + summarize(rows, lambda r: "ALL"))
        results["gates"] = table
        _print("match gates (per family, periodic views vs other views)", table)
    if part in ("patch", "all"):
        table = {}
        for name, kw in PATCHES.items():
            rows = evaluate(views, truths, fusion.StereoConfig(**kw))
            table[name] = (summarize(rows, lambda r: "periodic" if r["periodic"] else "other")
                           + summarize(rows, lambda r: "ALL"))
        results["patch"] = table
        _print("dense epipolar patch check: half-size h, margin m (other gates default)", table)
    if part in ("features", "all"):
        table = {}
        for name, kw in FEATURES.items():
            rows = evaluate(views, truths, fusion.StereoConfig(**kw), repeats=3)
            table[name] = (summarize(rows, lambda r: r["family"])
                           + summarize(rows, lambda r: "ALL")
                           + summarize(rows, lambda r: "off-office" if r["family"] != "office"
                                       else "office"))
        results["features"] = table
        _print("SIFT keypoint cap and contrast threshold (default gates)", table)
    if part in ("fov", "all"):
        table = {}
        for fovy in FOVS:
            v, t = render_views(scenes, n_views, fovy=fovy, seed=seed)
            rows = evaluate(v, t, fusion.StereoConfig())
            table[f"fovy {fovy:g}"] = (summarize(rows, lambda r: r["family"])
                                       + summarize(rows, lambda r: "ALL"))
            del v, t
        results["fov"] = table
        _print("vertical field of view (default gates and features)", table)
    if part == "rate":
        rows = [r for family in FAMILIES for r in survey_rate(family, seeds[0])]
        results["rate"] = rows
        print("\n## stereo frame rate: every k-th frame of a survey (fast preset, route)")
        print(f"{'scene':<12} {'setting':<7} {'k':>2} {'frames':>6} {'lm/fr':>6} {'cover':>6} "
              f"{'brier':>6} {'falseocc':>8} {'ms/fr':>6} {'ms/s':>6}")
        for r in rows:
            print(f"{r['scene']:<12} {r['setting']:<7} {r['every']:>2} {r['frames']:>6} "
                  f"{r['landmarks']:6.1f} {r['coverage']:6.3f} {r['brier']:6.3f} "
                  f"{r['false_occ']:8.3f} {r['ms']:6.1f} {r['ms_per_s']:6.1f}")
    return results


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("gates", "patch", "features", "fov", "rate", "all"),
                    default="all", help="'all' is every part but 'rate' (surveys: slower)")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS),
                    help="layout seeds of the generated families")
    ap.add_argument("--views", type=int, default=8, help="views per scene")
    ap.add_argument("--seed", type=int, default=0, help="seed of the view sampler")
    a = ap.parse_args()
    run(a.part, a.seeds, a.views, a.seed)
