"""Helpers shared by the benchmarks tests."""

import os
import sys

import pytest


def run_cli(argv, capsys):
    """Run ``sonarsift`` in-process; return (exit code, stdout, stderr)."""
    from sonarsift.cli import main

    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse: --help and usage errors
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def snapshot(folder):
    """{relative path: bytes} of every file under ``folder``."""
    out = {}
    for root, _, files in os.walk(folder):
        for f in files:
            p = os.path.join(root, f)
            with open(p, "rb") as fh:
                out[os.path.relpath(p, folder)] = fh.read()
    return out


def gl_available() -> bool:
    try:
        from sonarsift.sim._gl import check_gl

        check_gl()
        return True
    except Exception:
        return False


def sim_ready() -> bool:
    try:
        from sonarsift import sim

        return hasattr(sim, "make_world")
    except Exception:
        return False


needs_world = pytest.mark.skipif(not sim_ready(), reason="sim.make_world not available")
PY = sys.executable
