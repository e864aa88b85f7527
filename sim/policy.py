"""An autopilot for :class:`sim.OfficeNavEnv`: potential-field planning on the live map.

This is the paper's pipeline end to end: the env fuses sonar (and SIFT
stereo) into occupancy maps; the policy plans on the *current* fused map with
the potential-field planner (``planner.plan``, local-minimum escape on),
follows the path with ``planner.PathFollower`` and replans as the map grows.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from .. import planner

__all__ = ["PotentialFieldPolicy"]

#: A frontier target closer than this (m) counts as reached: turn in place instead.
NEAR_M = 0.3
#: The fallbacks tried, in this order, when the potential-field plan fails.
FALLBACKS = ("astar_tight", "frontier")


class PotentialFieldPolicy:
    """Plan on the env's current map and follow the path: ``action = policy(obs)``.

    Every ``replan_every`` steps, on a new episode, when the path ahead passes
    closer than ``tight_factor`` × robot radius to a cell the map now calls
    occupied, or when the follower reports the
    end of a path that does not reach the goal, it plans from the robot's
    pose to the goal on ``env.unwrapped.current_map()``, trying in turn (each
    fallback can be switched off, ``fallbacks=``, to measure what it buys:
    ``python -m sonarsift.benchmarks.study_autopilot``); ``stats`` counts how
    often each made the path:

    1. ``"plan"``: :func:`planner.plan` (potential field, eqs. 13–16, random
       walks and the navigation-function fallback), which finds a route
       whenever one exists at the robot's full inflation (so no plain A* here);
    2. ``"astar_tight"``: :func:`planner.astar` with ``tight_factor`` × the
       inflation: sonar blur narrows every doorway by about a cone's width;
    3. ``"frontier"``: A* to the reachable cell nearest the goal, when the goal
       is cut off on the current map (a doorway seen from afar through a
       25° cone looks shut; close up the sonar sees through it);
    4. ``"none"``: turn in place (one way), sweeping the sonar, and try again
       next step.

    Before planning, the robot's own footprint and the goal's disk are
    marked free (the robot stands there; the goal is free by the task's
    definition): without it the planner reports ``start_blocked`` whenever
    the robot stands near a wall. Every path is shortcut by line of sight
    (:func:`planner.shortcut`, on the inflation it was planned with): a
    descent that escaped a local minimum zig-zags. The path it follows is
    set on ``env.unwrapped.planned_path`` for ``render()``.

    Under the map, a sonar guard (in the spirit of nav2's collision monitor)
    checks every command against the latest scan: each echo taken as the
    whole arc of its cone, the chassis footprint (``World.robot_footprint``)
    swept along the command for ``guard_horizon`` seconds. A command that
    would end nearer an echo than ``guard_margin`` (and nearer than the robot
    stands now) becomes a turn in place (either way) or a short back-off,
    and the policy replans on the next step. Pure pursuit cuts corners, and
    the ``"astar_tight"`` paths pass door jambs closely: without the guard
    the robot can clip a jamb or a pillar (``stats["guard"]`` counts the
    steps the guard acted on).

    Parameters
    ----------
    env : gymnasium.Env
        An :class:`sim.OfficeNavEnv`, wrapped or not.
    replan_every : int, default 10
        Steps between regular replans (≥ 1).
    planner_config : planner.PlannerConfig, optional
        Planner settings; default: ``PlannerConfig()`` (escape on) with the
        field's ``robot_radius`` set to the env's ``robot_radius``.
    follower_config : planner.FollowerConfig, optional
        Path-follower settings; default: the follower's defaults.
    lookahead : float, default 2.0
        Metres of path ahead checked for new obstacles every step.
    tight_factor : float, default 0.75
        Inflation (robot radius) factor of the ``"astar_tight"`` fallback, in
        (0, 1]; 1 turns that fallback off.
    guard_margin : float or None, default 0.03
        The sonar guard (below) keeps the chassis this far from the latest
        echoes, metres; None turns the guard off.
    guard_horizon : float, default 0.3
        Seconds of a command the guard sweeps the chassis footprint along.
    fallbacks : sequence of {"astar_tight", "frontier"}, default both
        The fallbacks tried, in the order above, when the plan fails.
    free_footprint : bool, default True
        Mark the robot's footprint and the goal's disk free before planning.

    Examples
    --------
    >>> import gymnasium as gym, sim  # doctest: +SKIP
    >>> env = gym.make("sonarsift/OfficeNav-v0", use_sift=False)  # doctest: +SKIP
    >>> policy = sim.PotentialFieldPolicy(env)  # doctest: +SKIP
    >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
    >>> obs, reward, terminated, truncated, info = env.step(policy(obs))  # doctest: +SKIP
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        replan_every: int = 10,
        planner_config: planner.PlannerConfig | None = None,
        follower_config: planner.FollowerConfig | None = None,
        lookahead: float = 2.0,
        tight_factor: float = 0.75,
        guard_margin: float | None = 0.03,
        guard_horizon: float = 0.3,
        fallbacks: Sequence[str] = FALLBACKS,
        free_footprint: bool = True,
    ) -> None:
        base = env.unwrapped
        for attr in ("current_map", "map_spec", "pose", "goal", "speed_limits", "episode",
                     "robot_radius"):
            if not hasattr(base, attr):
                raise ValueError(
                    f"PotentialFieldPolicy needs a sim.OfficeNavEnv, got {type(base).__name__}"
                )
        if isinstance(replan_every, bool) or not isinstance(replan_every, int | np.integer) \
                or replan_every < 1:
            raise ValueError(f"replan_every must be an integer >= 1, got {replan_every!r}")
        if not (math.isfinite(lookahead) and lookahead >= 0):
            raise ValueError(f"lookahead must be >= 0, got {lookahead!r}")
        self.env = base
        self.replan_every = int(replan_every)
        if planner_config is None:
            # Inflate by the env's robot radius (the chassis' circumscribed
            # circle), so that turning in place on a planned path is safe.
            planner_config = planner.PlannerConfig(
                field=planner.FieldConfig(robot_radius=float(base.robot_radius)))
        self.config = planner_config
        self.follower_config = follower_config
        self.lookahead = float(lookahead)
        if not (math.isfinite(tight_factor) and 0.0 < tight_factor <= 1.0):
            raise ValueError(f"tight_factor must be in (0, 1], got {tight_factor!r}")
        self.tight_factor = float(tight_factor)
        if guard_margin is not None and not (math.isfinite(guard_margin) and guard_margin >= 0):
            raise ValueError(f"guard_margin must be >= 0 or None, got {guard_margin!r}")
        if not (math.isfinite(guard_horizon) and guard_horizon > 0):
            raise ValueError(f"guard_horizon must be > 0, got {guard_horizon!r}")
        self.guard_margin = None if guard_margin is None else float(guard_margin)
        self.guard_horizon = float(guard_horizon)
        unknown = [f for f in fallbacks if f not in FALLBACKS]
        if isinstance(fallbacks, str) or unknown:
            raise ValueError(f"fallbacks must be a subset of {FALLBACKS}, got {fallbacks!r}")
        self.fallbacks = tuple(f for f in FALLBACKS if f in fallbacks)
        self.free_footprint = bool(free_footprint)
        #: The sonar guard (None: off, or not built yet: it needs the env's world).
        self.guard: planner.SafetyGuard | None = None
        self._episode = -1
        self._since_plan = 0
        self._follower: planner.PathFollower | None = None
        self._path: np.ndarray | None = None
        #: How the current path was made: "plan", "astar_tight", "frontier" or "none".
        self.source = "none"
        #: Counters over the policy's life: plans made by each method, failures,
        #: and "guard": steps on which the sonar guard changed the command.
        self.stats = {"plan": 0, "astar_tight": 0, "frontier": 0, "none": 0, "guard": 0}

    @property
    def path(self) -> np.ndarray | None:
        """The path being followed ((N, 2) world metres) or None."""
        return None if self._path is None else self._path.copy()

    def reset(self) -> None:
        """Forget the current path (called automatically on a new episode)."""
        self._follower = None
        self._path = None
        self._since_plan = 0
        self.source = "none"
        self.env.planned_path = None

    def __call__(self, obs=None) -> np.ndarray:
        """Return the action in [-1, 1]² for the env's current state (``obs`` is unused)."""
        env = self.env
        if env.episode != self._episode:
            self._episode = env.episode
            self.reset()
        pose = env.pose()
        self._since_plan += 1
        if (
            self._follower is None
            or self._since_plan >= self.replan_every
            or self._blocked(pose)
            or self._follower.reached
        ):
            self._replan(pose)
        v_max, w_max = env.speed_limits
        if self._follower is None:
            v, omega = 0.0, w_max
        else:
            v, omega = self._follower.command(pose)
        guarded = self.guard_command(pose, v, omega)
        if guarded is not None:
            v, omega = guarded
            self.stats["guard"] += 1
            self._since_plan = self.replan_every  # the map has the close echo now: replan
        return np.clip(np.array([v / v_max, omega / w_max], dtype=np.float32), -1.0, 1.0)

    # ------------------------------------------------------------ internals

    def _replan(self, pose: np.ndarray) -> None:
        env = self.env
        spec = env.map_spec
        start = (float(pose[0]), float(pose[1]))
        goal = tuple(float(g) for g in env.goal)
        grid = self._planning_map(start, goal)
        self._since_plan = 0
        path = None
        source = "none"
        field_cfg = self.config.field
        try:
            fld = planner.PotentialField(grid, spec, field_cfg)
            result = planner.plan(grid, spec, start, goal, self.config, field=fld)
        except ValueError:
            fld, result = None, None
        if result is not None and result.reached and len(result.path) >= 2:
            path, source = np.asarray(result.path, dtype=np.float64), "plan"
        elif fld is not None:
            # No plain A* on the same inflation: plan()'s navigation-function
            # fallback already finds a route whenever one exists on this map.
            if self.tight_factor < 1.0 and "astar_tight" in self.fallbacks:
                # Less inflation: sonar blur narrows every doorway by about
                # the cone's width; the follower still keeps to the middle.
                tight_cfg = dataclasses.replace(
                    field_cfg, robot_radius=self.tight_factor * field_cfg.robot_radius)
                tight = planner.PotentialField(grid, spec, tight_cfg)
                found = planner.astar(tight, spec, start, goal)
                if found is not None and len(found) >= 2:
                    path, source, fld = np.asarray(found, dtype=np.float64), "astar_tight", tight
            if path is None and "frontier" in self.fallbacks:
                # The goal is cut off on the current map: a doorway seen from
                # afar through a 25° cone looks shut. Go to the reachable cell
                # nearest the goal; close up, the sonar sees through the door.
                target = planner.nearest_reachable(fld.free, spec, start, goal,
                                                   min_distance=NEAR_M)
                if target is not None:
                    found = planner.astar(fld, spec, start, target)
                    if found is not None and len(found) >= 2:
                        path, source = np.asarray(found, dtype=np.float64), "frontier"
        if path is not None and fld is not None:
            # A descent that escaped local minima zig-zags and doubles back; a
            # follower with a look-ahead would turn to and fro along it.
            path = planner.shortcut(path, fld)
        self.stats[source] += 1
        self.source = source
        self._path = path
        env.planned_path = None if path is None else path.copy()
        if path is None:
            self._follower = None
        elif self._follower is None:
            self._follower = planner.PathFollower(path, self.follower_config)
        else:
            self._follower.reset(path)

    def _planning_map(self, start, goal) -> np.ndarray:
        """Return the current map with the robot's footprint and the goal's disk marked free.

        The robot stands where it is, so nothing lies within its radius: cells
        there that the map calls occupied are sonar blur (a 25° cone smears an
        echo across its width). The goal is free by the task's definition.
        Without this the planner reports ``start_blocked`` whenever the robot
        stands near a wall, a doorway above all.
        """
        env = self.env
        spec = env.map_spec
        grid = env.current_map()
        if not self.free_footprint:
            return np.array(grid, dtype=np.float32, copy=True)
        radius = float(self.config.field.robot_radius) + 0.5 * spec.resolution
        threshold = float(self.config.field.obstacle_threshold)
        return planner.clear_discs(grid, spec, (start, goal), radius,
                                   min(0.5, threshold) - 0.1)

    def _blocked(self, pose: np.ndarray) -> bool:
        """Whether the path ahead (``lookahead`` metres) passes too close to an occupied cell."""
        if self._path is None or self.lookahead == 0:
            return False
        env = self.env
        spec = env.map_spec
        grid = env.current_map()
        path = self._path
        # Only the part of the path ahead of the robot's nearest point.
        i0 = int(np.argmin(np.hypot(path[:, 0] - pose[0], path[:, 1] - pose[1])))
        ahead = path[i0:]
        seg = np.hypot(np.diff(ahead[:, 0]), np.diff(ahead[:, 1]))
        keep = np.concatenate([[0.0], np.cumsum(seg)]) <= self.lookahead
        ahead = ahead[keep]
        if len(ahead) < 2:
            return False
        # Sample at half-cell spacing so no cell on the way is skipped.
        seg = np.hypot(np.diff(ahead[:, 0]), np.diff(ahead[:, 1]))
        s = np.concatenate([[0.0], np.cumsum(seg)])
        t = np.arange(0.0, s[-1], spec.resolution / 2.0)
        xs = np.interp(t, s, ahead[:, 0])
        ys = np.interp(t, s, ahead[:, 1])
        rows, cols = spec.world_to_cell(xs, ys, check=False)
        inside = spec.in_bounds(rows, cols)
        threshold = float(self.config.field.obstacle_threshold)
        # Blocked when a cell now mapped occupied lies closer to the path than
        # the tight inflation (``tight_factor`` × robot radius) that any path of
        # ours keeps at planning time: an obstacle beside the path (a door
        # frame the sonar has only just resolved) matters as much as one on it.
        obstacles = grid >= threshold
        if not obstacles.any():
            return False
        clearance = planner.clearance_grid(obstacles, spec)
        need = self.tight_factor * float(self.config.field.robot_radius)
        return bool(np.any(clearance[rows[inside], cols[inside]] < need))

    def guard_command(self, pose, v: float, omega: float) -> tuple[float, float] | None:
        """Return the sonar guard's replacement for ``(v, ω)``, or None when it stands.

        The latest scan's echo arcs and the mapped obstacles within 1 m
        (:func:`planner.occupied_points_near`; the sonar is blind within its
        minimum range, e.g. to a door jamb at the chassis' corner) against the
        chassis footprint (``World.robot_footprint``) swept along the command:
        :class:`planner.SafetyGuard`.
        """
        if self.guard_margin is None:
            return None
        env = self.env
        if self.guard is None:
            if env.world is None:
                return None
            self.guard = planner.SafetyGuard(
                env.world.robot_footprint,
                planner.GuardConfig(margin=self.guard_margin, horizon=self.guard_horizon))
        spec = env.map_spec
        echoes = planner.echo_arc_points(env.last_scan)
        cells = None
        if spec is not None:
            cells = planner.occupied_points_near(
                env.current_map(), spec, pose, radius=1.0,
                threshold=float(self.config.field.obstacle_threshold), box=self.guard.box)
        if echoes is None and cells is None:
            return None
        half = 0.5 * spec.resolution if spec is not None else 0.0
        return self.guard.filter(pose, v, omega, speed_limits=env.speed_limits,
                                 points=[(echoes, 0.0), (cells, half)])
