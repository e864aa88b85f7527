"""The wheel ships the built-in scenes: an installed sonarsift finds them from any folder."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_wheel_ships_assets_and_packages(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("sonarsift-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for pkg in ("sim", "fusion", "planner", "benchmarks"):
        assert f"{pkg}/__init__.py" in names
    for asset in ("office.xml", "pioneer.xml", "scene.xml", "README.md"):
        assert f"sim/assets/{asset}" in names
    textures = {p.name for p in (ROOT / "assets" / "textures").glob("*.png")}
    assert textures
    assert {f"sim/assets/textures/{t}" for t in textures} <= names
    # the console script is declared
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "sonarsift = benchmarks.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()


def test_assets_dir_prefers_the_installed_layout(tmp_path, monkeypatch):
    """sim/_assets.py resolves site-packages/sim/assets before a checkout's assets/."""
    import sim._assets as assets_mod

    fake_pkg = tmp_path / "site" / "sim"
    (fake_pkg / "assets").mkdir(parents=True)
    (fake_pkg / "assets" / "pioneer.xml").write_text("<mujoco/>")
    monkeypatch.setattr(assets_mod, "__file__", str(fake_pkg / "_assets.py"))
    assert assets_mod.assets_dir() == (fake_pkg / "assets").resolve()
    with pytest.raises(FileNotFoundError, match=r"office\.xml"):
        assets_mod.asset_path("office.xml")
