"""The MuJoCo world: office scenes, a Pioneer-like robot, its sonar ring and stereo cameras."""

from ._gl import configure_gl as _configure_gl

# MUJOCO_GL must be set before mujoco is first imported (here, before any module of sim).
_configure_gl()

try:
    import mujoco as _mujoco  # noqa: F401
except (ImportError, AttributeError, RuntimeError) as _exc:  # pragma: no cover - bad GL set-up
    # mujoco imports its GL backend eagerly: a MUJOCO_GL naming a backend whose
    # library is missing fails here with PyOpenGL's own obscure message.
    import os as _os

    from ._gl import INSTALL_HINT, GLUnavailableError

    raise GLUnavailableError(
        f"importing mujoco failed with MUJOCO_GL={_os.environ.get('MUJOCO_GL', '')!r} "
        f"({type(_exc).__name__}: {_exc}); {INSTALL_HINT}"
    ) from _exc

from ._gl import GLUnavailableError  # noqa: E402
from .config import WorldConfig  # noqa: E402
from .robot import RobotGeometry, robot_geometry  # noqa: E402
from .scene import BUILTIN_SCENES, SCENE_FAMILIES  # noqa: E402
from .world import World, make_world  # noqa: E402

__all__ = [
    "BUILTIN_SCENES",
    "SCENE_FAMILIES",
    "GLUnavailableError",
    "RobotGeometry",
    "World",
    "WorldConfig",
    "make_world",
    "robot_geometry",
]
from ._register import (  # noqa: E402  (registers the gym ids)
    MIN_EPISODE_STEPS,
    ROUTE_TIME_FACTOR,
    OfficeNavEnv,
    PotentialFieldPolicy,
)

__all__ += ["MIN_EPISODE_STEPS", "ROUTE_TIME_FACTOR", "OfficeNavEnv", "PotentialFieldPolicy"]
