"""An autopilot for :class:`sim.OfficeNavEnv`: potential-field planning on the live map.

This is the paper's pipeline end to end: the env fuses sonar (and SIFT
stereo) into occupancy maps; the policy plans on the *current* fused map with
the potential-field planner (``planner.plan``, local-minimum escape on),
follows the path with ``planner.PathFollower`` and replans as the map grows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from .. import planner

__all__ = ["PotentialFieldPolicy"]

#: The fallbacks tried, in this order, when the potential-field plan fails.
FALLBACKS = planner.FALLBACKS


class PotentialFieldPolicy:
    """Plan on the env's current map and follow the path: ``action = policy(obs)``.

    A thin adapter: a :class:`planner.GoalNavigator` does the work on what the
    env exposes publicly (``pose()``, ``current_map()``, ``goal``,
    ``last_scan``, ``speed_limits``, ``world.robot_footprint``). It replans
    every ``replan_every`` steps, on a new episode, when the path ahead comes
    within the tight inflation of a newly mapped obstacle, at the end of a
    path short of the goal, and after ``stuck_steps`` guard vetoes in a row;
    each plan tries the potential field (``planner.plan``, escapes on,
    smoothed), then A* at ``tight_factor`` × the inflation, then, when the
    goal is cut off on the current map, the frontier that best reduces the
    distance to the goal (a doorway seen from afar through a 25° cone looks
    shut; close up the sonar sees through it), with a blacklist so that a dead
    end is left rather than revisited; with nothing to drive to, it turns in
    place, sweeping the sonar. Each fallback can be switched off
    (``fallbacks=``) to measure what it buys
    (``python -m sonarsift.benchmarks.study_autopilot``).

    Under the map, a sonar guard (:class:`planner.SafetyGuard`, in the spirit
    of nav2's collision monitor) checks every command against the latest
    scan's echo arcs (the map's obstacles are the planner's), with the chassis
    footprint swept along the command for ``guard_horizon`` seconds. The path
    followed is set on ``env.unwrapped.planned_path`` for ``render()``.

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
        Path-follower settings; default: the follower's defaults with the
        env's speed limits (``env.speed_limits``, the robot's top speed and
        turn rate) as ``max_v`` and ``max_omega``. The follower's own 0.5 m/s
        default is two thirds of the built-in robot's top speed, and drives
        that run through a maze and back ran out of their 500 steps.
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
        Mark the robot's footprint and the goal's disc free before planning.
    crossing_cost : float, default 20.0
        Price of crossing the map's obstacles when the goal is cut off
        (:attr:`planner.NavigatorConfig.crossing_cost`; 0: straight-line
        distances to the goal).

    Raises
    ------
    ValueError
        For an env that is not an :class:`sim.OfficeNavEnv` or a bad setting.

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
        crossing_cost: float = 20.0,
    ) -> None:
        base = env.unwrapped
        for attr in ("current_map", "map_spec", "pose", "goal", "speed_limits", "episode",
                     "robot_radius"):
            if not hasattr(base, attr):
                raise ValueError(
                    f"PotentialFieldPolicy needs a sim.OfficeNavEnv, got {type(base).__name__}"
                )
        if guard_margin is not None and not (math.isfinite(guard_margin) and guard_margin >= 0):
            raise ValueError(f"guard_margin must be >= 0 or None, got {guard_margin!r}")
        if not (math.isfinite(guard_horizon) and guard_horizon > 0):
            raise ValueError(f"guard_horizon must be > 0, got {guard_horizon!r}")
        self.env = base
        if planner_config is None:
            # Inflate by the env's robot radius (the chassis' circumscribed
            # circle), so that turning in place on a planned path is safe.
            planner_config = planner.PlannerConfig(
                field=planner.FieldConfig(robot_radius=float(base.robot_radius)))
        #: The navigation settings (checked here: bad values raise ValueError).
        self.nav_config = planner.NavigatorConfig(
            planner=planner_config, tight_factor=tight_factor, replan_every=replan_every,
            lookahead=lookahead, fallbacks=fallbacks, free_footprint=free_footprint,
            crossing_cost=crossing_cost)
        self.config = planner_config
        self.follower_config = follower_config
        self.guard_margin = None if guard_margin is None else float(guard_margin)
        self.guard_horizon = float(guard_horizon)
        self._navigator: planner.GoalNavigator | None = None
        self._episode = -1

    @property
    def navigator(self) -> planner.GoalNavigator | None:
        """The :class:`planner.GoalNavigator` doing the work (built on the first call)."""
        return self._navigator

    @property
    def path(self) -> np.ndarray | None:
        """The path being followed ((N, 2) world metres) or None."""
        nav = self._navigator
        return None if nav is None or nav.path is None else nav.path.copy()

    @property
    def source(self) -> str:
        """How the current path was made: "plan", "astar_tight", "frontier" or "none"."""
        return "none" if self._navigator is None else self._navigator.source

    @property
    def stats(self) -> dict:
        """Counters over the policy's life: paths made by each method, guard vetoes, give-ups."""
        if self._navigator is None:
            return {"plan": 0, "astar_tight": 0, "frontier": 0, "none": 0, "guard": 0,
                    "given_up": 0}
        return dict(self._navigator.stats)

    def reset(self) -> None:
        """Forget the current path (called automatically on a new episode)."""
        if self._navigator is not None:
            self._navigator.reset()
        self.env.planned_path = None

    def _nav(self) -> planner.GoalNavigator:
        env = self.env
        if self._navigator is None or self._navigator.spec != env.map_spec:
            footprint = None
            if self.guard_margin is not None and env.world is not None:
                footprint = env.world.robot_footprint
            follower = self.follower_config
            if follower is None:
                v_max, w_max = env.speed_limits
                follower = planner.FollowerConfig(max_v=float(v_max), max_omega=float(w_max))
            self._navigator = planner.GoalNavigator(
                env.map_spec, self.nav_config, footprint=footprint,
                guard_config=planner.GuardConfig(margin=self.guard_margin or 0.0,
                                                 horizon=self.guard_horizon),
                follower_config=follower)
        return self._navigator

    def __call__(self, obs=None) -> np.ndarray:
        """Return the action in [-1, 1]² for the env's current state (``obs`` is unused)."""
        env = self.env
        if env.episode != self._episode:
            self._episode = env.episode
            self.reset()
        nav = self._nav()
        v_max, w_max = env.speed_limits
        v, omega = nav.command(env.pose(), env.current_map(), env.goal,
                               speed_limits=env.speed_limits, scan=env.last_scan,
                               low_grid=self._low_grid())
        env.planned_path = None if nav.path is None else nav.path.copy()
        return np.clip(np.array([v / v_max, omega / w_max], dtype=np.float32), -1.0, 1.0)

    def guard_command(self, pose, v: float, omega: float) -> tuple[float, float] | None:
        """Return the sonar guard's replacement for ``(v, ω)``, or None when it stands.

        The echo arcs (the latest scan's and those the guard remembers) against the
        chassis footprint (``World.robot_footprint``) swept along the command
        (:meth:`planner.GoalNavigator.guard_command`), and the obstacles under
        the ring that the env's stereo mapped (``env.low_map()``); the rest of
        the map is the planner's to keep clear of.
        """
        if self.guard_margin is None or self.env.world is None:
            return None
        return self._nav().guard_command(pose, v, omega, self.env.current_map(),
                                         speed_limits=self.env.speed_limits,
                                         scan=self.env.last_scan, low_grid=self._low_grid())

    def _low_grid(self):
        # The guard's second source: obstacles under the ring (None when the
        # guard is off or the env maps no low band).
        if self.guard_margin is None or self.env.world is None:
            return None
        return self.env.low_map()
