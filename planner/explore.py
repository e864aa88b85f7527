"""Frontier-based exploration on a live occupancy map (Yamauchi's nearest frontier).

A *frontier* cell is a cell the map knows to be free (value below
``free_threshold``) next to a cell whose state it does not know yet. Frontier cells
are grouped into 8-connected clusters; clusters narrower than the robot are
dropped (the robot cannot look through them). The explorer drives to the
cluster whose nearest cell is nearest along the free space (a wavefront from
the robot's cell, :func:`planner.navigation_function`), follows an A* path
there (shortcut by line of sight, :func:`planner.shortcut`) with a
pure-pursuit :class:`planner.PathFollower`, and replans as the map grows:
every ``replan_every`` steps, when the target has been reached or is no
longer a frontier, and when the :class:`planner.SafetyGuard` has vetoed
``stuck_steps`` commands in a row.

Unknown cells count as free for the planner (nav2's ``allow_unknown``):
frontiers lie at the edge of the unknown, and a wall discovered on the way
enters the map before the robot reaches it (the guard is the last line of
defence). A target that could not be planned to, or that brought no progress
for ``patience`` steps, is blacklisted within ``blacklist_radius``, as
explore_lite does; a run of guard vetoes only makes a new plan. Exploration
ends when no reachable frontier is left.

A wide sonar cone seen from afar marks a doorway shut with the arc of its
jamb's echo, so the room behind it borders "occupied", not unknown, and
plain frontiers miss it. With ``ExploreConfig.resolve_range`` the explorer
also visits the known-free side of each barrier next to an unknown region
the robot fits in (:func:`unresolved_barriers`) until it has been within
that range of it, and approaches an unreachable frontier only from within
that range. When nothing is within range either, it drives to where the
cheapest way to an unreachable frontier, priced through the map's obstacles
(:func:`planner.barrier_cost`), leaves the reachable space, and looks from
there.

Only the map, the robot's pose and its latest scan steer the robot: nothing
here can see a ground truth. Pure numpy and scipy, so it also runs on a real
robot's data.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import KW_ONLY, dataclass, field
from functools import partial

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ..fusion.types import GridSpec, SonarScan
from .descent import shortcut
from .field import FieldConfig, PotentialField
from .follower import FollowerConfig, PathFollower, Retrace
from .freespace import clear_discs, clearance_grid, components_touching
from .grid import astar, barrier_cost, crossing_distance, navigation_function
from .guard import GuardConfig, SafetyGuard, footprint_reach
from .probe import BarrierProbe, probe_path

__all__ = [
    "ExploreConfig",
    "FrontierExplorer",
    "TargetRules",
    "allowed_targets",
    "approach_cell",
    "frontier_clusters",
    "frontier_mask",
    "reachable_cells",
    "unresolved_barriers",
]

_EIGHT = np.ones((3, 3), bool)
#: Kept poses searched for a loop to erase (:meth:`FrontierExplorer._keep_pose`).
LOOP_POSES = 64


def _check_count(owner: str, name: str, value, low: int) -> int:
    """``value`` as an int if it is an integer ``>= low`` (bools refused), else ValueError."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer) \
            or value < low:
        raise ValueError(f"{owner}.{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _check_length(owner: str, name: str, value) -> None:
    """Refuse a length (m) that is not a finite real number >= 0."""
    real = isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_)
    if not (real and math.isfinite(value) and value >= 0):
        raise ValueError(f"{owner}.{name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class TargetRules:
    """When a target is replanned to, given up and tried again: what both drivers share.

    The keyword-only base of :class:`ExploreConfig` and
    :class:`planner.NavigatorConfig`, which the frontier explorer and the
    goal navigator read the same way. Bad values raise ``ValueError``
    naming the subclass and the field.

    Parameters
    ----------
    replan_every : int, default 10
        Steps between regular replans (≥ 1).
    patience : int, default 60
        Steps without getting ``progress`` metres nearer the target before it
        is blacklisted (≥ 1).
    progress : float, default 0.2
        See ``patience`` (m, ≥ 0).
    stuck_steps : int, default 8
        Consecutive guard vetoes after which a new plan is made from where the
        robot stands, so creeping and backing off cannot deadlock (≥ 1). The
        target is kept: a run of vetoes says the path met something close by
        (the guard has just backed the robot off it), not that the target is
        wrong; a target that brings no progress is given up by ``patience``.
        Giving targets up on vetoes blacklisted good frontiers next to every
        desk and doorway the guard backed away from, and left rooms unvisited.
    blacklist_radius : float, default 0.5
        Frontier cells within this distance (m) of a blacklisted target are
        ignored (≥ 0).
    blacklist_resets : int, default 10
        When only blacklisted frontiers are left, the blacklist is cleared and
        they are tried again (the map has changed since they failed), at most
        this many times (≥ 0).
    """

    replan_every: int = 10
    patience: int = 60
    progress: float = 0.2
    stuck_steps: int = 8
    blacklist_radius: float = 0.5
    blacklist_resets: int = 10

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name, low in (("replan_every", 1), ("patience", 1), ("stuck_steps", 1),
                          ("blacklist_resets", 0)):
            object.__setattr__(self, name, _check_count(owner, name, getattr(self, name), low))
        for name in ("progress", "blacklist_radius"):
            _check_length(owner, name, getattr(self, name))


@dataclass(frozen=True)
class ExploreConfig(TargetRules):
    """Settings of :class:`FrontierExplorer`.

    Besides the fields below, the keyword-only :class:`TargetRules`
    (``replan_every``, ``patience``, ``progress``, ``stuck_steps``,
    ``blacklist_radius``, ``blacklist_resets``).

    Parameters
    ----------
    robot_radius : float
        Inflation of the planning map (m, ≥ 0): the free space the robot's
        centre may use. The robot's circumscribed radius lets it turn in place
        anywhere on a path.
    tight_radius : float, optional
        A smaller inflation tried when no frontier is reachable at
        ``robot_radius`` (e.g. the half-width plus the guard's margin: what must
        fit through a door whose jambs the sonar blurs).
    obstacle_threshold : float, default 0.65
        Map values at or above this are obstacles.
    free_threshold : float, default 0.45
        Observed cells below this are known free (the unobserved value of the
        Bayes and pignistic maps is ½).
    min_frontier : float, optional
        Smallest extent (m) of a frontier cluster worth visiting; default the
        robot's diameter, ``2 · robot_radius``.
    reach_distance : float, default 0.3
        A target closer than this (m) counts as reached.
    resolve_range : float, optional
        Range (m) within which the robot's sensors resolve a gap as wide as
        the robot (for a sonar cone of aperture α and a robot of width W:
        ``W / (2·tan(α/2))``). Known-free cells next to a barrier that lies
        within this distance of an unknown region with room for the robot
        (:func:`unresolved_barriers`) are frontiers too, until the robot has
        been within this range of them: a wide cone seen from afar closes a
        doorway with the arc of its jamb's echo, and only a closer look tells
        a doorway from a wall. Default None: every mapped obstacle is
        believed, as in Yamauchi's frontiers.
    crossing_cost : float, default 20.0
        With ``resolve_range``, when no frontier can be reached or
        approached within that range, the way to the unreachable frontiers
        is measured through the mapped obstacles at a price,
        :func:`planner.barrier_cost` (as ``NavigatorConfig.crossing_cost``):
        the robot drives to where the cheapest such way leaves the reachable
        space, the barrier a doorway most likely hides behind, and looks at
        it from there (≥ 0).
    probe : bool, default True
        With ``resolve_range``, once the robot has looked at that barrier
        from there and the frontier is still shut off, it drives through
        the barrier along the priced way, at the guard's creep speed, the
        guard (which reads the echoes, not the map) the only check, until
        the footprint's reach past it (:func:`planner.probe_path`): from
        close up the cones that point through a doorway find their echo in
        the room behind, or none at all in a room deeper than their range,
        so they clear none of the blur of its jambs. Inside the doorway the
        side cones see the jambs themselves and clear it. A real wall stops
        the robot before it touches; ``patience`` then ends the drive. Once
        per ``resolve_range`` of barrier; never without the guard.
    backtrack : float or None, default 3.0
        When a target is given up (``patience``) while the robot is boxed
        in (in those steps it stayed within ``progress`` of where it stands
        and the guard vetoed at least ``stuck_steps`` commands), the robot
        backs out over its own recent track in reverse gear, its headings
        restored (:class:`planner.Retrace`), up to this many metres (> 0),
        stopping at the first pose at least the footprint's reach back
        where no mapped obstacle lies within that reach plus the guard's
        margin (room to turn in place, as the guard judges it); then it
        plans again. A path planned at ``tight_radius`` can lead into a
        dead end as wide as the robot's circumscribed circle, where the
        guard vetoes every turn and a new plan from there begins with one.
        The length only bounds the memory; the stop rule ends the retrace.
        None: never.
    """

    robot_radius: float
    tight_radius: float | None = None
    obstacle_threshold: float = 0.65
    free_threshold: float = 0.45
    min_frontier: float | None = None
    # Keyword-only from here: a positional call beyond the fields above fails
    # loudly instead of filling the wrong one.
    _: KW_ONLY
    reach_distance: float = 0.3
    resolve_range: float | None = None
    crossing_cost: float = 20.0
    probe: bool = True
    backtrack: float | None = 3.0

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("robot_radius", "reach_distance", "crossing_cost"):
            _check_length("ExploreConfig", name, getattr(self, name))
        for name in ("tight_radius", "min_frontier", "resolve_range", "backtrack"):
            if getattr(self, name) is not None:
                _check_length("ExploreConfig", name, getattr(self, name))
        if self.backtrack is not None and self.backtrack <= 0:
            raise ValueError(f"ExploreConfig.backtrack must be None or > 0, got {self.backtrack!r}")
        if not (0.0 < self.free_threshold <= 0.5 < self.obstacle_threshold):
            raise ValueError("ExploreConfig needs 0 < free_threshold <= 0.5 < obstacle_threshold")


def frontier_mask(grid: np.ndarray, unknown: np.ndarray, *,
                  free_threshold: float = 0.45) -> np.ndarray:
    """Known-free cells (not unknown, ``grid < free_threshold``) with an unknown 8-neighbour.

    ``unknown`` is the caller's: cells no sensor has observed, or whose
    evidence is still almost vacuous (e.g. Dempster-Shafer ignorance m(Θ)
    near 1: the faint edge of a sonar cone says next to nothing). Cells with
    evidence both ways (a wall's blur) are not unknown, so walls are never
    frontiers.
    """
    grid = np.asarray(grid)
    unknown = np.asarray(unknown, dtype=bool)
    if grid.shape != unknown.shape:
        raise ValueError(f"grid {grid.shape} and unknown {unknown.shape} differ in shape")
    known_free = ~unknown & (grid < free_threshold)
    return known_free & ndimage.binary_dilation(unknown, structure=_EIGHT)


def unresolved_barriers(grid: np.ndarray, unknown: np.ndarray, spec: GridSpec, *,
                        free_threshold: float, depth: float, room: float) -> np.ndarray:
    """Observed cells, not known free, within ``depth`` of an unknown region with room.

    Returns the cells that are observed (not ``unknown``) and not known free
    (``grid >= free_threshold``), within ``depth`` metres of an unknown
    region with room, measured through such cells only (8-connected steps).
    An unknown region has room when one of its cells lies at least ``room``
    metres from every cell that is not unknown (the grid's edge counts as
    known), so the unseen inside of a wall or a strip along the map's edge
    does not count.

    A frontier may hide behind such a barrier: the arc a wide sonar cone
    marks at its first echo spans a doorway seen from afar, so the doorway
    looks shut until the robot comes close. The known-free cells next to
    these barriers are where to look from (:class:`FrontierExplorer` with
    ``ExploreConfig.resolve_range``).
    """
    grid = np.asarray(grid)
    unknown = np.asarray(unknown, dtype=bool)
    if not (grid.shape == unknown.shape == tuple(spec.shape)):
        raise ValueError(f"grid {grid.shape} and unknown {unknown.shape} must have the "
                         f"spec's shape {spec.shape}")
    barrier = ~unknown & (grid >= free_threshold)
    steps = math.ceil(depth / spec.resolution)
    if not barrier.any() or not unknown.any() or steps < 1:
        return np.zeros(grid.shape, bool)
    inside = np.pad(unknown, 1, constant_values=False)
    clear = ndimage.distance_transform_edt(inside)[1:-1, 1:-1] * spec.resolution
    roomy = components_touching(unknown, clear >= room)
    if not roomy.any():
        return np.zeros(grid.shape, bool)
    near = ndimage.binary_dilation(roomy, structure=_EIGHT, iterations=steps,
                                   mask=barrier | roomy)
    return near & barrier


def frontier_clusters(frontier: np.ndarray, spec: GridSpec,
                      min_extent: float) -> list[np.ndarray]:
    """8-connected frontier clusters whose bounding-box diagonal is at least ``min_extent``.

    Each cluster is an ``(n, 2)`` int array of ``(row, col)`` cells.
    """
    labels, _ = ndimage.label(np.asarray(frontier, bool), structure=_EIGHT)
    out = []
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        rr, cc = np.nonzero(labels[sl] == k)
        rr, cc = rr + sl[0].start, cc + sl[1].start
        extent = spec.resolution * math.hypot(rr.max() - rr.min() + 1, cc.max() - cc.min() + 1)
        if extent >= min_extent:
            out.append(np.column_stack([rr, cc]))
    return out


def reachable_cells(clusters, dist: np.ndarray, spec: GridSpec):
    """Yield ``(d, xs, ys)`` for each cluster's cells with a finite ``dist``, skipping the rest.

    ``clusters`` as :func:`frontier_clusters` returns them, ``dist`` a
    distance grid such as :func:`planner.navigation_function`'s (infinite:
    unreachable); ``d`` holds the distances of the reachable cells and
    ``xs, ys`` their centres in the world.
    """
    for cells in clusters:
        d = dist[cells[:, 0], cells[:, 1]]
        ok = np.isfinite(d)
        if ok.any():
            xs, ys = spec.cell_to_world(cells[ok, 0], cells[ok, 1])
            yield d[ok], xs, ys


def allowed_targets(xs, ys, start, *, near: float, blacklist, radius: float) -> np.ndarray:
    """Return which candidate targets are allowed: far enough from start and blacklist.

    A candidate must lie at least ``near`` from ``start`` (the robot is
    already there) and more than ``radius`` from every blacklisted point.
    """
    keep = np.hypot(np.asarray(xs) - start[0], np.asarray(ys) - start[1]) >= near
    for bx, by in blacklist:
        keep &= np.hypot(xs - bx, ys - by) > radius
    return keep


def approach_cell(xs, ys, driven, clusters, spec: GridSpec, goal=None, *,
                  max_gap: float | None = None) -> tuple[int, int] | None:
    """Pick the candidate cell from which to look at a frontier it cannot reach.

    Minimises the straight-line gap to the nearest frontier cell plus the
    distance ``driven`` to get there (plus, with ``goal``, that frontier
    cell's distance to the goal). Returns the candidate's index and the index
    of the cluster its frontier cell belongs to. With ``max_gap``, only
    candidates within that distance of a frontier cell count (None when
    there is none): a look from farther away tells nothing new.
    """
    cells = np.concatenate(clusters)
    fx, fy = spec.cell_to_world(cells[:, 0], cells[:, 1])
    owner = np.repeat(np.arange(len(clusters)), [len(c) for c in clusters])
    gap, j = cKDTree(np.column_stack([fx, fy])).query(np.column_stack([xs, ys]))
    cost = gap + driven
    if goal is not None:
        cost = cost + np.hypot(fx[j] - goal[0], fy[j] - goal[1])
    if max_gap is not None:
        cost = np.where(gap <= max_gap, cost, np.inf)
    i = int(np.argmin(cost))
    if not np.isfinite(cost[i]):
        return None
    return i, int(owner[j[i]])


@dataclass
class _Turn:
    """A full turn in place under way: angle still to turn (rad), last heading, steps so far."""

    left: float
    heading: float
    steps: int = 0


@dataclass
class _Target:
    xy: tuple[float, float]
    best: float
    since: int = 0
    #: For an approach target, the frontier cells it was chosen to look at.
    cluster: np.ndarray | None = None
    #: Whether it is where the priced way to a shut-off frontier leaves the
    #: reachable space (:meth:`FrontierExplorer._cross_to_frontier`).
    crossing: bool = False


@dataclass
class FrontierExplorer:
    """Drive to the nearest reachable frontier until none is left: ``explorer.command(...)``.

    Parameters
    ----------
    spec : GridSpec
        Geometry of the maps it will be given.
    config : ExploreConfig
    footprint : (x_min, x_max, y_min, y_max)
        The chassis box in the base frame (metres), for the safety guard.
    follower_config : FollowerConfig, optional
    guard_config : GuardConfig, optional
        The safety guard's settings; None in ``guard`` turns it off.
    guard : bool, default True
    """

    spec: GridSpec
    config: ExploreConfig
    footprint: tuple[float, float, float, float]
    follower_config: FollowerConfig | None = None
    guard_config: GuardConfig | None = None
    guard: bool = True
    #: Whether exploration has ended (no reachable frontier left).
    done: bool = field(default=False, init=False)
    #: The path being followed ((N, 2) world metres) or None.
    path: np.ndarray | None = field(default=None, init=False)
    #: Counters: plans made, targets blacklisted, guard vetoes, retraces out of a
    #: dead end, drives through a barrier.
    stats: dict = field(default_factory=lambda: {"plans": 0, "blacklisted": 0, "guard": 0,
                                                 "retraces": 0, "probes": 0}, init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.spec, GridSpec):
            raise ValueError(f"spec must be a GridSpec, got {type(self.spec).__name__}")
        self._guard = SafetyGuard(self.footprint, self.guard_config) if self.guard else None
        self._follower: PathFollower | None = None
        self._target: _Target | None = None
        self._blacklist: list[tuple[float, float]] = []
        # Frontier cells given up on as a whole (their cluster was approached
        # and still could not be reached).
        self._ignored = np.zeros(self.spec.shape, bool)
        # Cells the robot has been within ``resolve_range`` of.
        self._looked = np.zeros(self.spec.shape, bool)
        # Where the robot has turned a full circle before calling the
        # exploration finished, and the turn under way.
        self._spun: list[tuple[float, float]] = []
        self._spin: _Turn | None = None
        # Cells the robot's centre has driven over: it fitted there, so it
        # fits there again, whatever blur the map has put beside the track.
        self._track = np.zeros(self.spec.shape, bool)
        self._last_xy: tuple[float, float] | None = None
        # The footprint's reach, the poses driven through (a pose is kept
        # once it is half a cell, or a turn moving the chassis' far corner
        # as much, from the last kept one), the last ``patience`` steps'
        # positions and vetoes, and the retrace under way.
        self._lever = footprint_reach(self.footprint)
        self._poses: list[tuple[float, float, float]] = []
        self._recent: deque = deque(maxlen=self.config.patience)
        self._retrace: Retrace | None = None
        self._retrace_idle = 0
        # The drive through a barrier under way, and where barriers were
        # driven into.
        self._probe: BarrierProbe | None = None
        self._probed: list[tuple[float, float]] = []
        self._since_plan = 0
        self._vetoes = 0
        self._resets = 0
        self._boxed_in = 0
        cfg = self.config
        self._min_frontier = (2.0 * cfg.robot_radius if cfg.min_frontier is None
                              else cfg.min_frontier)
        self._field_cfg = FieldConfig(robot_radius=cfg.robot_radius,
                                      obstacle_threshold=cfg.obstacle_threshold)

    @property
    def target(self) -> tuple[float, float] | None:
        """The frontier cell being driven to, or None."""
        return None if self._target is None else self._target.xy

    def command(self, pose, grid: np.ndarray, unknown: np.ndarray, *,
                speed_limits: tuple[float, float],
                scan: SonarScan | None = None,
                low_grid: np.ndarray | None = None) -> tuple[float, float]:
        """Return ``(v, ω)`` for the robot at ``pose`` on the current map; ``(0, 0)`` once done.

        Parameters
        ----------
        pose : (x, y, θ)
        grid : (H, W) array
            The live map, high = occupied (P(occupied) or BetP(o)).
        unknown : (H, W) bool
            Cells whose state the map does not know yet (see :func:`frontier_mask`).
        speed_limits : (v_max, w_max)
        scan : SonarScan, optional
            The latest scan, for the safety guard.
        low_grid : (H, W) array, optional
            Obstacles under the sonar ring (high = occupied), for the safety
            guard (:meth:`planner.SafetyGuard.check`).
        """
        if self.done:
            return 0.0, 0.0
        pose = np.asarray(pose, dtype=np.float64)
        self._since_plan += 1
        self._trace(pose)
        if self.config.resolve_range is not None:
            self._look(pose)
        if self._retrace is not None:
            cmd = self._retracing(pose, speed_limits, scan, grid, low_grid)
            if cmd is not None:
                return cmd
        else:
            self._keep_pose(pose)
        if self._probe is not None:
            cmd = self._probing(pose, speed_limits, scan, grid, low_grid)
            if cmd is not None:
                return cmd
        if self._spin is not None:
            turn = self._spin
            turn.left -= abs(math.remainder(float(pose[2]) - turn.heading, math.tau))
            turn.heading, turn.steps = float(pose[2]), turn.steps + 1
            if turn.left <= 0.0 or turn.steps > self.config.patience:
                self._spin = None  # looked all round: plan again on what it saw
            else:
                return self._guarded(pose, 0.0, float(speed_limits[1]), speed_limits,
                                     scan, grid, low_grid)
        t = self._target
        if t is not None:
            d = math.hypot(t.xy[0] - pose[0], t.xy[1] - pose[1])
            if d < t.best - self.config.progress:
                t.best, t.since = d, 0
            else:
                t.since += 1
            if t.since >= self.config.patience:
                boxed = self._boxed_in_place(pose)
                self._give_up()
                if boxed and self._start_retrace(pose, grid, speed_limits):
                    return self._retracing(pose, speed_limits, scan, grid, low_grid) or (0.0, 0.0)
        if (self._follower is not None and self._follower.reached
                and self._target is not None):
            # Looked from close up: a frontier still there (behind furniture,
            # past the sonar's range) would otherwise be picked again a cell
            # further on, and the robot would circle it for ever.
            reached = self._target
            self._retire(reached)
            self._target = None
            if reached.crossing and self._start_probe(pose, grid, reached, speed_limits):
                return self._probing(pose, speed_limits, scan, grid, low_grid) or (0.0, 0.0)
        if (self._follower is None or self._follower.reached
                or self._since_plan >= self.config.replan_every
                or self._vetoes >= self.config.stuck_steps):
            # After a run of vetoes the path is planned again from where the
            # robot stands; the target stays (``patience`` gives it up).
            self._replan(pose, grid, unknown)
            if self.done:
                return 0.0, 0.0
        if self._follower is None:
            v, omega = 0.0, speed_limits[1]  # sweep the sonar in place and look again
        else:
            v, omega = self._follower.command(pose)
        return self._guarded(pose, v, omega, speed_limits, scan, grid, low_grid)

    def _guarded(self, pose, v, omega, speed_limits, scan, grid, low_grid) -> tuple[float, float]:
        """Return ``(v, ω)`` after the safety guard, counting its vetoes."""
        if self._guard is not None:
            vetoed = self._guard.check(pose, v, omega, speed_limits=speed_limits, scan=scan,
                                       grid=grid, spec=self.spec,
                                       threshold=self.config.obstacle_threshold,
                                       low_grid=low_grid)
            if vetoed is not None:
                v, omega = vetoed
                self._vetoes += 1
                self.stats["guard"] += 1
            else:
                self._vetoes = 0
            self._recent.append((float(pose[0]), float(pose[1]), vetoed is not None))
        return float(v), float(omega)

    def _keep_pose(self, pose: np.ndarray) -> None:
        """Add ``pose`` to the driven poses, its loops erased.

        A pose within half a cell (and a turn moving the chassis' far corner
        less than that) of one kept lately drops every pose kept after that
        one: the retrace backs over the way the robot came, not over each
        creep and back-off it made on the spot.
        """
        if self.config.backtrack is None:
            return
        x, y, th = (float(v) for v in pose[:3])
        step = 0.5 * self.spec.resolution
        recent = self._poses[-LOOP_POSES:]
        for j in range(len(recent) - 1, -1, -1):
            px, py, pth = recent[j]
            if (math.hypot(x - px, y - py) < step
                    and abs(math.remainder(th - pth, math.tau)) * self._lever < step):
                del self._poses[len(self._poses) - len(recent) + j + 1:]
                return
        self._poses.append((x, y, th))
        # Enough poses for ``backtrack`` metres driven, turns included.
        cap = 4 * math.ceil(self.config.backtrack / step) + 1
        if len(self._poses) > 2 * cap:
            del self._poses[:-cap]

    def _creep(self, speed_limits) -> float:
        """Return the guard's creep speed (m/s), what the retrace and the probe drive at."""
        return float(speed_limits[0]) * (self.guard_config or GuardConfig()).creep_fraction

    def _boxed_in_place(self, pose: np.ndarray) -> bool:
        """Whether the robot stayed within ``progress`` of here for ``patience`` steps.

        And whether the guard vetoed at least ``stuck_steps`` of their commands.
        """
        cfg = self.config
        if cfg.backtrack is None or len(self._recent) < cfg.patience:
            return False
        pts = np.array([(x, y) for x, y, _ in self._recent])
        near = np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1]).max() < cfg.progress
        return bool(near and sum(v for *_, v in self._recent) >= cfg.stuck_steps)

    def _start_retrace(self, pose: np.ndarray, grid: np.ndarray, speed_limits) -> bool:
        """Start backing out over the kept poses; False if there are none to back over.

        The retrace ends at the first kept pose at least the footprint's
        reach back along the track where the map leaves the robot room to
        turn, as the guard judges it (no obstacle cell within the
        footprint's reach plus the guard's margin; unknown cells count free,
        as for every plan), or ``backtrack`` metres back, or where the
        memory ends.
        """
        if len(self._poses) < 2:
            return False
        cfg, spec = self.config, self.spec
        margin = (self.guard_config or GuardConfig()).margin
        roomy = clearance_grid(np.asarray(grid) >= cfg.obstacle_threshold, spec) \
            >= self._lever + margin
        xy = np.array([p[:2] for p in self._poses])
        back = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy[::-1], axis=0).T))])
        rows, cols = spec.world_to_cell(xy[::-1, 0], xy[::-1, 1], check=False)
        ok = spec.in_bounds(rows, cols)
        fits = np.zeros(len(xy), bool)
        fits[ok] = roomy[rows[ok], cols[ok]]
        stop = np.nonzero(fits & (back >= self._lever))[0]
        within = np.nonzero(back <= cfg.backtrack)[0]
        end = int(stop[0]) if stop.size and stop[0] <= within[-1] else int(within[-1])
        if end == 0:
            return False
        poses = np.array(self._poses[::-1][:end + 1])
        del self._poses[len(self._poses) - end:]
        self._retrace = Retrace(poses, max_v=self._creep(speed_limits),
                                max_omega=float(speed_limits[1]),
                                tolerance=0.5 * spec.resolution, lever=self._lever)
        self._retrace_idle = 0
        self._follower, self.path = None, None
        self.stats["retraces"] += 1
        return True

    def _start_probe(self, pose: np.ndarray, grid: np.ndarray, target: _Target,
                     speed_limits) -> bool:
        """Start driving through the barrier the priced way to ``target``'s frontier crosses.

        Called where the robot has looked at that barrier from its free side
        and the frontier is still shut off. The way (:func:`planner.probe_path`
        on the tight field, the one the crossing was priced on, each cell at
        the dearest price within the full inflation's radius) is driven at
        the guard's creep speed (:class:`planner.BarrierProbe`) up to the
        footprint's reach past the barrier. False (nothing started) when
        ``probe`` is off, there is no guard, the way is open now, it meets its
        first barrier cell farther than ``resolve_range`` from the robot
        (not the barrier it has looked at), or a barrier within
        ``resolve_range`` of this one was driven into before.
        """
        cfg, spec = self.config, self.spec
        if (not cfg.probe or self._guard is None or target.cluster is None
                or cfg.resolve_range is None):
            return False
        start = (float(pose[0]), float(pose[1]))
        fld = list(self._fields(self._plan_map(start, grid)))[-1]
        r = cfg.resolve_range
        got = probe_path(fld, spec, start, target.cluster, crossing_cost=cfg.crossing_cost,
                         room=cfg.robot_radius, within=r, past=self._lever + spec.resolution)
        if got is None:
            return False
        path, entry = got
        if any(math.hypot(entry[0] - x, entry[1] - y) <= r for x, y in self._probed):
            return False
        self._probe = BarrierProbe(path, speed=self._creep(speed_limits), progress=cfg.progress,
                                   patience=cfg.patience, follower_config=self.follower_config)
        self._probed.append(entry)
        self._follower, self.path = None, path
        self.stats["probes"] += 1
        return True

    def _probing(self, pose, speed_limits, scan, grid, low_grid) -> tuple[float, float] | None:
        """Return the next command of the drive through a barrier, or None once it has ended.

        Then a plan is made from where the robot stands.
        """
        cmd = self._probe.command(pose)
        if cmd is None:
            self._probe = None
            self._follower, self.path = None, None
            self._recent.clear()
            return None
        return self._guarded(pose, *cmd, speed_limits, scan, grid, low_grid)

    def _retracing(self, pose, speed_limits, scan, grid, low_grid) -> tuple[float, float] | None:
        """Return the next command of the retrace, or None once it has ended (then a plan)."""
        rt = self._retrace
        visited = rt.index
        v, omega = rt.command(pose)
        self._retrace_idle = 0 if rt.index > visited else self._retrace_idle + 1
        if rt.reached or self._retrace_idle >= self.config.patience:
            # Out (or held where it is for as long as a target would be):
            # plan again from here.
            self._retrace = None
            self._recent.clear()
            return None
        return self._guarded(pose, v, omega, speed_limits, scan, grid, low_grid)

    # ---------------------------------------------------------------- internals

    def _trace(self, pose: np.ndarray) -> None:
        """Mark the cells on the segment from the last pose to this one as driven."""
        spec = self.spec
        x, y = float(pose[0]), float(pose[1])
        x0, y0 = (x, y) if self._last_xy is None else self._last_xy
        n = max(1, math.ceil(math.hypot(x - x0, y - y0) / (0.5 * spec.resolution)))
        t = np.linspace(0.0, 1.0, n + 1)
        rows, cols = spec.world_to_cell(x0 + t * (x - x0), y0 + t * (y - y0), check=False)
        ok = spec.in_bounds(rows, cols)
        self._track[rows[ok], cols[ok]] = True
        self._last_xy = (x, y)

    def _look(self, pose: np.ndarray) -> None:
        """Record the cells within ``resolve_range`` of the robot as looked at."""
        spec, r = self.spec, float(self.config.resolve_range)
        (x0, y0), res = spec.origin, spec.resolution
        c_lo, c_hi = (math.floor((pose[0] + k * r - x0) / res) for k in (-1, 1))
        r_lo, r_hi = (math.floor((pose[1] + k * r - y0) / res) for k in (-1, 1))
        h, w = spec.shape
        r_lo, c_lo, r_hi, c_hi = max(r_lo, 0), max(c_lo, 0), min(r_hi, h - 1), min(c_hi, w - 1)
        if r_lo > r_hi or c_lo > c_hi:
            return
        rows, cols = np.mgrid[r_lo:r_hi + 1, c_lo:c_hi + 1]
        xs, ys = spec.cell_to_world(rows, cols)
        near = (xs - pose[0]) ** 2 + (ys - pose[1]) ** 2 <= r * r
        self._looked[r_lo:r_hi + 1, c_lo:c_hi + 1] |= near

    def _give_up(self) -> None:
        if self._target is not None:
            self._retire(self._target)
            self.stats["blacklisted"] += 1
        self._target = None
        self._follower = None
        self._vetoes = 0

    def _retire(self, target: _Target) -> None:
        """Ignore from now on the frontier a target was for (a disc, or its whole cluster)."""
        self._blacklist.append(target.xy)
        if target.cluster is not None:
            self._ignored[target.cluster[:, 0], target.cluster[:, 1]] = True

    def _replan(self, pose: np.ndarray, grid: np.ndarray, unknown: np.ndarray) -> None:
        cfg, spec = self.config, self.spec
        self._since_plan = 0
        self._vetoes = 0
        self.stats["plans"] += 1
        start = (float(pose[0]), float(pose[1]))
        plan_map = self._plan_map(start, grid)
        front = frontier_mask(plan_map, unknown, free_threshold=cfg.free_threshold)
        clusters = frontier_clusters(front, spec, self._min_frontier)
        looks = self._look_cells(plan_map, unknown)
        found = None
        fields = list(self._fields(plan_map))
        choices = [(k, partial(self._nearest_frontier, looks=looks), False)
                   for k in range(len(fields))]
        # No frontier reachable: drive to the reachable cell nearest to one, to
        # look again from close up (through a 25° cone a doorway seen from afar
        # looks shut; close up the sonar sees through it).
        choices += [(k, self._approach_frontier, False) for k in range(len(fields))]
        if cfg.resolve_range is not None:
            # None within range either: go where the cheapest way through the
            # map's barriers to one leaves the reachable space, and look there.
            choices += [(k, self._cross_to_frontier, True) for k in range(len(fields))]
        # One wavefront from the robot per field, made when first needed and
        # shared by every pick on it (None where the robot's cell is not free).
        waves: dict[int, np.ndarray | None] = {}
        for k, pick, crossing in choices:
            fld = fields[k]
            if k not in waves:
                waves[k] = self._wavefront(fld, start)
            dist = waves[k]
            target = None if dist is None else pick(fld, dist, clusters, start)
            if target is None:
                continue
            path = astar(fld, spec, start, target[:2])
            if path is not None and len(path) >= 2:
                found = (target, shortcut(np.asarray(path, dtype=np.float64), fld), crossing)
                break
        # Nothing found: every field was tried, so each has its wavefront.
        if found is None and all(dist is None for dist in waves.values()):
            # The map closes in on the robot (blur around where it stands): no
            # plan can start here. Turn in place and look again, a bounded
            # number of times, rather than call the exploration finished.
            self._boxed_in += 1
            if self._boxed_in <= cfg.stuck_steps:
                self._follower, self.path = None, None
                return
        if found is None:
            if (self._blacklist or self._ignored.any()) and self._resets < cfg.blacklist_resets:
                # Only blacklisted frontiers are left: the map has changed since
                # they failed, so give them another chance, a bounded number of times.
                self._blacklist.clear()
                self._ignored[:] = False
                self._resets += 1
                self._replan(pose, grid, unknown)
                return
            if cfg.resolve_range is not None and self._start_spin(pose):
                # Before calling it finished, look all round from here once:
                # the last stop is often at a doorway whose jambs' blur, from
                # the few readings on the way in, still shuts it.
                return
            self.done = True
            self._follower, self.path, self._target = None, None, None
            return
        self._boxed_in = 0
        (tx, ty, cluster), path, crossing = found
        t = self._target
        if t is not None and math.hypot(tx - t.xy[0], ty - t.xy[1]) <= cfg.blacklist_radius:
            # The same place, picked again a cell or two off (the map moved):
            # it keeps its patience, or a robot stuck in front of it would
            # reset the count on every plan and never give it up.
            t.xy, t.cluster, t.crossing = (tx, ty), cluster, crossing
        else:
            self._target = _Target((tx, ty), math.hypot(tx - start[0], ty - start[1]),
                                   cluster=cluster, crossing=crossing)
        self.path = path
        if self._follower is None:
            self._follower = PathFollower(path, self.follower_config)
        else:
            self._follower.reset(path)

    def _plan_map(self, start: tuple[float, float], grid: np.ndarray) -> np.ndarray:
        """Return the map to plan on from ``start``, the robot's footprint there cleared.

        The robot stands there, so what the map says under it is blur.
        """
        cfg, spec = self.config, self.spec
        return clear_discs(grid, spec, [start], cfg.robot_radius + 0.5 * spec.resolution,
                           min(cfg.free_threshold, 0.5) - 0.05)

    def _fields(self, plan_map: np.ndarray):
        """Yield the planning fields to try: full inflation first, then the tight one.

        The cells the robot's centre has driven over are free in the tight
        field: blur beside the track (a doorway's jambs) cannot shut a way
        the robot took. Only there: the track proves room for the chassis
        driving along it, not for turning in place, which the full
        inflation promises anywhere on its paths.
        """
        yield PotentialField(plan_map, self.spec, self._field_cfg)
        tight = self.config.tight_radius
        if tight is not None and tight < self.config.robot_radius:
            yield PotentialField(plan_map, self.spec,
                                 dataclasses.replace(self._field_cfg, robot_radius=tight),
                                 passable=self._track)

    def _start_spin(self, pose: np.ndarray) -> bool:
        """Start a full turn in place, unless one was made within ``resolve_range`` of here."""
        here, r = (float(pose[0]), float(pose[1])), self.config.resolve_range
        if r is None or any(math.hypot(here[0] - x, here[1] - y) <= r for x, y in self._spun):
            return False
        self._spun.append(here)
        self._spin = _Turn(left=math.tau, heading=float(pose[2]))
        self._follower, self.path = None, None
        return True

    def _cross_to_frontier(self, fld: PotentialField, dist: np.ndarray, clusters,
                           start) -> tuple | None:
        """Return the reachable cell where the cheapest way to an unreachable frontier leaves.

        The way is measured through the map's obstacles at their price
        (:func:`planner.barrier_cost`, :func:`planner.crossing_distance`
        from every cell of the frontiers no free cell leads to, clusters
        already approached left out). Of the reachable cells on the cheapest
        way (driven plus crossing distance within a diagonal step of the
        least), the one nearest the frontier: the free side of the barrier
        the way crosses, which the robot arrives facing.
        """
        cfg, spec = self.config, self.spec
        shut = [c for c in clusters if not self._ignored[c[:, 0], c[:, 1]].all()
                and not np.isfinite(dist[c[:, 0], c[:, 1]]).any()]
        if not shut:
            return None
        cells = np.concatenate(shut)
        owner = np.repeat(np.arange(len(shut)), [len(c) for c in shut])
        through, source = crossing_distance(barrier_cost(fld, cfg.crossing_cost), spec, cells,
                                            return_sources=True)
        rr, cc = np.nonzero(np.isfinite(dist))
        xs, ys = spec.cell_to_world(rr, cc)
        keep = allowed_targets(xs, ys, start, near=cfg.reach_distance,
                               blacklist=self._blacklist, radius=cfg.blacklist_radius)
        total = np.where(keep, dist[rr, cc] + through[rr, cc], np.inf)
        if not np.isfinite(total).any():
            return None
        on_way = total <= total.min() + spec.resolution * math.sqrt(2.0)
        i = int(np.argmin(np.where(on_way, through[rr, cc], np.inf)))
        k = int(owner[source[rr[i], cc[i]]])
        return float(xs[i]), float(ys[i]), shut[k]

    def _wavefront(self, fld: PotentialField, start) -> np.ndarray | None:
        """Driven distance from ``start`` over ``fld``'s free cells; None if it is not free."""
        r0, c0 = (int(v) for v in self.spec.world_to_cell(*start, check=False))
        if not (self.spec.in_bounds(r0, c0) and fld.free[r0, c0]):
            return None
        return navigation_function(fld.free, self.spec, (r0, c0))

    def _approach_frontier(self, fld: PotentialField, dist: np.ndarray, clusters,
                           start) -> tuple | None:
        """Return the reachable cell nearest (straight line) to any unreachable frontier.

        Nearest counts the gap plus the distance driven; with
        ``resolve_range``, only cells within that range of the frontier.
        """
        cfg, spec = self.config, self.spec
        # A cluster already approached once is not approached again (it is
        # still a target if it has become reachable).
        clusters = [c for c in clusters if not self._ignored[c[:, 0], c[:, 1]].all()]
        if not clusters:
            return None
        rr, cc = np.nonzero(np.isfinite(dist))
        xs, ys = spec.cell_to_world(rr, cc)
        keep = allowed_targets(xs, ys, start, near=cfg.reach_distance,
                               blacklist=self._blacklist, radius=cfg.blacklist_radius)
        if not keep.any():
            return None
        xs, ys, d = xs[keep], ys[keep], dist[rr[keep], cc[keep]]
        # With resolve_range, only from where the look resolves something:
        # the cell nearest a frontier across the map says nothing new.
        picked = approach_cell(xs, ys, d, clusters, spec, max_gap=cfg.resolve_range)
        if picked is None:
            return None
        i, k = picked
        return float(xs[i]), float(ys[i]), clusters[k]

    def _look_cells(self, plan_map: np.ndarray, unknown: np.ndarray) -> np.ndarray | None:
        """Cells to look at unresolved barriers from, or None without ``resolve_range``.

        The known-free side of each barrier next to the unknown
        (:func:`unresolved_barriers`) not yet looked at, in stretches at least
        ``min_frontier`` long; a robot that comes within ``reach_distance``
        of a returned cell is within ``resolve_range`` of such a stretch.
        """
        cfg, spec = self.config, self.spec
        if cfg.resolve_range is None:
            return None
        room = cfg.robot_radius if cfg.tight_radius is None else min(cfg.robot_radius,
                                                                     cfg.tight_radius)
        barrier = unresolved_barriers(plan_map, unknown, spec, free_threshold=cfg.free_threshold,
                                      depth=cfg.resolve_range, room=room)
        raw = frontier_mask(plan_map, barrier, free_threshold=cfg.free_threshold) \
            & ~self._looked
        side = np.zeros(spec.shape, bool)
        for cells in frontier_clusters(raw, spec, self._min_frontier):
            side[cells[:, 0], cells[:, 1]] = True
        if not side.any():
            return side
        gap = ndimage.distance_transform_edt(~side) * spec.resolution
        return gap <= max(cfg.resolve_range - cfg.reach_distance, spec.resolution)

    def _nearest_frontier(self, fld: PotentialField, dist: np.ndarray, clusters, start, *,
                          looks: np.ndarray | None = None) -> tuple | None:
        """Return the reachable, not blacklisted frontier cell nearest along the free space.

        With ``looks`` (:meth:`_look_cells`), those cells are candidates too.
        """
        cfg, spec = self.config, self.spec
        best = None
        if looks is not None and looks.any():
            clusters = [*clusters, np.argwhere(looks)]
        for d, xs, ys in reachable_cells(clusters, dist, spec):
            keep = allowed_targets(xs, ys, start, near=cfg.reach_distance,
                                   blacklist=self._blacklist, radius=cfg.blacklist_radius)
            if not keep.any():
                continue
            i = int(np.argmin(np.where(keep, d, np.inf)))
            cand = (float(d[i]), float(xs[i]), float(ys[i]))
            if best is None or cand < best:
                best = cand
        return None if best is None else (best[1], best[2], None)
