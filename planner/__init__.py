"""Potential-field path planning on occupancy maps, with reference planners and metrics.

numpy/scipy, plus one numba kernel (the wavefront in ``planner.grid``):
imports ``fusion`` for :class:`fusion.GridSpec` and its ``cached_njit``
decorator only, never ``mujoco`` or ``sim``. Equations (13)–(16) refer to the paper, in the
corrected forms of ``docs/model.md`` (see also ``docs/planner.md``).
"""

from .coverage import coverage_waypoints
from .descent import PlannerConfig, PlanResult, PlanStatus, plan, shortcut
from .explore import (
    ExploreConfig,
    FrontierExplorer,
    frontier_clusters,
    frontier_mask,
    unresolved_barriers,
)
from .field import FieldConfig, PotentialField
from .follower import FollowerConfig, PathFollower, Retrace
from .freespace import (
    clear_discs,
    clearance_grid,
    components_touching,
    draw_goal,
    draw_start,
    free_for_robot,
    nearest_reachable,
    reachable_component,
)
from .grid import (
    astar,
    astar_length,
    barrier_cost,
    crossing_distance,
    crossing_path,
    navigation_function,
    path_length,
)
from .guard import (
    GuardConfig,
    SafetyGuard,
    echo_arc_points,
    footprint_distances,
    footprint_reach,
    occupied_points_near,
)
from .metrics import clearance, densify, path_metrics
from .navigate import FALLBACKS, GoalNavigator, NavigatorConfig
from .probe import BarrierProbe, probe_path

__all__ = [
    "FALLBACKS",
    "BarrierProbe",
    "ExploreConfig",
    "FieldConfig",
    "FollowerConfig",
    "FrontierExplorer",
    "GoalNavigator",
    "GuardConfig",
    "NavigatorConfig",
    "PathFollower",
    "PlanResult",
    "PlanStatus",
    "PlannerConfig",
    "PotentialField",
    "Retrace",
    "SafetyGuard",
    "astar",
    "astar_length",
    "barrier_cost",
    "clear_discs",
    "clearance",
    "clearance_grid",
    "components_touching",
    "coverage_waypoints",
    "crossing_distance",
    "crossing_path",
    "densify",
    "draw_goal",
    "draw_start",
    "echo_arc_points",
    "footprint_distances",
    "footprint_reach",
    "free_for_robot",
    "frontier_clusters",
    "frontier_mask",
    "navigation_function",
    "nearest_reachable",
    "occupied_points_near",
    "path_length",
    "path_metrics",
    "plan",
    "probe_path",
    "reachable_component",
    "shortcut",
    "unresolved_barriers",
]
