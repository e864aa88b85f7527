"""Drive through a barrier the map holds but the echoes may not: the way past a blurred doorway.

A wide sonar cone marks the arc of its first echo, so from afar the jambs of
a doorway smear across it. Looking from close up does not always clear the
smear: the cones that point through the opening find their echo in the room
behind, or none at all where that room is deeper than the sonar's range
(which, under the ``skip`` no-echo rule, clears nothing). A planner that
believes every mapped obstacle then never goes through, although the robot
fits. :func:`probe_path` gives the way through: the cheapest way to the
cells beyond (:func:`planner.crossing_path`), priced by the map's evidence
under the robot's body, so it crosses where the barrier is weakest and
keeps to the middle of a gap, cut off the footprint's reach past the
barrier. :class:`BarrierProbe` drives it slowly, and the
caller puts each command through the safety guard, which reads the echoes,
not the map: in a real doorway the side cones see the jambs themselves, so
the robot passes and its readings clear the smear; at a real wall the front
cones stop it before it touches, and ``patience`` steps without progress
end the drive. Pure numpy and scipy.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import ndimage

from ..fusion.types import GridSpec
from .field import PotentialField
from .follower import FollowerConfig, PathFollower
from .grid import barrier_cost, crossing_path

__all__ = ["BarrierProbe", "probe_path"]


def probe_path(fld: PotentialField, spec: GridSpec, start, goal_cells, *,
               crossing_cost: float, room: float, within: float,
               past: float) -> tuple[np.ndarray, tuple[float, float]] | None:
    """Return the way from ``start`` through the barrier between it and ``goal_cells``, or None.

    The way is :func:`planner.crossing_path` at :func:`planner.barrier_cost`
    (``crossing_cost``), each cell priced at the dearest within ``room`` of
    it: what the robot's body there would overlap, so the way keeps off
    the jambs, whose evidence is stronger than a doorway's blur, where the
    gap leaves room. It starts at ``start`` itself and is
    cut ``past`` metres beyond the end of its first run of cells that are
    not free in ``fld``: through the barrier the robot stands at, not on
    through every one between it and a far goal.

    Returns
    -------
    ``(path, entry)``: (N, 2) world points and the world point of the way's
    first barrier cell; or None when no goal cell can be reached, when the
    way is open (no barrier cell on it: a plain plan takes it), or when its
    first barrier cell lies farther than ``within`` from ``start`` (the
    barrier is not the one the robot stands at).
    """
    start = (float(start[0]), float(start[1]))
    r0, c0 = (int(v) for v in spec.world_to_cell(*start, check=False))
    if not spec.in_bounds(r0, c0):
        return None
    k = max(1, math.floor(room / spec.resolution))
    dy, dx = np.mgrid[-k:k + 1, -k:k + 1]
    disc = np.hypot(dx, dy) * spec.resolution <= room
    cost = ndimage.grey_dilation(barrier_cost(fld, crossing_cost), footprint=disc,
                                 mode="nearest")
    cells = crossing_path(cost, spec, (r0, c0), goal_cells)
    if cells is None:
        return None
    shut = ~fld.free[cells[:, 0], cells[:, 1]]
    if not shut.any():
        return None
    xs, ys = spec.cell_to_world(cells[:, 0], cells[:, 1])
    first = int(np.argmax(shut))
    if math.hypot(xs[first] - start[0], ys[first] - start[1]) > within:
        return None
    after = np.nonzero(~shut[first:])[0]
    last = len(shut) - 1 if after.size == 0 else first + int(after[0]) - 1
    along = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xs), np.diff(ys)))])
    keep = along <= along[last] + past
    path = np.stack([xs[keep], ys[keep]], axis=1)
    path[0] = start
    return path, (float(xs[first]), float(ys[first]))


class BarrierProbe:
    """Follow a :func:`probe_path` at ``speed``: ``probe.command(pose)``, None once it has ended.

    It ends at the far end of the path, or after ``patience`` steps without
    getting ``progress`` metres nearer to it (the guard holds the robot at
    something real). The caller guards every command it returns.

    Parameters
    ----------
    path : (N, 2) array_like
    speed : float
        Top speed (m/s, > 0); a creep, for the guard's sake.
    progress : float
    patience : int
    follower_config : FollowerConfig, optional
        The follower's settings; its ``max_v`` becomes ``speed``.
    """

    #: The follower's ``corner_tolerance`` (m).
    CORNER_TOLERANCE = 0.02

    def __init__(self, path, *, speed: float, progress: float, patience: int,
                 follower_config: FollowerConfig | None = None) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"BarrierProbe speed must be finite and > 0, got {speed!r}")
        # Close to the path (a few centimetres at its corners), which keeps
        # off the jambs only by the room it found.
        cfg = dataclasses.replace(follower_config or FollowerConfig(), max_v=float(speed),
                                  min_v=0.5 * float(speed),
                                  corner_tolerance=self.CORNER_TOLERANCE)
        self.follower = PathFollower(path, cfg)
        self.progress, self.patience = float(progress), int(patience)
        self._best, self._since = math.inf, 0

    @property
    def path(self) -> np.ndarray:
        """The way being driven ((N, 2) world metres)."""
        return self.follower.path

    def command(self, pose) -> tuple[float, float] | None:
        """``(v, ω)`` towards the path's end, or None once the drive has ended."""
        end = self.follower.goal
        d = math.hypot(float(end[0]) - float(pose[0]), float(end[1]) - float(pose[1]))
        if d < self._best - self.progress:
            self._best, self._since = d, 0
        else:
            self._since += 1
        v, omega = self.follower.command(pose)
        if self.follower.reached or self._since >= self.patience:
            return None
        return v, omega
