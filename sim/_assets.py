"""Where the built-in MJCF files live, installed or in a checkout."""

from __future__ import annotations

from pathlib import Path

__all__ = ["asset_path", "assets_dir"]


def assets_dir() -> Path:
    """Return the folder holding ``pioneer.xml``, ``office.xml`` and their textures.

    An installed sonarsift ships ``assets/`` as the package ``sim.assets``
    (see pyproject); a source checkout has it at the repository root.
    """
    here = Path(__file__).resolve().parent
    # Installed: site-packages/sim/assets. (importlib.resources.files would hand
    # back a MultiplexedPath here, as sim.assets has no __init__.py.)
    installed = here / "assets"
    if (installed / "pioneer.xml").is_file():
        return installed
    return here.parent / "assets"


def asset_path(name: str) -> Path:
    """Path of a built-in asset file; ``FileNotFoundError`` if it is missing."""
    path = assets_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f"built-in asset {name!r} not found in {path.parent}")
    return path
