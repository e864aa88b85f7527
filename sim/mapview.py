"""Pictures of a map: the env's egocentric crop and its top-down ``render()`` frame.

Pure functions of explicit arguments (a map array, its :class:`fusion.GridSpec`,
a pose, a goal, a path ...): nothing here knows about an env or a World, so a
saved map or a replay draws the same way the live env does.

Coordinates: a grid's cell ``(r, c)`` has its centre at
``origin + ((c + ½)·res, (r + ½)·res)`` (row 0 = smallest y); an image's
rows run down, so the map is flipped to be drawn with north up. OpenCV puts
pixel centres on integer coordinates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from scipy import ndimage

from ..fusion import GridSpec, Landmarks, SonarScan

__all__ = [
    "RENDER_PX_PER_M",
    "RENDER_SEPARATOR_PX",
    "UNKNOWN",
    "compose_frame",
    "crop_window",
    "draw_map",
    "egocentric_crop",
]

#: Value of crop cells that fall off the map: "unknown" for both methods
#: (P = ½, BetP of the vacuous mass = ½).
UNKNOWN = 0.5
#: Pixels per metre of the top-down map in ``render()``.
RENDER_PX_PER_M = 40.0
#: Width of the white strip between the map and the camera view in ``render()``
#: (one pixel more where that makes the frame's width even).
RENDER_SEPARATOR_PX = 4


def _crop_affine(spec: GridSpec, pose, size: int, resolution: float) -> np.ndarray:
    """2×3 map from crop pixel ``(j, i, 1)`` to grid pixel (col, row), cv2's pixel centres."""
    half = (size - 1) / 2.0
    ox, oy = spec.origin
    gres = spec.resolution
    c, s = math.cos(pose[2]), math.sin(pose[2])
    k = resolution / gres
    # cv2 puts pixel centres on integers, the grid puts cell centres at
    # origin + (idx + ½)·res: hence the −½.
    return np.array([
        [c * k, -s * k, (pose[0] - ox) / gres - 0.5 - half * k * (c - s)],
        [s * k, c * k, (pose[1] - oy) / gres - 0.5 - half * k * (s + c)],
    ])


def _check_crop(spec: GridSpec, pose, size, resolution) -> tuple[np.ndarray, int, float]:
    if not isinstance(spec, GridSpec):
        raise ValueError(f"spec must be a fusion.GridSpec, got {type(spec).__name__}")
    p = np.asarray(pose, dtype=np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"pose must be 3 finite numbers (x, y, theta), got {pose!r}")
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 2:
        raise ValueError(f"size must be an integer >= 2, got {size!r}")
    res = float(resolution)
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"resolution must be finite and > 0, got {resolution!r}")
    return p, int(size), res


def crop_window(spec: GridSpec, pose, size: int, resolution: float) -> tuple[slice, slice] | None:
    """Grid rows and columns an egocentric crop reads (see :func:`egocentric_crop`).

    The bounding box of the rotated crop's corners, with one cell of margin
    for the bilinear neighbours, clipped to the grid: fusing only this window
    of a map gives the same crop as the whole map.

    Returns
    -------
    (rows, cols) slices, or None
        None when the whole crop lies off the map.
    """
    pose, size, resolution = _check_crop(spec, pose, size, resolution)
    m = _crop_affine(spec, pose, size, resolution)
    n = size - 1
    corners = m @ np.array([[0, n, 0, n], [0, 0, n, n], [1, 1, 1, 1]])
    h, w = spec.shape
    c0 = min(w, max(0, math.floor(corners[0].min()) - 1))
    c1 = min(w, max(0, math.ceil(corners[0].max()) + 2))
    r0 = min(h, max(0, math.floor(corners[1].min()) - 1))
    r1 = min(h, max(0, math.ceil(corners[1].max()) + 2))
    if c1 <= c0 or r1 <= r0:
        return None
    return slice(r0, r1), slice(c0, c1)


def egocentric_crop(grid: np.ndarray, spec: GridSpec, pose, size: int, resolution: float, *,
                    window: tuple[slice, slice] | None = None,
                    fill: float = UNKNOWN) -> np.ndarray:
    """Heading-aligned square crop of a map around ``pose``, bilinear, ``fill`` off the map.

    ``out[i, j]`` is the map at the robot-frame point ``((j − h)·resolution,
    (i − h)·resolution)``, ``h = (size − 1)/2``: columns run forward, rows to
    the robot's left.

    Parameters
    ----------
    grid : (H, W) array_like of float
        The map over ``spec``'s whole grid or, with ``window``, over
        ``spec``'s cells ``[rows, cols]`` only (the window
        :func:`crop_window` returns).
    spec : fusion.GridSpec
    pose : (x, y, theta)
        World frame, metres and radians.
    size : int
        Side of the crop, cells (≥ 2).
    resolution : float
        Cell size of the crop, metres (> 0); it need not be ``spec``'s.
    window : (rows, cols) slices, optional
    fill : float, default ½
        Value where the crop leaves the map.

    Returns
    -------
    (size, size) float32
        Clipped to [0, 1].

    Raises
    ------
    ValueError
        A bad pose, size or resolution, or ``grid``'s shape does not match
        the grid (or the window).
    """
    pose, size, resolution = _check_crop(spec, pose, size, resolution)
    arr = np.ascontiguousarray(grid, dtype=np.float32)
    m = _crop_affine(spec, pose, size, resolution)
    if window is None:
        want = spec.shape
    else:
        rows, cols = window
        r0, r1, _ = rows.indices(spec.shape[0])
        c0, c1, _ = cols.indices(spec.shape[1])
        want = (max(0, r1 - r0), max(0, c1 - c0))
        m[0, 2] -= c0
        m[1, 2] -= r0
    if arr.shape != want:
        raise ValueError(f"grid has shape {arr.shape}, expected {want} "
                         f"({'the window' if window is not None else 'the spec'})")
    if arr.size == 0:
        return np.full((size, size), fill, np.float32)
    out = cv2.warpAffine(arr, m, (size, size),
                         flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=float(fill))
    return np.clip(out, 0.0, 1.0, out=out)


def draw_map(grid: np.ndarray, spec: GridSpec, *, truth: np.ndarray | None = None,
             scan: SonarScan | None = None, landmarks: Sequence[Landmarks] = (),
             path: np.ndarray | None = None, goal=None, goal_tolerance: float = 0.0,
             pose=None, robot_radius: float = 0.0,
             px_per_m: float = RENDER_PX_PER_M) -> np.ndarray:
    """Top-down picture of a map with what the robot sensed, its path, goal and itself.

    Parameters
    ----------
    grid : (H, W) array_like of float
        P(occupied) (or BetP) in [0, 1] on ``spec``'s grid: dark = occupied.
    spec : fusion.GridSpec
    truth : (H, W) bool, optional
        Ground truth, drawn as a blue outline.
    scan : fusion.SonarScan, optional
        Its cones (green: no echo, red: echo) and echo arcs.
    landmarks : sequence of fusion.Landmarks
        Drawn as orange dots.
    path : (N, 2) array_like, optional
        A planned path (magenta), world metres.
    goal : (x, y), optional
        A cyan cross with a circle of ``goal_tolerance`` metres.
    pose : (x, y, theta), optional
        The robot, a yellow disc of ``robot_radius`` metres with a black nose.
    px_per_m : float
        Scale, pixels per metre.

    Returns
    -------
    (h, w, 3) uint8 RGB
        ``h = round(H · px_per_m · res)``, ``w = round(W · px_per_m · res)``
        (at least 1); image row 0 is the grid's top (largest y).
    """
    if not isinstance(spec, GridSpec):
        raise ValueError(f"spec must be a fusion.GridSpec, got {type(spec).__name__}")
    grid = np.asarray(grid)
    if grid.dtype.kind != "f":
        grid = grid.astype(np.float32)
    if grid.shape != spec.shape:
        raise ValueError(f"grid has shape {grid.shape} but its spec has shape {spec.shape}")
    ppm = float(px_per_m)
    if not (math.isfinite(ppm) and ppm > 0):
        raise ValueError(f"px_per_m must be finite and > 0, got {px_per_m!r}")
    scale = ppm * spec.resolution  # pixels per cell
    h_img = max(1, round(spec.shape[0] * scale))
    w_img = max(1, round(spec.shape[1] * scale))
    # Image rows run down, grid rows run up (row 0 = smallest y): flip.
    gray = np.flipud((1.0 - grid) * 255.0).astype(np.uint8)
    img = cv2.resize(gray, (w_img, h_img), interpolation=cv2.INTER_NEAREST)
    img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if truth is not None:
        truth = np.asarray(truth, dtype=bool)
        if truth.shape != spec.shape:
            raise ValueError(f"truth has shape {truth.shape} but its spec has shape {spec.shape}")
        edges = truth & ~ndimage.binary_erosion(truth)
        edges = cv2.resize(np.flipud(edges).astype(np.uint8), (w_img, h_img),
                           interpolation=cv2.INTER_NEAREST).astype(bool)
        img[edges] = (img[edges] * 0.4 + np.array([40, 90, 230]) * 0.6).astype(np.uint8)
    ox, oy = spec.origin

    def px(x, y):
        u = (np.asarray(x) - ox) * ppm
        v = h_img - 1 - (np.asarray(y) - oy) * ppm  # image rows run down
        return np.stack([u, v], axis=-1)

    shift = 4  # sub-pixel precision for cv2 drawing
    f = float(1 << shift)

    def pts(a):
        return np.round(np.asarray(a) * f).astype(np.int32)

    if scan is not None:
        overlay = img.copy()
        half = scan.aperture / 2.0
        beams = list(zip(scan.poses, scan.ranges, scan.no_echo, strict=True))
        for (x, y, th), r, miss in beams:
            a = np.linspace(th - half, th + half, 7)
            cone = np.vstack([[x, y], np.c_[x + r * np.cos(a), y + r * np.sin(a)]])
            colour = (60, 200, 60) if miss else (230, 60, 60)
            cv2.fillPoly(overlay, [pts(px(cone[:, 0], cone[:, 1]))], colour, cv2.LINE_AA, shift)
        img = cv2.addWeighted(overlay, 0.25, img, 0.75, 0.0)
        for (x, y, th), r, miss in beams:
            if not miss:
                a = np.linspace(th - half, th + half, 7)
                arc = px(x + r * np.cos(a), y + r * np.sin(a))
                cv2.polylines(img, [pts(arc)], False, (220, 30, 30), 2, cv2.LINE_AA, shift)
    for lm in landmarks:
        for u, v in px(lm.points[:, 0], lm.points[:, 1]):
            cv2.circle(img, (int(u), int(v)), 2, (255, 150, 0), -1)
    if path is not None and len(path) > 1:
        p = np.asarray(path, dtype=np.float64)
        cv2.polylines(img, [pts(px(p[:, 0], p[:, 1]))], False, (220, 0, 220), 2,
                      cv2.LINE_AA, shift)
    if goal is not None:
        g = px(float(goal[0]), float(goal[1]))
        tol = float(goal_tolerance) * ppm
        cv2.circle(img, tuple(pts(g)), round(tol * f), (0, 200, 220), 2, cv2.LINE_AA, shift)
        cv2.drawMarker(img, tuple(int(t) for t in g), (0, 200, 220), cv2.MARKER_CROSS, 12, 2)
    if pose is not None:
        x, y, th = (float(v) for v in pose)
        centre = px(x, y)
        radius = float(robot_radius) * ppm
        cv2.circle(img, tuple(pts(centre)), round(radius * f), (240, 200, 0), -1, cv2.LINE_AA,
                   shift)
        nose = px(x + robot_radius * math.cos(th), y + robot_radius * math.sin(th))
        cv2.line(img, tuple(pts(centre)), tuple(pts(nose)), (0, 0, 0), 2, cv2.LINE_AA, shift)
    return img


def compose_frame(map_image: np.ndarray, camera_image: np.ndarray, *,
                  separator: int = RENDER_SEPARATOR_PX) -> np.ndarray:
    """Put the camera view beside the map, scaled to the map's height, in an even-sized frame.

    Video encoders (H.264 in 4:2:0, what ``RecordVideo`` writes and most
    players expect) need even widths and heights: the white separator grows
    by one pixel where the width would be odd, and a white row is added below
    an odd-height map. The map keeps its pixels (top left), so drawing
    coordinates on it stay valid.

    Parameters
    ----------
    map_image : (H, W, 3) uint8
    camera_image : (h, w, 3) or (h, w) uint8
    separator : int, default :data:`RENDER_SEPARATOR_PX`
        Width of the white strip, pixels (≥ 0), before the evening pixel.

    Returns
    -------
    (H', W', 3) uint8
        ``H' = H + H % 2`` and ``W' = W + separator' + round(w·H/h)``, both
        even, where ``separator'`` is ``separator`` or one more.
    """
    if isinstance(separator, bool) or not isinstance(separator, int | np.integer) or separator < 0:
        raise ValueError(f"separator must be an integer >= 0, got {separator!r}")
    map_image = np.asarray(map_image, dtype=np.uint8)
    camera = np.asarray(camera_image, dtype=np.uint8)
    if map_image.ndim != 3 or map_image.shape[2] != 3:
        raise ValueError(f"map_image must be (H, W, 3), got shape {map_image.shape}")
    if camera.ndim == 2:
        camera = cv2.cvtColor(camera, cv2.COLOR_GRAY2RGB)
    if camera.ndim != 3 or camera.shape[2] != 3 or camera.shape[0] == 0:
        raise ValueError(f"camera_image must be (h, w, 3) or (h, w), got shape {camera.shape}")
    h, w = map_image.shape[:2]
    cam_w = max(1, round(camera.shape[1] * h / camera.shape[0]))
    cam = cv2.resize(camera, (cam_w, h), interpolation=cv2.INTER_AREA)
    sep = int(separator) + (w + int(separator) + cam_w) % 2
    frame = np.full((h + h % 2, w + sep + cam_w, 3), 255, np.uint8)
    frame[:h, :w] = map_image
    frame[:h, w + sep:] = cam
    return frame
