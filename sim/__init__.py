"""The MuJoCo world: office scenes, a Pioneer-like robot, its sonar ring and stereo cameras."""

from ._gl import configure_gl as _configure_gl

# MUJOCO_GL must be set before mujoco is first imported (world imports it).
_configure_gl()

from ._gl import GLUnavailableError  # noqa: E402
from .config import WorldConfig  # noqa: E402
from .world import World, make_world  # noqa: E402

__all__ = ["GLUnavailableError", "World", "WorldConfig", "make_world"]
from ._register import OfficeNavEnv, PotentialFieldPolicy  # noqa: E402  (registers the gym ids)

__all__ += ["OfficeNavEnv", "PotentialFieldPolicy"]
