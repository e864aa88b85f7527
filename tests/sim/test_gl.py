"""Headless GL selection (sim._gl): backend choice before mujoco is imported, and the error path."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import sim
from sim import _gl


@pytest.fixture
def headless(monkeypatch):
    """Linux, no display, no MUJOCO_GL/PYOPENGL_PLATFORM (all restored afterwards)."""
    for var in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(_gl.sys, "platform", "linux")
    return monkeypatch


@pytest.mark.parametrize(
    ("present", "chosen"),
    [({"egl", "osmesa"}, "egl"), ({"egl"}, "egl"), ({"osmesa"}, "osmesa")],
)
def test_headless_picks_egl_then_osmesa(headless, present, chosen):
    headless.setattr(_gl, "_library_present", lambda backend: backend in present)
    assert _gl.configure_gl() == chosen
    assert os.environ["MUJOCO_GL"] == chosen
    assert os.environ["PYOPENGL_PLATFORM"] == chosen


def test_no_library_leaves_mujoco_gl_unset(headless):
    """Naming a missing backend would break `import mujoco`; sonar-only work needs no GL."""
    headless.setattr(_gl, "_library_present", lambda backend: False)
    assert _gl.configure_gl() is None
    assert "MUJOCO_GL" not in os.environ


def test_bad_backend_gives_a_clear_error_at_import():
    """A MUJOCO_GL whose library is missing: `import sim` names the packages, no PyOpenGL trace."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env["MUJOCO_GL"] = "osmesa"
    probe = "import ctypes.util, sys; sys.exit(0 if ctypes.util.find_library('OSMesa') else 3)"
    if subprocess.run([sys.executable, "-c", probe], env=env).returncode == 0:
        pytest.skip("OSMesa is installed here: no missing backend to provoke")
    done = subprocess.run([sys.executable, "-c", "import sim"], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("sim._gl.GLUnavailableError")
    assert "libosmesa6" in last
    assert "MUJOCO_GL='osmesa'" in last


def test_user_choice_and_display_are_left_alone(headless):
    headless.setattr(_gl, "_library_present", lambda backend: True)
    headless.setenv("MUJOCO_GL", "osmesa")
    assert _gl.configure_gl() == "osmesa"
    headless.delenv("MUJOCO_GL")
    headless.setenv("DISPLAY", ":0")
    assert _gl.configure_gl() is None
    assert "MUJOCO_GL" not in os.environ


def test_no_context_names_the_packages(headless):
    headless.setenv("MUJOCO_GL", "egl")
    headless.setattr(_gl, "_checked", None)
    headless.setattr(_gl, "_repair_late_import", lambda: None)
    headless.setattr(_gl, "_try_context", lambda backend: "EGLError: EGL_NOT_INITIALIZED")
    with pytest.raises(sim.GLUnavailableError) as info:
        _gl.check_gl()
    msg = str(info.value)
    for needle in ("MUJOCO_GL=egl", "EGL_NOT_INITIALIZED", "libegl1", "libgl1-mesa-dri",
                   "libosmesa6", "MUJOCO_GL=osmesa"):
        assert needle in msg


def test_stereo_without_gl_raises_the_clear_error(tmp_path, monkeypatch):
    def no_gl():
        raise sim.GLUnavailableError("no OpenGL context (test)")

    monkeypatch.setattr(_gl, "check_gl", no_gl)
    path = tmp_path / "s.xml"
    path.write_text(
        '<mujoco><worldbody><geom name="floor" type="plane" size="2 2 0.05"/>'
        "</worldbody></mujoco>"
    )
    with sim.make_world(path, start=(0, 0, 0)) as w:
        with pytest.raises(sim.GLUnavailableError, match="test"):
            w.stereo()
        assert w._renderer is None
        w.sonar()  # the rest of the world keeps working


def test_import_sim_sets_the_backend_before_mujoco_reads_it(tmp_path):
    # A fresh interpreter, headless: mujoco's renderer must have seen the headless backend.
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    code = (
        "import os, sim\n"
        "from mujoco.rendering.classic import gl_context\n"
        "print(os.environ['MUJOCO_GL'], gl_context._MUJOCO_GL)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=60, check=True)
    chosen, seen = out.stdout.split()
    assert chosen in _gl.HEADLESS_BACKENDS
    assert seen == chosen
