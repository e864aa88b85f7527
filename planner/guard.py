"""A last line of defence under the planner: veto a velocity command that would hit something.

In the spirit of nav2's collision monitor: the chassis footprint (a box in the
robot's base frame) is swept along a command ``(v, ω)`` for ``horizon``
seconds; a command whose swept footprint would end nearer an obstacle point
than ``margin``, and nearer than the robot stands now, is replaced by the
first safe one of: turning in place the way commanded, creeping straight
ahead, backing off, turning the other way; ``(0, 0)`` when none is. Backing
off comes before the opposite turn: the driver above still wants the first
turn, so answering it with the opposite one rocks the robot between two
headings for ever in a dead end too tight to turn in, where backing off
makes the room the turn needs.

Obstacle points come from the caller: the latest sonar echoes, each taken as
the whole arc of its cone (:func:`echo_arc_points`): like nav2's collision
monitor, the guard reads the raw sensor, not the map. An obstacle the ring
sees cannot get inside its blind zone by the robot's own motion, because the
sweep vetoes the approach while the echo is still beyond the minimum range;
what only the map knows is the planner's business (its inflation). The
ring has gaps, though, and a turn can carry a seen obstacle into one, so past
echoes are remembered near the chassis until a newer reading sees past them
(``GuardConfig.memory``). With
``GuardConfig.map_zone`` the cells a map calls occupied within that distance
of the chassis count too (:func:`occupied_points_near`, half a cell nearer
than their centres), and without a scan the map within 1 m stands in for it.
What the ring cannot see at all, an obstacle lower than the transducers, comes
as a second map (``low_grid``, e.g. ``fusion.Mapper.low_layer``: the stereo
landmarks under the ring), read within :data:`LOW_ZONE` of the chassis, as
nav2's collision monitor takes a point cloud cut to a height band beside its
laser scan. Pure numpy: it works on a real robot's scans.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..fusion.types import GridSpec, SonarScan

__all__ = [
    "GuardConfig",
    "SafetyGuard",
    "echo_arc_points",
    "footprint_distances",
    "footprint_reach",
    "occupied_points_near",
    "seen_past",
]

#: Distance from the chassis (m) within which ``low_grid`` cells count: the
#: same 1 m as a map standing in for a missing scan.
LOW_ZONE = 1.0
#: Points sampled across each sonar cone's arc by :func:`echo_arc_points`.
ARC_SAMPLES = 5
#: How much farther than a remembered echo point a cone's echo must be to clear
#: it (m): a cell of the 5 cm maps, several times the fast preset's range noise
#: at the guard's distances.
CLEAR_TOLERANCE = 0.05
#: Remembered echo points closer than this (m) are merged.
MEMORY_SPACING = 0.01


@dataclass(frozen=True)
class GuardConfig:
    """Settings of the :class:`SafetyGuard`.

    Parameters
    ----------
    margin : float, default 0.03
        Clearance (m, ≥ 0) the swept chassis must keep from every obstacle point.
    horizon : float, default 0.3
        Seconds (> 0) of a command the footprint is swept along.
    step : float, default 0.05
        Integration step of the sweep, seconds (> 0).
    creep_fraction : float, default 0.25
        Speed of the creep and back-off alternatives, as a fraction of ``v_max``.
    min_turn_fraction : float, default 0.5
        Slowest turn-in-place alternative, as a fraction of ``w_max``.
    memory : float or None, default 0.5
        Remember echoes (their arc points) for as long as they lie within
        this distance (m) of the chassis and no newer reading contradicts
        them; None: the latest scan alone. The ring has gaps (15° between
        the 50° and 90° transducers on each side, front and back), and a
        stop or a turn can carry an obstacle the ring saw into one: a table
        leg seen at 0.12 m went unseen as the robot turned in place, and the
        chassis' corner swung into it. A remembered point is dropped when a
        cone holding it reads an echo farther than it (by ``CLEAR_TOLERANCE``):
        that cone sees past it; a cone with no echo clears nothing (a
        dropout or a specular miss says nothing). 0.5 m is more than one
        horizon's sweep at top speed (0.75 m/s × 0.3 s) plus the margin, so
        a point is kept for as long as the robot could reach it.
    map_zone : float or None, default None
        Also keep the chassis off the map's occupied cells at most this far
        (m) from it; None: the echoes alone. Map cells next to the chassis are
        mostly the blur of wide cones (a doorway's jambs smeared across it),
        which vetoes every way through. ``python -m
        sonarsift.benchmarks.study_guard`` compares the echoes alone with the
        map in the sonar's blind zone on exploring surveys of the scene
        families (coverage, collisions, vetoes); on its default sweep the map
        zone vetoed about three times as often and explored fewer surveys
        fully, which is why it is off.
    """

    margin: float = 0.03
    horizon: float = 0.3
    step: float = 0.05
    creep_fraction: float = 0.25
    min_turn_fraction: float = 0.5
    memory: float | None = 0.5
    map_zone: float | None = None

    def __post_init__(self) -> None:
        for name, strict in (("memory", True), ("map_zone", False)):
            v = getattr(self, name)
            if v is not None and not (
                    isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                    and (v > 0 if strict else v >= 0)):
                raise ValueError(f"GuardConfig.{name} must be None or {'>' if strict else '>='} 0, "
                                 f"got {v!r}")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"GuardConfig.margin must be >= 0, got {self.margin!r}")
        for name in ("horizon", "step"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"GuardConfig.{name} must be > 0, got {v!r}")
        for name in ("creep_fraction", "min_turn_fraction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v <= 1):
                raise ValueError(f"GuardConfig.{name} must be in (0, 1], got {v!r}")


def footprint_distances(points: np.ndarray, pose, box) -> np.ndarray:
    """Distance (m) from each world point to the footprint box at ``pose`` (0 inside).

    ``box`` is ``(x_min, x_max, y_min, y_max)`` in the base frame (x forward).
    """
    x0, x1, y0, y1 = box
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = points[:, 0] - pose[0], points[:, 1] - pose[1]
    xr, yr = c * dx + s * dy, -s * dx + c * dy
    ox = np.maximum(np.maximum(x0 - xr, xr - x1), 0.0)
    oy = np.maximum(np.maximum(y0 - yr, yr - y1), 0.0)
    return np.hypot(ox, oy)


def footprint_reach(box) -> float:
    """Distance (m) from the base frame's origin to the farthest corner of the footprint ``box``.

    The radius of the circle a turn in place sweeps.
    """
    x0, x1, y0, y1 = (float(v) for v in box)
    return math.hypot(max(abs(x0), abs(x1)), max(abs(y0), abs(y1)))


def echo_arc_points(scan: SonarScan | None) -> np.ndarray | None:
    """World (x, y) of a scan's echoes, :data:`ARC_SAMPLES` points across each cone's arc.

    An echo lies somewhere on its cone's arc at the measured range, so the
    whole arc counts. Echoes nearer than the ring's minimum range count too:
    the map must not trust their range, but for a guard they say that
    something is at the chassis, which is when a turn in place would swing a
    corner into it. None when the scan has no echo.
    """
    if scan is None:
        return None
    r = np.asarray(scan.ranges, dtype=np.float64)
    ok = ~np.asarray(scan.no_echo, bool) & np.isfinite(r) & (r >= 0.0)
    if not ok.any():
        return None
    poses = np.asarray(scan.poses, dtype=np.float64)[ok]
    spread = np.linspace(-0.5, 0.5, ARC_SAMPLES) * float(scan.aperture)
    ang = poses[:, 2:3] + spread[None, :]
    x = poses[:, 0:1] + r[ok, None] * np.cos(ang)
    y = poses[:, 1:2] + r[ok, None] * np.sin(ang)
    return np.stack([x.ravel(), y.ravel()], axis=1)


def seen_past(points: np.ndarray, scan: SonarScan) -> np.ndarray:
    """Which points some cone of ``scan`` sees past: inside its aperture, nearer than its echo.

    Nearer by more than :data:`CLEAR_TOLERANCE`; cones with no echo see past nothing.
    """
    out = np.zeros(len(points), bool)
    r = np.asarray(scan.ranges, dtype=np.float64)
    ok = ~np.asarray(scan.no_echo, bool) & np.isfinite(r)
    if not ok.any() or not len(points):
        return out
    poses = np.asarray(scan.poses, dtype=np.float64)[ok]
    dx = points[None, :, 0] - poses[:, 0:1]
    dy = points[None, :, 1] - poses[:, 1:2]
    off = np.angle(np.exp(1j * (np.arctan2(dy, dx) - poses[:, 2:3])))
    inside = np.abs(off) <= 0.5 * float(scan.aperture) + 1e-9  # its own arc's ends included
    nearer = np.hypot(dx, dy) < r[ok, None] - CLEAR_TOLERANCE
    return (inside & nearer).any(axis=0)


def occupied_points_near(grid: np.ndarray, spec: GridSpec, pose, *, radius: float,
                         threshold: float, box=None,
                         within: float | None = None) -> np.ndarray | None:
    """World centres of the cells ``grid ≥ threshold`` within a ``radius`` square of ``pose``.

    With ``box``, cells the footprint at ``pose`` already covers (centre within
    half a cell of it) are left out: the robot stands there, so they are map
    blur, not obstacles. With ``box`` and ``within``, only cells at most
    ``within`` metres from the footprint are kept.
    """
    (r0, r1), (c0, c1) = spec.world_to_cell(
        np.array([pose[0] - radius, pose[0] + radius]),
        np.array([pose[1] - radius, pose[1] + radius]), check=False)
    rows, cols = grid.shape
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1) + 1, rows), min(int(c1) + 1, cols)
    if r0 >= r1 or c0 >= c1:
        return None
    rr, cc = np.nonzero(grid[r0:r1, c0:c1] >= threshold)
    if rr.size == 0:
        return None
    xs, ys = spec.cell_to_world(rr + r0, cc + c0)
    pts = np.stack([xs, ys], axis=1)
    if box is not None:
        d = footprint_distances(pts, pose, box)
        keep = d > 0.5 * spec.resolution
        if within is not None:
            keep &= d <= within
        pts = pts[keep]
    return pts if len(pts) else None


class SafetyGuard:
    """Veto commands whose swept footprint would come within ``margin`` of an obstacle.

    Parameters
    ----------
    box : (x_min, x_max, y_min, y_max)
        The chassis footprint in the base frame, metres.
    config : GuardConfig, optional
    """

    def __init__(self, box, config: GuardConfig | None = None) -> None:
        b = tuple(float(v) for v in box)
        if len(b) != 4 or not all(math.isfinite(v) for v in b) or b[0] >= b[1] or b[2] >= b[3]:
            raise ValueError(f"box must be finite (x_min < x_max, y_min < y_max), got {box!r}")
        self.box = b
        self.config = config if config is not None else GuardConfig()
        self._last: int | None = None
        self._memory = np.empty((0, 2))

    def sweep(self, clearance, pose, v: float, omega: float) -> float:
        """Smallest ``clearance(pose)`` over the poses of ``(v, ω)`` held for the horizon."""
        x, y, th = (float(q) for q in pose)
        n = max(2, math.ceil(self.config.horizon / self.config.step))
        dt = self.config.horizon / n
        worst = math.inf
        for _ in range(n):
            x += v * math.cos(th) * dt
            y += v * math.sin(th) * dt
            th += omega * dt
            worst = min(worst, clearance((x, y, th)))
        return worst

    def check(self, pose, v: float, omega: float, *, speed_limits: tuple[float, float],
              scan: SonarScan | None, grid: np.ndarray | None = None,
              spec: GridSpec | None = None,
              threshold: float = 0.65,
              low_grid: np.ndarray | None = None) -> tuple[float, float] | None:
        """:meth:`filter` on the scan's echo arcs (and, with ``map_zone``, the map's cells).

        ``grid`` (high = occupied), ``spec`` and ``threshold`` give the map.
        It is read within ``config.map_zone`` of the chassis, and, when there
        is no scan (a caller without a range sensor), within 1 m: then the map
        is the only evidence there is. ``low_grid`` (same geometry) holds the
        obstacles under the ring, which no echo shows; its cells at or above
        ``threshold`` within :data:`LOW_ZONE` of the chassis always count.
        """
        echoes = echo_arc_points(scan)
        if self.config.memory is not None:
            echoes = self._remember(pose, scan, echoes)
        points = [(echoes, 0.0)]
        if low_grid is not None and spec is not None:
            low = occupied_points_near(low_grid, spec, pose, radius=LOW_ZONE + 0.5,
                                       threshold=threshold, box=self.box, within=LOW_ZONE)
            points.append((low, 0.5 * spec.resolution))
        zone = self.config.map_zone
        if zone is None and scan is None:
            zone = 1.0
        if zone is not None and grid is not None and spec is not None:
            cells = occupied_points_near(grid, spec, pose, radius=zone + 0.5,
                                         threshold=threshold, box=self.box, within=zone)
            points.append((cells, 0.5 * spec.resolution))
        return self.filter(pose, v, omega, speed_limits=speed_limits, points=points)

    def filter(self, pose, v: float, omega: float, *, speed_limits: tuple[float, float],
               points: list[tuple[np.ndarray, float]]) -> tuple[float, float] | None:
        """Return the command to drive instead of ``(v, ω)``, or None when it is safe.

        Parameters
        ----------
        pose : (x, y, θ)
        v, omega : float
            The commanded linear (m/s) and angular (rad/s) velocity.
        speed_limits : (v_max, w_max)
        points : list of (points (N, 2), offset)
            Obstacle point sets; each point's surface may lie ``offset`` metres
            nearer than the point (half a cell for map cells, 0 for echoes).
        """
        sets = [(p, float(off)) for p, off in points if p is not None and len(p)]
        if not sets:
            return None

        def clearance(q) -> float:
            return min(float(footprint_distances(p, q, self.box).min()) - off
                       for p, off in sets)

        now = clearance(pose)
        margin = self.config.margin

        def unsafe(cmd) -> bool:
            after = self.sweep(clearance, pose, *cmd)
            return after < margin and after < now - 1e-6

        if not unsafe((v, omega)):
            self._last = None
            return None
        v_max, w_max = speed_limits
        turn = math.copysign(max(abs(omega), self.config.min_turn_fraction * w_max),
                             omega if omega != 0 else 1.0)
        creep = self.config.creep_fraction * v_max
        options = [(0.0, turn), (creep, 0.0), (-creep, 0.0), (0.0, -turn)]
        # A run of vetoes keeps the way it went while that stays safe: else
        # creeping in and backing off alternate for ever beside an obstacle
        # that refuses the turn, each undoing the other.
        order = [0, 1, 2, 3] if self._last is None else [0, self._last] + [
            k for k in (1, 2, 3) if k != self._last]
        for k in order:
            if not unsafe(options[k]):
                self._last = k if k in (1, 2) else None
                return options[k]
        self._last = None
        return 0.0, 0.0

    def _remember(self, pose, scan: SonarScan | None, echoes: np.ndarray | None) -> np.ndarray:
        """Update the remembered echo points with this scan; return them (the scan's included)."""
        mem = self._memory
        if scan is not None and len(mem):
            mem = mem[~seen_past(mem, scan)]
        if echoes is not None:
            mem = np.concatenate([mem, echoes])
        if len(mem):
            mem = mem[footprint_distances(mem, pose, self.box) <= self.config.memory]
            # One point per centimetre: a robot standing still re-reads the same echoes.
            _, first = np.unique(np.round(mem / MEMORY_SPACING).astype(np.int64), axis=0,
                                 return_index=True)
            mem = mem[np.sort(first)]
        self._memory = mem
        return mem

    @property
    def memory(self) -> np.ndarray:
        """The remembered echo points, world (x, y), ``(N, 2)`` (a copy)."""
        return self._memory.copy()

    def reset(self) -> None:
        """Forget the remembered echoes and the way the last run of vetoes went (a new episode)."""
        self._last = None
        self._memory = np.empty((0, 2))
