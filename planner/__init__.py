"""Potential-field path planning on occupancy maps, with reference planners and metrics.

numpy/scipy, plus one numba kernel (the wavefront in ``planner.grid``):
imports ``fusion`` for :class:`fusion.GridSpec` and its ``cached_njit``
decorator only, never ``mujoco`` or ``sim``. Equations (13)–(16) refer to the paper, in the
corrected forms of ``shared/MODEL.md`` (see ``docs/planner.md``).
"""

from .coverage import coverage_waypoints
from .descent import PlannerConfig, PlanResult, PlanStatus, plan, shortcut
from .field import FieldConfig, PotentialField
from .follower import FollowerConfig, PathFollower
from .grid import astar, astar_length, navigation_function, path_length
from .metrics import clearance, path_metrics

__all__ = [
    "FieldConfig",
    "FollowerConfig",
    "PathFollower",
    "PlanResult",
    "PlanStatus",
    "PlannerConfig",
    "PotentialField",
    "astar",
    "astar_length",
    "clearance",
    "coverage_waypoints",
    "navigation_function",
    "path_length",
    "path_metrics",
    "plan",
    "shortcut",
]
