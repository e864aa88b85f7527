"""Headless GL selection (sim._gl), hermetic: every probe of the machine is monkeypatched.

Which GL libraries a machine has must not change any outcome here; the tests
that really render are marked ``gl`` and skipped where no context can be made.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from sonarsift import sim
from sonarsift.sim import _gl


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


def test_missing_library_of_the_chosen_backend_names_the_packages(headless):
    """MUJOCO_GL names a backend whose library is absent: the first render says so, plainly."""
    headless.setenv("MUJOCO_GL", "osmesa")
    headless.setattr(_gl, "_checked", None)
    headless.setattr(_gl, "_repair_late_import", lambda: None)
    headless.setattr(_gl, "_library_present", lambda backend: backend == "egl")

    def no_context_attempt(backend):
        raise AssertionError("a context was attempted without its library")

    headless.setattr(_gl, "_try_context", no_context_attempt)
    with pytest.raises(sim.GLUnavailableError) as info:
        _gl.check_gl()
    msg = str(info.value)
    for needle in ("MUJOCO_GL=osmesa", "OSMesa library is not installed", "libosmesa6",
                   "libegl1"):
        assert needle in msg


def _run(code: str, **env_changes) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    env.update(env_changes)
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)


def test_invalid_mujoco_gl_is_one_clear_error_at_import():
    """A MUJOCO_GL that mujoco itself refuses: `import sonarsift.sim` names it and the fix."""
    done = _run("import sonarsift.sim", MUJOCO_GL="no-such-backend")
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("sonarsift.sim._gl.GLUnavailableError")
    assert "MUJOCO_GL='no-such-backend'" in last
    assert "libosmesa6" in last


def test_sonar_needs_no_gl_library():
    """Whatever MUJOCO_GL says, the world and its sonar work; only rendering needs GL."""
    code = ("from sonarsift import sim\n"
            "with sim.make_world('office', seed=0) as w:\n"
            "    print(len(w.sonar().ranges))\n")
    done = _run(code, MUJOCO_GL="osmesa")
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["16"]


# Record MUJOCO_GL at the moment `mujoco` is first imported, then stop: whether
# the machine has libEGL does not matter, as mujoco is never really imported.
_ORDER_PROBE = """
import ctypes.util, os, sys
ctypes.util.find_library = lambda name: {libs!r}.get(name)
class Probe:
    def find_spec(self, name, path=None, target=None):
        if name == "mujoco":
            print(os.environ.get("MUJOCO_GL"), os.environ.get("PYOPENGL_PLATFORM"), flush=True)
            os._exit(0)
        return None
sys.meta_path.insert(0, Probe())
import sonarsift.sim
"""


@pytest.mark.parametrize(
    ("libs", "seen"),
    [({"EGL": "libEGL.so.1", "OSMesa": "libOSMesa.so.8"}, "egl egl"),
     ({"OSMesa": "libOSMesa.so.8"}, "osmesa osmesa"),
     ({}, "None None")],
)
def test_import_sim_sets_the_backend_before_mujoco_is_imported(libs, seen):
    done = _run(_ORDER_PROBE.format(libs=libs))
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == seen


def test_importing_sim_changes_no_process_state():
    """No fork hook and no start method until something renders."""
    code = ("import multiprocessing as mp\n"
            "import sonarsift.sim\n"
            "from sonarsift.sim import _gl\n"
            "print(_gl._WATCHING, mp.get_start_method(allow_none=True))\n")
    done = _run(code)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["False", "None"]


def test_first_context_watches_forks_and_prefers_a_safe_start_method(headless):
    import multiprocessing as mp

    hooks, methods = [], []
    headless.setenv("MUJOCO_GL", "egl")
    headless.setattr(_gl, "_checked", None)
    headless.setattr(_gl, "_WATCHING", False)
    headless.setattr(_gl, "_repair_late_import", lambda: None)
    headless.setattr(_gl, "_library_present", lambda backend: True)
    headless.setattr(_gl, "_try_context", lambda backend: None)
    headless.setattr(_gl.os, "register_at_fork", lambda **kw: hooks.append(kw))
    headless.setattr(mp, "get_start_method", lambda allow_none=False: None)
    headless.setattr(mp, "set_start_method", methods.append)
    assert _gl.check_gl() == "egl"
    assert _gl.check_gl() == "egl"  # once per process
    assert hooks == [{"after_in_child": _gl._note_fork}]
    assert methods == ["forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"]


def test_a_chosen_start_method_is_left_alone(headless):
    import multiprocessing as mp

    methods = []
    headless.setattr(_gl, "_WATCHING", False)
    headless.setattr(_gl.os, "register_at_fork", lambda **kw: None)
    headless.setattr(mp, "get_start_method", lambda allow_none=False: "fork")
    headless.setattr(mp, "set_start_method", methods.append)
    _gl._watch_forks()
    assert methods == []


def test_forked_child_of_a_gl_process_raises_instead_of_hanging(monkeypatch):
    monkeypatch.setattr(_gl, "_GL_FORKED", (os.getpid(), 1))
    with pytest.raises(sim.GLUnavailableError, match="forkserver"):
        _gl.check_not_forked()
    monkeypatch.setattr(_gl, "_GL_FORKED", (os.getpid() + 1, 1))  # a grandparent's mark
    _gl.check_not_forked()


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
    headless.setattr(_gl, "_library_present", lambda backend: True)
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
        assert not w.has_renderer
        w.sonar()  # the rest of the world keeps working
