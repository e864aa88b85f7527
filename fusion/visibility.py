"""What a perfect sensor could have seen, and the map an ideal lidar would have made.

A map can only be judged on cells its sensors could have observed. These
functions ray-cast on a ground-truth occupancy grid from the poses actually
driven, with the geometry of the real sensor but none of its faults:

* :func:`sonar_visible`: every cone of every scan, fanned into rays no more
  than half a cell apart at the cone's far end, each stopped at its first
  occupied cell (or at R_max);
* :func:`camera_visible`: the stereo camera's horizontal field of view out to
  its depth limit, from each frame's camera pose;
* :func:`lidar_reference`: an ideal planar range sensor (e.g. 360 beams over
  a full turn) driven along the same trajectory and mapped the OctoMap way
  (:meth:`BayesGrid.insert_rays`): the upper anchor a reader can compare the
  sonar and stereo maps against.

The truth here only scores; nothing in this module steers a robot or feeds a
map that is scored.
"""

from __future__ import annotations

import math

import numpy as np

from .bayes import BayesGrid
from .raycast import P_HIT, P_MISS, cast_rays, visible_cells
from .types import GridSpec, SonarScan

__all__ = ["camera_visible", "lidar_reference", "sonar_visible"]


def _fan(half: float, far: float, res: float) -> np.ndarray:
    """Bearings across ``[-half, half]`` no more than half a cell apart at range ``far``."""
    n = max(2, math.ceil(2.0 * half * far / (0.5 * res)) + 1)
    return np.linspace(-half, half, n)


def _unique_poses(poses: np.ndarray, res: float) -> np.ndarray:
    # A robot turning in place or standing still repeats poses; casting from each
    # copy adds nothing to the union.
    key = np.round(poses / np.array([0.25 * res, 0.25 * res, 1e-3]))
    _, keep = np.unique(key, axis=0, return_index=True)
    return poses[np.sort(keep)]


def sonar_visible(truth, spec: GridSpec, scans) -> np.ndarray:
    """Return the cells a perfect sonar (same aperture, R_max) could have seen from the scans.

    Parameters
    ----------
    truth : (H, W) bool
        Ground-truth occupancy on ``spec``.
    spec : GridSpec
    scans : iterable of SonarScan
        Only their transducer poses, aperture and R_max are used, not the
        ranges read.

    Returns
    -------
    (H, W) bool
    """
    truth = np.asarray(truth, dtype=bool)
    poses = []
    geometry = None
    for scan in scans:
        if not isinstance(scan, SonarScan):
            raise ValueError(f"expected SonarScans, got {type(scan).__name__}")
        g = (scan.aperture, scan.max_range)
        if geometry is None:
            geometry = g
        elif not np.allclose(g, geometry):
            raise ValueError(f"scans of different sonars: {geometry} and {g}")
        poses.append(scan.poses)
    out = np.zeros(spec.shape, bool)
    if geometry is None:
        return out
    aperture, rmax = geometry
    p = _unique_poses(np.concatenate(poses), spec.resolution)
    fan = _fan(0.5 * aperture, rmax, spec.resolution)
    ang = (p[:, 2:3] + fan[None, :]).reshape(-1)
    org = np.repeat(p[:, :2], fan.size, axis=0)
    # Bounded memory: a long survey has hundreds of thousands of rays.
    step = 200_000
    for i in range(0, ang.size, step):
        out |= visible_cells(truth, spec, org[i:i + step], ang[i:i + step], rmax)
    return out


def camera_visible(truth, spec: GridSpec, poses, half_fov: float, max_depth: float
                   ) -> np.ndarray:
    """Return the cells a perfect camera could see: its horizontal field of view, depth ≤ max_depth.

    Parameters
    ----------
    truth : (H, W) bool
    spec : GridSpec
    poses : (N, 3) array_like
        Camera centre and optical-axis heading ``(x, y, yaw)`` in the plane
        at each frame.
    half_fov : float
        Half the horizontal field of view, radians, in (0, π/2).
    max_depth : float
        Depth limit along the optical axis (metres, > 0): a ray at bearing α
        runs ``max_depth / cos α``.
    """
    truth = np.asarray(truth, dtype=bool)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if not 0.0 < half_fov < 0.5 * math.pi:
        raise ValueError(f"half_fov must be in (0, pi/2) radians, got {half_fov!r}")
    if not (math.isfinite(max_depth) and max_depth > 0):
        raise ValueError(f"max_depth must be finite and > 0, got {max_depth!r}")
    out = np.zeros(spec.shape, bool)
    if p.shape[0] == 0:
        return out
    p = _unique_poses(p, spec.resolution)
    fan = _fan(half_fov, max_depth / math.cos(half_fov), spec.resolution)
    ang = (p[:, 2:3] + fan[None, :]).reshape(-1)
    org = np.repeat(p[:, :2], fan.size, axis=0)
    rng = np.tile(max_depth / np.cos(fan), p.shape[0])
    step = 200_000
    for i in range(0, ang.size, step):
        out |= visible_cells(truth, spec, org[i:i + step], ang[i:i + step], rng[i:i + step])
    return out


def lidar_reference(truth, spec: GridSpec, poses, *, beams: int = 360, max_range: float = 5.0,
                    p_hit: float = P_HIT, p_miss: float = P_MISS
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Return the map an ideal planar lidar makes on the same trajectory, and the cells it saw.

    At each pose ``beams`` rays evenly spaced over a full turn are cast on
    the truth; each scan is inserted into a :class:`BayesGrid` with
    :meth:`~BayesGrid.insert_rays` (a hit cell occupied, the cells before it
    free; a ray that hits nothing frees out to ``max_range``).

    Parameters
    ----------
    truth : (H, W) bool
    spec : GridSpec
    poses : (N, 2) or (N, 3) array_like
        The sensor's positions (any heading column is ignored: the scan is a
        full turn).
    beams : int, default 360
    max_range : float, default 5.0
    p_hit, p_miss : float
        The insertion's hit and miss probabilities.

    Returns
    -------
    prob : (H, W) float32
        P(occupied), ½ where nothing was seen.
    seen : (H, W) bool
        The cells the scans updated.
    """
    truth = np.asarray(truth, dtype=bool)
    if isinstance(beams, bool) or not isinstance(beams, int | np.integer) or beams < 1:
        raise ValueError(f"beams must be a whole number >= 1, got {beams!r}")
    if not (math.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be finite and > 0, got {max_range!r}")
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"poses must be (N, 2) or (N, 3), got shape {p.shape}")
    grid = BayesGrid(spec)
    if p.shape[0]:
        p3 = np.column_stack([p[:, :2], np.zeros(p.shape[0])])
        p3 = _unique_poses(p3, spec.resolution)
        ang = np.arange(beams) * (2.0 * math.pi / beams)
        for x, y, _ in p3:
            hits = cast_rays(truth, spec, (x, y), ang, max_range)
            u = np.column_stack([np.cos(ang), np.sin(ang)])
            # The cast stops where a ray enters its hit cell: nudge the end into
            # that cell so the insertion marks it. A ray that hit nothing ends a
            # cell past max_range, where the insertion truncates it and only frees.
            end = np.where(hits.hit[:, None], hits.endpoint + 1e-6 * u,
                           np.array([x, y]) + (max_range + spec.resolution) * u)
            grid.insert_rays(np.array([x, y]), end, max_range=max_range + 0.5 * spec.resolution,
                             p_hit=p_hit, p_miss=p_miss)
    return np.asarray(grid.prob(), dtype=np.float32), np.asarray(grid.observed, dtype=bool)
