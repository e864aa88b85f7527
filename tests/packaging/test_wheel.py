"""The wheel ships the built-in scenes: an installed sonarsift finds them from any folder."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("sonarsift-*.whl")
    return path


@pytest.mark.slow
def test_wheel_ships_assets_and_packages(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    top = {n.split("/", 1)[0] for n in names if not n.split("/", 1)[0].endswith(".dist-info")}
    assert top == {"sonarsift", "sonarsift-gymnasium.pth"}, top
    for pkg in ("", "sim/", "fusion/", "planner/", "benchmarks/", "experiment/"):
        assert f"sonarsift/{pkg}__init__.py" in names, pkg
    for asset in ("office.xml", "pioneer.xml", "scene.xml", "README.md"):
        assert f"sonarsift/sim/assets/{asset}" in names
    textures = {p.name for p in (ROOT / "assets" / "textures").glob("*.png")}
    assert textures
    assert {f"sonarsift/sim/assets/textures/{t}" for t in textures} <= names
    # the console script is declared
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "sonarsift = sonarsift.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()

@pytest.mark.slow
def test_gymnasium_finds_the_ids_in_a_fresh_interpreter_without_an_import(wheel, tmp_path):
    """The wheel's .pth registers the ids when gymnasium loads; nothing heavy is imported."""
    site_dir = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site_dir)
    code = (
        "import site, sys\n"
        f"site.addsitedir({str(site_dir)!r})\n"  # processes .pth files, as at start-up
        "assert 'sonarsift' in sys.modules and 'gymnasium' not in sys.modules\n"
        "import gymnasium as gym\n"
        "for env_id in ('sonarsift/OfficeNav-v0', 'sonarsift/RandomOfficeNav-v0'):\n"
        "    spec = gym.spec(env_id)\n"
        "    assert spec.entry_point == 'sonarsift.sim.env:OfficeNavEnv', spec\n"
        "    assert spec.vector_entry_point == 'sonarsift.sim.vector:make_vector_env', spec\n"
        "heavy = [m for m in ('sonarsift.sim', 'mujoco', 'cv2') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "gym.make('sonarsift/OfficeNav-v0').close()\n"
        "print('OK')\n"
    )
    done = subprocess.run([sys.executable, "-S", "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path, env={"PYTHONPATH": _venv_site_packages()})
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "OK"


def _venv_site_packages() -> str:
    """This interpreter's site-packages (the dependencies), without processing its .pth files."""
    import sysconfig

    return sysconfig.get_paths()["purelib"]


def test_assets_dir_prefers_the_installed_layout(tmp_path, monkeypatch):
    """sim/_assets.py resolves site-packages/sonarsift/sim/assets before a checkout's assets/."""
    import sonarsift.sim._assets as assets_mod

    fake_pkg = tmp_path / "site" / "sim"
    (fake_pkg / "assets").mkdir(parents=True)
    (fake_pkg / "assets" / "pioneer.xml").write_text("<mujoco/>")
    monkeypatch.setattr(assets_mod, "__file__", str(fake_pkg / "_assets.py"))
    assert assets_mod.assets_dir() == (fake_pkg / "assets").resolve()
    with pytest.raises(FileNotFoundError, match=r"office\.xml"):
        assets_mod.asset_path("office.xml")
