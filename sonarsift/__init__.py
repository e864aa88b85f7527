"""sonarsift: sonar + SIFT-stereo occupancy mapping, Bayes vs Dempster-Shafer, in MuJoCo.

The way in is ``from sonarsift import fusion, planner, sim``:

- :mod:`sonarsift.fusion`: sensor models, Bayes and Dempster-Shafer grids, their
  fusion, map metrics and file formats (never imports ``mujoco``);
- :mod:`sonarsift.planner`: potential-field planning and reference planners
  (never imports ``mujoco``);
- :mod:`sonarsift.sim`: the MuJoCo world and the Gymnasium env;
- :mod:`sonarsift.experiment`: the experiment behind the ``sonarsift`` command;
- :mod:`sonarsift.benchmarks`: the speed benchmarks of ``sonarsift perf``.

Importing ``sonarsift`` itself imports none of them and changes no process state.
"""

from __future__ import annotations

import importlib
from pathlib import Path

__version__ = "0.2.0"
__all__ = ["benchmarks", "experiment", "fusion", "planner", "sim"]

_SUBPACKAGES = ("benchmarks", "fusion", "planner", "sim")


def _source_checkout() -> Path | None:
    """Return the repository root when this is a source checkout, else None."""
    root = Path(__file__).resolve().parent.parent
    if (root / "pyproject.toml").is_file() and all(
        (root / name / "__init__.py").is_file() for name in _SUBPACKAGES
    ):
        return root
    return None


# In a source checkout the subpackages sit beside this folder (the wheel maps
# them under it): let `python -m sonarsift` and the tests work from the root
# without an install. An installed sonarsift finds them in its own folder.
if not (Path(__file__).resolve().parent / "sim").is_dir():
    _root = _source_checkout()
    if _root is not None:
        __path__.append(str(_root))  # type: ignore[name-defined]


def __getattr__(name: str):
    # Lazy: `import sonarsift` stays cheap, `sonarsift.sim` imports MuJoCo on first use.
    if name in __all__:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
