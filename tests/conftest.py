"""Suite-wide: skip the tests marked ``gl`` cleanly where no OpenGL context can be made."""

import subprocess
import sys

import pytest

_GL_PROBE = "from sonarsift.sim._gl import check_gl; print(check_gl())"


def _gl_status() -> tuple[bool, str]:
    # Probe in a child process: a GL context opened in the pytest process would
    # be inherited by every fork a later test makes (the deadlock of docs/env.md).
    try:
        done = subprocess.run(
            [sys.executable, "-c", _GL_PROBE], capture_output=True, text=True, timeout=120
        )
    except subprocess.TimeoutExpired:
        return False, "the GL probe timed out"
    if done.returncode == 0:
        return True, done.stdout.strip()
    lines = done.stderr.strip().splitlines()
    return False, lines[-1] if lines else f"exit code {done.returncode}"


def pytest_collection_modifyitems(config, items):
    """Mark every ``gl`` test skipped, with the probe's reason, when no context can be made."""
    gl_items = [item for item in items if item.get_closest_marker("gl") is not None]
    if not gl_items:
        return
    ok, why = _gl_status()
    if ok:
        return
    skip = pytest.mark.skip(reason=f"no OpenGL context for offscreen rendering: {why}")
    for item in gl_items:
        item.add_marker(skip)


# CI runs hypothesis derandomized, so a run's outcome is the same on every
# machine (the examples are still many and varied); locally every run draws
# new examples and can find new bugs.
def _hypothesis_profiles() -> None:
    import os

    from hypothesis import settings

    settings.register_profile("ci", derandomize=True, print_blob=True)
    if os.environ.get("CI"):
        settings.load_profile("ci")


_hypothesis_profiles()
