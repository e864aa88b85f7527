"""Path following for a differential-drive (unicycle) robot, pure numpy.

:class:`PathFollower` is pure pursuit, forwards along a planned path;
:class:`Retrace` drives back over poses the robot has been through, in
reverse gear.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FollowerConfig", "PathFollower", "Retrace"]


@dataclass(frozen=True)
class FollowerConfig:
    """Settings of :class:`PathFollower`.

    Parameters
    ----------
    lookahead : float, default 0.5
        Pure-pursuit look-ahead distance along the path, metres (> 0).
    max_v : float, default 0.5
        Linear speed limit, m/s (> 0).
    max_omega : float, default 1.5
        Turn-rate limit, rad/s (> 0).
    goal_tolerance : float, default 0.15
        The goal is reached within this distance, metres (> 0).
    slow_radius : float, default 0.6
        Within this distance of the goal the speed falls linearly (≥ 0).
    min_v : float, default 0.05
        Floor on the speed while moving forward, so the goal is always reached.
    turn_in_place : float, default 1.0
        Heading error (rad) above which the robot turns on the spot (v = 0).
    k_turn : float, default 2.0
        Gain of the turn-in-place rate, 1/s.
    corner_tolerance : float or None, default None
        Largest distance (m, > 0) the straight line from the robot to the
        look-ahead point may pass from the path's vertices in between; the
        look-ahead point is drawn in along the path until it does. Pure
        pursuit steers for a point ``lookahead`` ahead, so at a corner it
        cuts the inside by up to about ``lookahead · sin(turn / 2)``, which a
        path planned with a few centimetres to spare does not allow. The
        arc's own bulge (its sagitta, from the robot's heading) counts too,
        and when even the nearest point is out of tolerance the robot turns
        on the spot first. Each arc starts where the last left the robot, so
        the robot keeps within about twice the tolerance of the path. None:
        plain pure pursuit.
    """

    lookahead: float = 0.5
    max_v: float = 0.5
    max_omega: float = 1.5
    goal_tolerance: float = 0.15
    slow_radius: float = 0.6
    min_v: float = 0.05
    turn_in_place: float = 1.0
    k_turn: float = 2.0
    corner_tolerance: float | None = None

    def __post_init__(self) -> None:
        if self.corner_tolerance is not None and not (
                isinstance(self.corner_tolerance, int | float)
                and not isinstance(self.corner_tolerance, bool)
                and math.isfinite(self.corner_tolerance) and self.corner_tolerance > 0):
            raise ValueError("FollowerConfig.corner_tolerance must be None or finite and > 0, "
                             f"got {self.corner_tolerance!r}")
        for name in ("lookahead", "max_v", "max_omega", "goal_tolerance", "k_turn"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"FollowerConfig.{name} must be finite and > 0, got {v!r}")
        if not (np.isfinite(self.slow_radius) and self.slow_radius >= 0):
            raise ValueError(f"FollowerConfig.slow_radius must be >= 0, got {self.slow_radius!r}")
        if not (0 <= self.min_v <= self.max_v):
            raise ValueError(f"FollowerConfig.min_v must be in [0, max_v], got {self.min_v!r}")
        if not (0 < self.turn_in_place <= math.pi):
            raise ValueError(
                f"FollowerConfig.turn_in_place must be in (0, pi], got {self.turn_in_place}"
            )


# Segments shorter than this (m) count as points: L² of a sub-nanometre
# segment can underflow to 0 and make the projection NaN.
_MIN_SEG = 1e-9


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PathFollower:
    """Pure pursuit: steer on the circle through the robot and a look-ahead point on the path.

    Parameters
    ----------
    path : (N, 2) array_like
        World waypoints, metres (N ≥ 1).
    config : FollowerConfig, optional

    Notes
    -----
    Progress along the path only moves forward (the projection is searched from
    the last one on), so a path that doubles back is followed in order. The
    curvature is ``κ = 2 sin α / L`` with α the bearing of the look-ahead point
    in the robot frame and L its distance; v is capped so |v κ| ≤ max_omega,
    and falls off within ``slow_radius`` of the goal. If |α| exceeds
    ``turn_in_place`` the robot rotates on the spot.
    """

    def __init__(self, path, config: FollowerConfig | None = None):
        self.config = FollowerConfig() if config is None else config
        if not isinstance(self.config, FollowerConfig):
            raise ValueError(f"config must be a FollowerConfig, got {type(self.config).__name__}")
        self.reset(path)

    def reset(self, path) -> None:
        """Follow a new path from its beginning."""
        p = np.asarray(path, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1:
            raise ValueError(f"path must have shape (N, 2) with N >= 1, got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError("path contains NaN or infinite values")
        if p.shape[0] == 1:
            p = np.vstack([p, p])
        self.path = p
        seg = np.diff(p, axis=0)
        self._seg = seg
        self._len = np.hypot(seg[:, 0], seg[:, 1])
        self._cum = np.concatenate([[0.0], np.cumsum(self._len)])
        self._s = 0.0  # arc length of the current projection
        self.reached = False

    @property
    def goal(self) -> np.ndarray:
        """The path's last point."""
        return self.path[-1]

    def _project(self, x: float, y: float) -> float:
        # Nearest point on the path at or ahead of the last projection, within
        # a window of a few look-aheads so a loop in the path is not skipped.
        cfg = self.config
        s_max = self._s + 3.0 * cfg.lookahead + 1e-9
        i0 = int(np.searchsorted(self._cum, self._s, side="right") - 1)
        i0 = min(max(i0, 0), len(self._len) - 1)
        best_d, best_s = math.inf, self._s
        for i in range(i0, len(self._len)):
            if self._cum[i] > s_max:
                break
            a = self.path[i]
            L = self._len[i]
            if L > _MIN_SEG:
                t = ((x - a[0]) * self._seg[i, 0] + (y - a[1]) * self._seg[i, 1]) / (L * L)
                t = min(max(t, 0.0), 1.0)
            else:
                t = 0.0
            s = self._cum[i] + t * L
            if s < self._s:
                s, t = self._s, (self._s - self._cum[i]) / L if L > _MIN_SEG else 0.0
            px, py = a[0] + t * self._seg[i, 0], a[1] + t * self._seg[i, 1]
            d = math.hypot(x - px, y - py)
            if d < best_d:
                best_d, best_s = d, s
        return best_s

    def _point_at(self, s: float) -> tuple[float, float]:
        s = min(max(s, 0.0), self._cum[-1])
        i = int(np.searchsorted(self._cum, s, side="right") - 1)
        i = min(max(i, 0), len(self._len) - 1)
        L = self._len[i]
        t = (s - self._cum[i]) / L if L > _MIN_SEG else 0.0
        a = self.path[i]
        return a[0] + t * self._seg[i, 0], a[1] + t * self._seg[i, 1]

    def _chord_gap(self, x: float, y: float, s_t: float, t) -> float:
        """Largest distance of the path's vertices between here and ``s_t`` from the chord."""
        i0 = int(np.searchsorted(self._cum, self._s, side="right"))
        i1 = int(np.searchsorted(self._cum, s_t, side="left"))
        if i1 <= i0:
            return 0.0
        pts = self.path[i0:i1]
        dx, dy = t[0] - x, t[1] - y
        L2 = dx * dx + dy * dy
        if L2 <= _MIN_SEG * _MIN_SEG:
            return float(np.hypot(pts[:, 0] - x, pts[:, 1] - y).max())
        u = np.clip(((pts[:, 0] - x) * dx + (pts[:, 1] - y) * dy) / L2, 0.0, 1.0)
        return float(np.hypot(pts[:, 0] - (x + u * dx), pts[:, 1] - (y + u * dy)).max())

    def _off_path(self, x: float, y: float, th: float, s_t: float, t) -> float:
        """How far the arc to ``t`` strays from the path: chord gap plus the arc's sagitta."""
        dx, dy = t[0] - x, t[1] - y
        alpha = abs(_wrap(math.atan2(dy, dx) - th))
        sagitta = 0.5 * math.hypot(dx, dy) * math.tan(0.5 * min(alpha, 0.5 * math.pi))
        return self._chord_gap(x, y, s_t, t) + sagitta

    def _within_corner(self, x: float, y: float, th: float, s_t: float, t):
        """Draw the look-ahead point in until its arc keeps ``corner_tolerance`` of the path.

        Returns the point's arc length, the point, and whether its arc keeps
        the tolerance (if not, even the nearest point is too far off the
        heading, and the robot must turn on the spot first).
        """
        tol = float(self.config.corner_tolerance)
        if self._off_path(x, y, th, s_t, t) <= tol:
            return s_t, t, True
        lo, hi = self._s, s_t
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            pm = self._point_at(mid)
            if self._off_path(x, y, th, mid, pm) <= tol:
                lo = mid
            else:
                hi = mid
        # Not nearer than the tolerance itself: a point under the robot has
        # no bearing to steer by.
        lo = max(lo, min(self._s + tol, s_t))
        pt = self._point_at(lo)
        return lo, pt, self._off_path(x, y, th, lo, pt) <= tol

    def command(self, pose) -> tuple[float, float]:
        """``(v, omega)`` for the robot at ``pose = (x, y, θ)``; ``(0, 0)`` once reached."""
        q = np.asarray(pose, dtype=np.float64).reshape(-1)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ValueError(f"pose must be a finite (x, y, theta), got {pose!r}")
        x, y, th = (float(v) for v in q)
        cfg = self.config
        gx, gy = float(self.goal[0]), float(self.goal[1])
        d_goal = math.hypot(gx - x, gy - y)
        if self.reached or d_goal <= cfg.goal_tolerance:
            self.reached = True
            return 0.0, 0.0
        self._s = self._project(x, y)
        if self._cum[-1] - self._s <= cfg.lookahead or d_goal <= cfg.lookahead:
            s_t, (tx, ty) = self._cum[-1], (gx, gy)
        else:
            s_t = self._s + cfg.lookahead
            tx, ty = self._point_at(s_t)
        keeps = True
        if cfg.corner_tolerance is not None:
            s_t, (tx, ty), keeps = self._within_corner(x, y, th, s_t, (tx, ty))
        dx, dy = tx - x, ty - y
        dist = math.hypot(dx, dy)
        alpha = _wrap(math.atan2(dy, dx) - th)
        if abs(alpha) > cfg.turn_in_place or not keeps:
            omega = max(-cfg.max_omega, min(cfg.max_omega, cfg.k_turn * alpha))
            return 0.0, omega
        kappa = 2.0 * math.sin(alpha) / max(dist, 1e-9)
        v = cfg.max_v
        if cfg.slow_radius > 0:
            v *= min(1.0, d_goal / cfg.slow_radius)
        v = max(v, cfg.min_v)
        if abs(kappa) > 0:
            v = min(v, cfg.max_omega / abs(kappa))
        omega = max(-cfg.max_omega, min(cfg.max_omega, v * kappa))
        return float(v), float(omega)


class Retrace:
    """Undo a recorded motion: visit its poses newest first, driving backwards, headings restored.

    The way out of a place the robot drove into but has no room to turn
    in (a dead end as wide as its circumscribed circle): the poses it went
    through held its footprint in that order, so running them in reverse
    holds it too, the turns it made on the way in undone on the way out,
    where any new plan would begin with the turn there is no room for.

    Parameters
    ----------
    poses : (N, 3) array_like
        World poses ``(x, y, θ)`` to visit, in order (the most recent first), N ≥ 1.
    max_v : float
        Speed limit, m/s (> 0); the robot backs at up to this.
    max_omega : float
        Turn-rate limit, rad/s (> 0).
    tolerance : float
        A pose is visited once the robot is no more than this (m, > 0) short
        of it along its heading and within ``tolerance / lever`` rad of its
        heading, ``lever`` being the footprint's reach (so a heading error
        moves the chassis' far corner no more than a position error does).
    lever : float, default 0.3
        Distance (m, > 0) from the centre to the footprint's farthest point.

    Notes
    -----
    Per pose, the speed is ``k · (along-heading gap)`` (negative: behind)
    and the turn rate steers the heading to the pose's, plus a lateral
    correction that brings the robot back onto the recorded track
    (the sign flipped in reverse gear, where turning left moves the centre
    right).
    """

    #: Gains: speed per metre of gap (1/s), turn rate per radian of heading error (1/s),
    #: heading correction per metre of lateral error (rad/m).
    K_V, K_TURN, K_LATERAL = 2.0, 2.0, 1.0

    def __init__(self, poses, *, max_v: float, max_omega: float, tolerance: float,
                 lever: float = 0.3) -> None:
        p = np.asarray(poses, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 1:
            raise ValueError(f"poses must have shape (N, 3) with N >= 1, got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError("poses contain NaN or infinite values")
        for name, v in (("max_v", max_v), ("max_omega", max_omega), ("tolerance", tolerance),
                        ("lever", lever)):
            if not (isinstance(v, int | float | np.floating) and not isinstance(v, bool)
                    and math.isfinite(v) and v > 0):
                raise ValueError(f"Retrace {name} must be finite and > 0, got {v!r}")
        self.poses = p
        self.max_v, self.max_omega = float(max_v), float(max_omega)
        self.tolerance = float(tolerance)
        self._turn_tol = float(tolerance) / float(lever)
        self.index = 0
        self.reached = False

    def command(self, pose) -> tuple[float, float]:
        """``(v, ω)`` for the robot at ``pose = (x, y, θ)``; ``(0, 0)`` once all are visited."""
        q = np.asarray(pose, dtype=np.float64).reshape(-1)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ValueError(f"pose must be a finite (x, y, theta), got {pose!r}")
        x, y, th = (float(v) for v in q)
        c, s = math.cos(th), math.sin(th)
        while self.index < len(self.poses):
            tx, ty, tth = self.poses[self.index]
            along = (tx - x) * c + (ty - y) * s
            lateral = -(tx - x) * s + (ty - y) * c
            err = _wrap(tth - th)
            if along < -self.tolerance or abs(err) > self._turn_tol:
                break
            self.index += 1
        else:
            self.reached = True
            return 0.0, 0.0
        v = max(-self.max_v, min(self.max_v, self.K_V * along))
        back = -1.0 if v < 0 else 1.0
        want = err + back * math.atan(self.K_LATERAL * lateral)
        omega = max(-self.max_omega, min(self.max_omega, self.K_TURN * want))
        return float(v), float(omega)
