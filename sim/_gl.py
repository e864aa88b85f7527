"""Headless OpenGL set-up for MuJoCo's offscreen renderer.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so
:func:`configure_gl` must run before that import; ``sim/__init__.py`` calls it
first thing. No GL context is ever opened here: a context opened in a parent
process deadlocks forked workers, so :class:`sim.World` opens one lazily, on
its first ``stereo()`` call, through :func:`check_gl`.
"""

from __future__ import annotations

import os
import sys

__all__ = ["GLUnavailableError", "check_gl", "check_not_forked", "configure_gl",
           "safe_start_method"]

#: Backends tried, in order, when neither MUJOCO_GL nor a display is set.
HEADLESS_BACKENDS = ("egl", "osmesa")

#: What to install when no backend works (Debian/Ubuntu package names).
INSTALL_HINT = (
    "install the Mesa EGL packages (apt-get install libegl1 libgl1-mesa-dri) "
    "or OSMesa (apt-get install libosmesa6), or set MUJOCO_GL to a working backend"
)


#: The shared library behind each headless backend.
_LIBRARY = {"egl": "EGL", "osmesa": "OSMesa"}


class GLUnavailableError(RuntimeError):
    """No OpenGL context could be created for offscreen rendering."""


def configure_gl() -> str | None:
    """Choose a headless GL backend before ``mujoco`` is imported.

    Leaves a user's ``MUJOCO_GL`` alone. With no ``MUJOCO_GL`` and no display
    (Linux without ``DISPLAY``/``WAYLAND_DISPLAY``), sets ``MUJOCO_GL=egl``,
    or ``osmesa`` when libEGL is not installed but libOSMesa is; with neither
    installed it sets nothing (see :func:`check_gl` for the error).

    Returns
    -------
    str or None
        The backend now in ``MUJOCO_GL`` (None: MuJoCo picks, e.g. GLFW on a desktop).
    """
    if "MUJOCO_GL" in os.environ:
        return os.environ["MUJOCO_GL"]
    headless = sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    if headless:
        # Fall back at configure time: once PyOpenGL is bound to a platform it
        # cannot switch in the same process. If mujoco is already imported,
        # check_gl repairs its choice before the first context is made.
        chosen = next((b for b in HEADLESS_BACKENDS if _library_present(b)), None)
        if chosen is None:
            # Neither library is installed. Naming a backend anyway would make
            # `import mujoco` itself fail (it imports the backend eagerly), and
            # sonar-only work needs no GL at all: leave MUJOCO_GL unset, and
            # let check_gl raise the error naming the packages on first render.
            return None
        os.environ["MUJOCO_GL"] = chosen
        # PyOpenGL must agree with MuJoCo on the platform.
        os.environ.setdefault("PYOPENGL_PLATFORM", chosen)
    return os.environ.get("MUJOCO_GL")


def _library_present(backend: str) -> bool:
    """Whether the shared library behind ``backend`` can be found."""
    import ctypes.util

    return ctypes.util.find_library(_LIBRARY[backend]) is not None


def _try_context(backend: str) -> str | None:
    """Make and free a 1×1 context with ``backend``; the error text, or None on success."""
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.glfw import GLContext
        ctx = GLContext(1, 1)
        ctx.make_current()
        ctx.free()
    except Exception as exc:  # every GL binding raises its own types
        return f"{type(exc).__name__}: {exc}"
    return None


def _repair_late_import() -> None:
    """Point MuJoCo's renderer at the headless backend if ``mujoco`` was imported before ``sim``.

    MuJoCo picks its GL backend when it is imported; with ``MUJOCO_GL`` unset it
    picks GLFW, which needs a display. :func:`configure_gl` has by then chosen a
    headless backend, so swap MuJoCo's context class for that backend's.
    """
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # older layout: nothing to repair
        return
    if getattr(gl_context, "_MUJOCO_GL", None) != "":
        return  # the user (or configure_gl, in time) chose a backend
    backend = os.environ.get("MUJOCO_GL", "").lower()
    if backend not in HEADLESS_BACKENDS:
        return
    platform = os.environ.get("PYOPENGL_PLATFORM", backend)
    if "OpenGL" in sys.modules and platform != backend:
        raise GLUnavailableError(
            f"mujoco was imported before sim and PyOpenGL is bound to {platform!r}: "
            f"import sim first, or set MUJOCO_GL={backend} before starting Python"
        )
    os.environ["PYOPENGL_PLATFORM"] = backend
    if backend == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.osmesa import GLContext
    gl_context.GLContext = GLContext
    gl_context._MUJOCO_GL = backend


_checked: str | None = None


def check_gl() -> str:
    """Make sure an offscreen GL context can be created; return the backend used.

    Tries the backend in ``MUJOCO_GL`` (default ``egl``) once per process.

    Raises
    ------
    GLUnavailableError
        Naming the system packages to install.
    """
    global _checked
    if _checked is not None:
        return _checked
    _repair_late_import()
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    if backend in HEADLESS_BACKENDS and not _library_present(backend):
        # Constructing the context would fail deep in PyOpenGL (and leave a
        # half-built context whose finaliser prints a trace): say it plainly.
        err = f"the {_LIBRARY[backend]} library is not installed"
    else:
        err = _try_context(backend)
    if err is None:
        _checked = backend
        _watch_forks()
        return backend
    raise GLUnavailableError(
        f"no OpenGL context for offscreen rendering (MUJOCO_GL={backend}: {err}); "
        f"{INSTALL_HINT}; with OSMesa installed, run with MUJOCO_GL=osmesa"
    )


# --------------------------------------------------------------------------- #
# Fork after GL
# --------------------------------------------------------------------------- #

#: ``(child pid, parent pid)`` when this process was forked from one that had
#: already opened an OpenGL context (set by :func:`_note_fork`), else None.
_GL_FORKED: tuple[int, int] | None = None
_WATCHING = False


def _process_has_gl() -> bool:
    """Whether this process has initialised OpenGL (an EGL display, or any backend checked)."""
    egl = sys.modules.get("mujoco.egl")
    if egl is not None and getattr(egl, "EGL_DISPLAY", None) is not None:
        return True  # an EGL display, with its driver threads, lives in this process
    # Other backends (OSMesa, GLFW) keep no module-level handle: a context
    # made through check_gl (every World renderer is) is the evidence.
    return _checked is not None


def _note_fork() -> None:
    """``os.register_at_fork`` hook, run in the child: remember an inherited GL state."""
    global _GL_FORKED
    if _GL_FORKED is None and _process_has_gl():
        _GL_FORKED = (os.getpid(), os.getppid())


def _watch_forks() -> None:
    """Once this process holds GL state, make forked children safe or loud.

    Run when the process first makes a GL context (before that there is no GL
    state a child could inherit, so importing sim changes nothing):

    - an ``os.register_at_fork`` hook marks a forked child, which then raises
      :class:`GLUnavailableError` on its first render instead of hanging;
    - if nobody has chosen a multiprocessing start method yet, the default
      becomes ``forkserver`` (``spawn`` where there is none), so pools and
      ``AsyncVectorEnv`` started without an explicit ``context`` get workers
      that can render. A start method chosen by the program is left alone.
    """
    global _WATCHING
    if _WATCHING or not hasattr(os, "register_at_fork"):  # POSIX only
        return
    _WATCHING = True
    os.register_at_fork(after_in_child=_note_fork)
    import multiprocessing as mp

    if mp.get_start_method(allow_none=True) is None:
        mp.set_start_method(safe_start_method())


def safe_start_method() -> str:
    """``forkserver`` where the platform has it, else ``spawn``: workers that can render."""
    import multiprocessing as mp

    return "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"


def check_not_forked() -> None:
    """Raise instead of hanging when this process inherited its parent's GL state by fork.

    Mesa's EGL (llvmpipe) keeps worker threads behind every display; ``fork``
    copies the display but not the threads, so the child's first GL call
    waits for them forever. Nothing in the child can repair that (neither a
    fresh ``eglInitialize`` nor ``eglTerminate``: both block), so fail loudly.

    Raises
    ------
    GLUnavailableError
        Naming the fix: a ``forkserver`` or ``spawn`` start method.
    """
    if _GL_FORKED is not None and _GL_FORKED[0] == os.getpid():
        raise GLUnavailableError(
            f"this process (pid {_GL_FORKED[0]}) was forked from pid {_GL_FORKED[1]} after that "
            "process had opened an OpenGL context; rendering here would hang forever (the GL "
            "driver's threads do not survive fork). Start the workers with "
            "gymnasium.vector.AsyncVectorEnv(..., context='forkserver') (or 'spawn'), use "
            "gymnasium.make_vec (it does), or create the vector env before anything renders"
        )
