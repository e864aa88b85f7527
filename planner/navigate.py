"""Drive to a goal on a live map: plan, follow, replan, and get out of dead ends.

The closed-loop counterpart of planning once on a finished map. Every step
:class:`GoalNavigator` returns a velocity command for the robot's pose on the
current map. It (re)plans on a new goal, every ``replan_every`` steps, when the
path ahead now passes closer than the tight inflation to a mapped obstacle,
when the path's end is reached short of the goal, and when the safety guard
has vetoed ``stuck_steps`` commands in a row (so creeping and backing off
never go on for ever). Each plan tries in turn:

1. ``"plan"``: :func:`planner.plan` (potential field with escapes, smoothed)
   at the full inflation;
2. ``"astar_tight"``: A* at the tight inflation (sonar blur narrows every
   doorway by about a cone's width);
3. ``"frontier"``: when the goal is cut off on the current map, the map is
   wrong or incomplete somewhere between. Distances to the goal are then
   measured through the map's obstacles, each cell at a price that grows
   with its evidence (``crossing_cost``), so the cheapest way crosses where
   a barrier is least certain, not where the goal is nearest in a straight
   line (often behind a solid wall). Drive to the reachable cell nearest the
   goal that way while it brings the goal nearer; else to the reachable
   frontier (known-free cell next to an unknown one) that minimises the
   distance driven to it plus its distance to the goal; failing that, to the
   reachable cell nearest to such a frontier, to look again from close up.
   Frontiers given up on are blacklisted (a bounded number of times), so a
   dead end is left rather than revisited;
4. ``"none"``: turn in place, sweeping the sonar, and plan again next step.

Before planning, the robot's own footprint and the goal's disc are marked
free (the robot stands there; the goal is free by the task's definition). A
cell is unknown when its value is within ``FieldConfig.unknown_band`` of ½
(unobserved cells of the Bayes and pignistic maps are ½), unless the caller
passes its own unknown mask. Only the map, the pose and the latest scan
steer: nothing here sees a ground truth.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import KW_ONLY, dataclass

import numpy as np

from ..fusion.types import GridSpec, SonarScan
from .descent import PlannerConfig, plan, shortcut
from .explore import (
    TargetRules,
    _check_length,
    allowed_targets,
    approach_cell,
    frontier_clusters,
    frontier_mask,
)
from .field import FieldConfig, PotentialField
from .follower import FollowerConfig, PathFollower
from .freespace import clear_discs, clearance_grid
from .grid import astar, barrier_cost, crossing_distance, navigation_function
from .guard import GuardConfig, SafetyGuard, footprint_reach
from .probe import BarrierProbe, probe_path

__all__ = ["FALLBACKS", "GoalNavigator", "NavigatorConfig"]

#: The fallbacks tried, in this order, when the potential-field plan fails.
FALLBACKS = ("astar_tight", "frontier")


@dataclass(frozen=True)
class NavigatorConfig(TargetRules):
    """Settings of :class:`GoalNavigator`.

    Besides the fields below, the keyword-only :class:`~planner.explore.TargetRules`
    (``replan_every``, ``patience``, ``progress``, ``stuck_steps``,
    ``blacklist_radius``, ``blacklist_resets``; the last with its own default
    here, 3: a navigator has a goal to reach rather than a map to finish).

    Parameters
    ----------
    planner : PlannerConfig
        Settings of the potential-field plan; its ``field.robot_radius`` is the
        full inflation.
    tight_factor : float, default 0.75
        The tight inflation is this factor × the full one, in (0, 1].
    lookahead : float, default 2.0
        Metres of path ahead checked for new obstacles every step (≥ 0).
    fallbacks : sequence of {"astar_tight", "frontier"}, default both
    free_footprint : bool, default True
        Mark the robot's footprint and the goal's disc free before planning.
    near : float, default 0.3
        A frontier target closer than this (m) counts as reached.
    crossing_cost : float, default 20.0
        When the goal is cut off on the map, the distance to it is measured
        through the mapped obstacles with each metre of a cell of log-odds
        ℓ > 0 costing ``1 + crossing_cost·ℓ`` metres
        (:func:`planner.crossing_distance`): a doorway that blur has closed
        (ℓ about 1) is worth a detour of tens of metres, a wall seen at the
        map's clamp (ℓ about 3.5) some four times more, so the robot looks
        first where the map's evidence for a barrier is weakest (≥ 0; 0: every
        obstacle costs as free space does, the straight-line choice).
    probe_range : float, optional
        With a value (m, > 0) and a guard (``footprint``): a robot that
        reached a frontier target while the goal is cut off, and whose
        cheapest priced way to the goal meets its first barrier within this
        distance, drives through that barrier at the guard's creep speed
        (:func:`planner.probe_path`, :class:`planner.BarrierProbe`), the
        guard, which reads the echoes, the only check; once per
        ``probe_range`` of barrier. The exploring survey's
        ``ExploreConfig.probe`` for a goal. Default None: never.
    """

    planner: PlannerConfig = dataclasses.field(default_factory=PlannerConfig)
    tight_factor: float = 0.75
    # Keyword-only from here: a positional call beyond the fields above fails
    # loudly instead of filling the wrong one.
    _: KW_ONLY
    lookahead: float = 2.0
    fallbacks: Sequence[str] = FALLBACKS
    free_footprint: bool = True
    near: float = 0.3
    crossing_cost: float = 20.0
    blacklist_resets: int = 3
    probe_range: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.planner, PlannerConfig):
            raise ValueError(f"NavigatorConfig.planner must be a PlannerConfig, "
                             f"got {type(self.planner).__name__}")
        if not (math.isfinite(self.tight_factor) and 0.0 < self.tight_factor <= 1.0):
            raise ValueError(f"NavigatorConfig.tight_factor must be in (0, 1], "
                             f"got {self.tight_factor!r}")
        for name in ("lookahead", "near", "crossing_cost"):
            _check_length("NavigatorConfig", name, getattr(self, name))
        if self.probe_range is not None:
            _check_length("NavigatorConfig", "probe_range", self.probe_range)
            if self.probe_range <= 0:
                raise ValueError(f"NavigatorConfig.probe_range must be None or > 0, "
                                 f"got {self.probe_range!r}")
        bad = [f for f in self.fallbacks if f not in FALLBACKS]
        if isinstance(self.fallbacks, str) or bad:
            raise ValueError(f"fallbacks must be a subset of {FALLBACKS}, got {self.fallbacks!r}")
        object.__setattr__(self, "fallbacks", tuple(f for f in FALLBACKS if f in self.fallbacks))


class GoalNavigator:
    """Closed-loop navigation to a goal on a live map (see the module docstring).

    Parameters
    ----------
    spec : GridSpec
        Geometry of the maps it will be given.
    config : NavigatorConfig, optional
    footprint : (x_min, x_max, y_min, y_max), optional
        The chassis box in the base frame; None turns the safety guard off.
    guard_config : GuardConfig, optional
    follower_config : FollowerConfig, optional
    """

    def __init__(self, spec: GridSpec, config: NavigatorConfig | None = None, *,
                 footprint=None, guard_config: GuardConfig | None = None,
                 follower_config: FollowerConfig | None = None) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"spec must be a GridSpec, got {type(spec).__name__}")
        self.spec = spec
        self.config = config if config is not None else NavigatorConfig()
        self.guard = None if footprint is None else SafetyGuard(footprint, guard_config)
        self.follower_config = follower_config
        #: How the current path was made: "plan", "astar_tight", "frontier", "probe" or "none".
        self.source = "none"
        #: Counters: paths made by each method, guard vetoes, targets given up,
        #: drives through a barrier.
        self.stats = {"plan": 0, "astar_tight": 0, "frontier": 0, "none": 0, "guard": 0,
                      "given_up": 0, "probes": 0}
        self.reset()

    def reset(self) -> None:
        """Forget the path, the targets and the blacklist (a new task)."""
        self.path: np.ndarray | None = None
        self._follower: PathFollower | None = None
        self._goal: tuple[float, float] | None = None
        self._since_plan = 0
        self._vetoes = 0
        self._frontier: tuple[float, float] | None = None
        self._frontier_best = math.inf
        self._frontier_since = 0
        self._blacklist: list[tuple[float, float]] = []
        self._resets = 0
        # The last field's distances to the goal (one Dijkstra per field and goal).
        self._to_goal_cache: tuple[PotentialField, np.ndarray] | None = None
        self.source = "none"
        # A frontier target reached this step, the drive through a barrier
        # under way, and where barriers were driven into.
        self._arrived = False
        self._probe: BarrierProbe | None = None
        self._probed: list[tuple[float, float]] = []
        if self.guard is not None:
            self.guard.reset()

    @property
    def field_config(self) -> FieldConfig:
        """The full-inflation field settings."""
        return self.config.planner.field

    # -------------------------------------------------------------- stepping

    def command(self, pose, grid: np.ndarray, goal, *, speed_limits: tuple[float, float],
                scan: SonarScan | None = None,
                unknown: np.ndarray | None = None,
                low_grid: np.ndarray | None = None) -> tuple[float, float]:
        """Return ``(v, ω)`` for the robot at ``pose`` driving to ``goal`` on ``grid``.

        Parameters
        ----------
        pose : (x, y, θ)
        grid : (H, W) array
            The live map, high = occupied.
        goal : (x, y)
        speed_limits : (v_max, w_max)
        scan : SonarScan, optional
            The latest scan, for the safety guard.
        unknown : (H, W) bool, optional
            Cells whose state is unknown; default: within the field's
            ``unknown_band`` of ½.
        low_grid : (H, W) array, optional
            Obstacles under the sonar ring (high = occupied), for the safety
            guard (:meth:`planner.SafetyGuard.check`).
        """
        pose = np.asarray(pose, dtype=np.float64)
        goal = (float(goal[0]), float(goal[1]))
        if goal != self._goal:
            self.reset()
            self._goal = goal
        self._since_plan += 1
        self._track_frontier(pose)
        if self._arrived:
            self._arrived = False
            self._start_probe(pose, grid, speed_limits)
        if self._probe is not None:
            cmd = self._probe.command(pose)
            if cmd is not None:
                return self._guarded(pose, *cmd, grid, speed_limits, scan, low_grid)
            self._probe, self._follower = None, None     # through, or held: plan again
        if (self._follower is None or self._since_plan >= self.config.replan_every
                or self._follower.reached or self._vetoes >= self.config.stuck_steps
                or self._blocked(pose, grid)):
            # After a run of vetoes, a new plan from where the robot stands;
            # a frontier target stays until ``patience`` gives it up.
            self._replan(pose, grid, unknown)
        if self._follower is None:
            v, omega = 0.0, speed_limits[1]
        else:
            v, omega = self._follower.command(pose)
        return self._guarded(pose, v, omega, grid, speed_limits, scan, low_grid)

    def _guarded(self, pose, v, omega, grid, speed_limits, scan, low_grid) -> tuple[float, float]:
        """Return ``(v, ω)`` after the safety guard, counting its vetoes."""
        vetoed = self.guard_command(pose, v, omega, grid, speed_limits=speed_limits, scan=scan,
                                    low_grid=low_grid)
        if vetoed is not None:
            v, omega = vetoed
            self._vetoes += 1
            self.stats["guard"] += 1
            # The map has the close echo now: plan again next step.
            self._since_plan = self.config.replan_every
        else:
            self._vetoes = 0
        return float(v), float(omega)

    def _start_probe(self, pose, grid, speed_limits) -> None:
        """Start driving through the barrier the priced way to the goal meets, if it is near.

        See ``NavigatorConfig.probe_range``: the way is :func:`planner.probe_path`
        on the tight field, from the robot's cell to the goal's.
        """
        cfg, spec, full = self.config, self.spec, self.field_config
        if cfg.probe_range is None or self.guard is None or self._goal is None:
            return
        start = (float(pose[0]), float(pose[1]))
        pmap = self.planning_map(grid, start, self._goal)
        tight = self._tight_field(pmap)
        g = spec.world_to_cell(*self._goal, check=False)
        if not spec.in_bounds(*g):
            return
        lever = footprint_reach(self.guard.box)
        got = probe_path(tight, spec, start, np.array([[int(g[0]), int(g[1])]]),
                         crossing_cost=cfg.crossing_cost, room=float(full.robot_radius),
                         within=cfg.probe_range, past=lever + spec.resolution)
        if got is None:
            return
        path, entry = got
        if any(math.hypot(entry[0] - x, entry[1] - y) <= cfg.probe_range
               for x, y in self._probed):
            return
        speed = float(speed_limits[0]) * self.guard.config.creep_fraction
        self._probe = BarrierProbe(path, speed=speed, progress=cfg.progress,
                                   patience=cfg.patience, follower_config=self.follower_config)
        self._probed.append(entry)
        self.path, self.source = path, "probe"
        self.stats["probes"] += 1

    def guard_command(self, pose, v: float, omega: float, grid: np.ndarray, *,
                      speed_limits: tuple[float, float],
                      scan: SonarScan | None = None,
                      low_grid: np.ndarray | None = None) -> tuple[float, float] | None:
        """Return the safety guard's replacement for ``(v, ω)``, or None when it stands.

        The scan's echo arcs (and the map's occupied cells near the chassis
        when the guard's ``map_zone`` is set) against the footprint swept along
        the command (:class:`planner.SafetyGuard`), and ``low_grid``'s
        obstacles under the sonar ring.
        """
        if self.guard is None:
            return None
        return self.guard.check(pose, v, omega, speed_limits=speed_limits, scan=scan,
                                grid=grid, spec=self.spec,
                                threshold=float(self.field_config.obstacle_threshold),
                                low_grid=low_grid)

    # -------------------------------------------------------------- planning

    def planning_map(self, grid: np.ndarray, start, goal) -> np.ndarray:
        """``grid`` with the robot's footprint and the goal's disc marked free (a copy)."""
        if not self.config.free_footprint:
            return np.array(grid, dtype=np.float32, copy=True)
        fc = self.field_config
        radius = float(fc.robot_radius) + 0.5 * self.spec.resolution
        return clear_discs(grid, self.spec, (start, goal), radius,
                           min(0.5, float(fc.obstacle_threshold)) - 0.1)

    def _replan(self, pose, grid, unknown) -> None:
        spec, cfg = self.spec, self.config
        start = (float(pose[0]), float(pose[1]))
        goal = self._goal
        pmap = self.planning_map(grid, start, goal)
        self._since_plan = 0
        self._vetoes = 0
        path, source, fld = None, "none", None
        full = self.field_config
        try:
            fld = PotentialField(pmap, spec, full)
            result = plan(pmap, spec, start, goal, cfg.planner, field=fld)
        except ValueError:
            fld, result = None, None
        if result is not None and result.reached and len(result.path) >= 2:
            path, source = np.asarray(result.path, dtype=np.float64), "plan"
            if np.hypot(*(path[-1] - goal)) > 0:
                # The descent stops within its tolerance of the goal; the goal's
                # disc is free, so end the path on the goal itself (else the
                # follower's own tolerance adds to it and the robot stops short).
                path = np.vstack([path, goal])
        tight = None
        if path is None and fld is not None:
            if cfg.tight_factor < 1.0:
                tight = self._tight_field(pmap)
            if "astar_tight" in cfg.fallbacks and tight is not None:
                found = astar(tight, spec, start, goal)
                if found is not None and len(found) >= 2:
                    path, source, fld = np.asarray(found, dtype=np.float64), "astar_tight", tight
            if path is None and "frontier" in cfg.fallbacks:
                got = self._frontier_path(pmap, unknown, start, [fld, *([tight] if tight else [])])
                if got is not None:
                    path, fld = got
                    source = "frontier"
        if path is not None and fld is not None and source != "plan":
            path = shortcut(path, fld)
        self.stats[source] += 1
        self.source = source
        self.path = path
        if source != "frontier":
            self._frontier = None
        if path is None:
            self._follower = None
        elif self._follower is None:
            self._follower = PathFollower(path, self.follower_config)
        else:
            self._follower.reset(path)

    def _tight_field(self, pmap: np.ndarray) -> PotentialField:
        """Return the field at the tight inflation, ``tight_factor`` × the full one."""
        full = self.field_config
        return PotentialField(pmap, self.spec, dataclasses.replace(
            full, robot_radius=self.config.tight_factor * full.robot_radius))

    def _blocked(self, pose, grid) -> bool:
        """Whether the path ahead passes nearer than the tight inflation to an obstacle.

        Checks ``lookahead`` metres of the path from the robot's nearest point
        against the cells the map now calls occupied.
        """
        if self.path is None or self.config.lookahead == 0:
            return False
        spec, path = self.spec, self.path
        i0 = int(np.argmin(np.hypot(path[:, 0] - pose[0], path[:, 1] - pose[1])))
        ahead = path[i0:]
        seg = np.hypot(np.diff(ahead[:, 0]), np.diff(ahead[:, 1]))
        ahead = ahead[np.concatenate([[0.0], np.cumsum(seg)]) <= self.config.lookahead]
        if len(ahead) < 2:
            return False
        seg = np.hypot(np.diff(ahead[:, 0]), np.diff(ahead[:, 1]))
        s = np.concatenate([[0.0], np.cumsum(seg)])
        t = np.arange(0.0, s[-1], spec.resolution / 2.0)
        rows, cols = spec.world_to_cell(np.interp(t, s, ahead[:, 0]),
                                        np.interp(t, s, ahead[:, 1]), check=False)
        inside = spec.in_bounds(rows, cols)
        obstacles = np.asarray(grid) >= float(self.field_config.obstacle_threshold)
        if not obstacles.any():
            return False
        need = self.config.tight_factor * float(self.field_config.robot_radius)
        return bool(np.any(clearance_grid(obstacles, spec)[rows[inside], cols[inside]] < need))

    # -------------------------------------------------------------- frontiers

    def _unknown(self, grid, unknown) -> np.ndarray:
        if unknown is not None:
            return np.asarray(unknown, dtype=bool)
        fc = self.field_config
        g = np.asarray(grid)
        return (np.abs(g - 0.5) <= fc.unknown_band) & (g < fc.obstacle_threshold)

    def _frontier_path(self, pmap, unknown, start, fields):
        """Return a path to the frontier that best brings the goal nearer, or None."""
        spec, cfg = self.spec, self.config
        unk = self._unknown(pmap, unknown)
        front = frontier_mask(pmap, unk, free_threshold=0.5 - self.field_config.unknown_band)
        clusters = frontier_clusters(front, spec, 2.0 * cfg.tight_factor
                                     * float(self.field_config.robot_radius))
        for _ in range(cfg.blacklist_resets + 1):
            for fld in fields:
                target = self._pick_frontier(fld, clusters, start)
                if target is None:
                    continue
                found = astar(fld, spec, start, target)
                if found is not None and len(found) >= 2:
                    old = self._frontier
                    if old is None or math.hypot(target[0] - old[0], target[1] - old[1]) \
                            > cfg.blacklist_radius:
                        self._frontier_best = math.hypot(target[0] - start[0],
                                                         target[1] - start[1])
                        self._frontier_since = 0
                    # A target picked again a cell or two off keeps its patience.
                    self._frontier = target
                    return np.asarray(found, dtype=np.float64), fld
            if not self._blacklist:
                return None
            self._blacklist.clear()  # the map has changed since they failed
            self._resets += 1
        return None

    def _pick_frontier(self, fld: PotentialField, clusters, start):
        """Return where to go when the goal is cut off on the current map.

        Distances to the goal are taken through the map's obstacles at their
        price (:meth:`_to_goal`). First the reachable cell nearest the goal
        that way, while it brings the goal nearer; else the reachable
        frontier cell with the least driven distance plus distance to the
        goal; else the reachable cell nearest to a frontier (to look again
        from close up), weighed the same way.
        """
        spec = self.spec
        r0, c0 = (int(v) for v in spec.world_to_cell(*start, check=False))
        if not (spec.in_bounds(r0, c0) and fld.free[r0, c0]):
            return None
        dist = navigation_function(fld.free, spec, (r0, c0))
        to_goal = self._to_goal(fld)
        # First the reachable cell nearest the goal, as long as it brings the
        # goal nearer: close up, the sonar sees through a doorway that looks
        # shut from afar. Once reached it is blacklisted, so the robot never parks.
        rr, cc = np.nonzero(np.isfinite(dist))
        xs, ys = spec.cell_to_world(rr, cc)
        keep = self._allowed(xs, ys, start)
        if keep.any():
            g = np.where(keep, to_goal[rr, cc], np.inf)
            i = int(np.argmin(g))
            if g[i] < to_goal[r0, c0] - self.config.near:
                return float(xs[i]), float(ys[i])
        # Then the frontier that best brings the goal nearer.
        best = None
        for cells in clusters:
            d = dist[cells[:, 0], cells[:, 1]]
            cost = d + to_goal[cells[:, 0], cells[:, 1]]
            fx, fy = spec.cell_to_world(cells[:, 0], cells[:, 1])
            cost[~(np.isfinite(d) & self._allowed(fx, fy, start))] = np.inf
            i = int(np.argmin(cost))
            if np.isfinite(cost[i]) and (best is None or cost[i] < best[0]):
                best = (float(cost[i]), float(fx[i]), float(fy[i]))
        if best is not None:
            return best[1], best[2]
        if not clusters or not keep.any():
            return None
        xs, ys, d = xs[keep], ys[keep], dist[rr[keep], cc[keep]]
        i, _ = approach_cell(xs, ys, d, clusters, spec, goal=self._goal)
        return float(xs[i]), float(ys[i])

    def _to_goal(self, fld: PotentialField) -> np.ndarray:
        """Distance (m) from every cell to the goal, mapped obstacles crossed at their price.

        The field's free cells cost 1; the rest ``1 + crossing_cost·ℓ⁺``,
        with ℓ⁺ the cell's positive log-odds (:attr:`NavigatorConfig.crossing_cost`).
        """
        cached = self._to_goal_cache
        if cached is not None and cached[0] is fld:
            return cached[1]
        spec = self.spec
        cost = barrier_cost(fld, self.config.crossing_cost)
        g = tuple(int(v) for v in spec.world_to_cell(*self._goal, check=False))
        if not spec.in_bounds(*g):
            g = (int(np.clip(g[0], 0, spec.shape[0] - 1)), int(np.clip(g[1], 0, spec.shape[1] - 1)))
        out = crossing_distance(cost, spec, g)
        self._to_goal_cache = (fld, out)
        return out

    def _allowed(self, xs, ys, start) -> np.ndarray:
        return allowed_targets(xs, ys, start, near=self.config.near, blacklist=self._blacklist,
                               radius=self.config.blacklist_radius)

    def _track_frontier(self, pose) -> None:
        if self._frontier is None:
            return
        d = math.hypot(self._frontier[0] - pose[0], self._frontier[1] - pose[1])
        if d < self._frontier_best - self.config.progress:
            self._frontier_best, self._frontier_since = d, 0
        else:
            self._frontier_since += 1
        if d < self.config.near or self._frontier_since >= self.config.patience:
            # Reached (look from here) or no progress: do not come back to it.
            self._arrived = d < self.config.near
            self._blacklist.append(self._frontier)
            self._frontier = None
            self._follower = None
            if self._frontier_since >= self.config.patience:
                self.stats["given_up"] += 1
