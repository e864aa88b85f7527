"""``sonarsift perf``: run every part's speed benchmark and print one table.

Each ``benchmarks/bench_<part>.py`` exposes ``run(quick=False) -> list[dict]``
with keys ``what``, ``value``, ``unit``, ``reference``, ``ratio``, ``target``.
A module that is missing or fails prints one line saying so; the others still run.
"""

from __future__ import annotations

import importlib
import json
import math
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import TextIO

__all__ = ["BENCH_MODULES", "format_table", "perf"]

BENCH_MODULES = ("bench_world", "bench_fusion", "bench_stereo", "bench_planner", "bench_env",
                 "bench_bag", "bench_rays")


def _num(v, unit: str = "") -> str:
    if v is None:
        return "–"
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(v):
        return "–"
    s = f"{v:.4g}"
    return f"{s} {unit}".strip()


def format_table(rows: Sequence[dict]) -> str:
    """One text table: part, what, figure, reference, ratio, target."""
    header = ("part", "what", "figure", "reference", "ratio", "target")
    body = [(r.get("part", ""), str(r.get("what", "")), _num(r.get("value"), r.get("unit", "")),
             _num(r.get("reference"), r.get("unit", "")), _num(r.get("ratio")),
             str(r.get("target", "") or "")) for r in rows]
    widths = [max(len(h), *(len(row[i]) for row in body)) if body else len(h)
              for i, h in enumerate(header)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in body]
    return "\n".join(out)


def _run_isolated(name: str, quick: bool, timeout: float) -> list[dict]:
    """Run one module's ``run(quick)`` in a fresh interpreter, so a hang or a crash stays there."""
    code = ("import json, sys, importlib\n"
            f"m = importlib.import_module('sonarsift.benchmarks.{name}')\n"
            f"rows = m.run(quick={bool(quick)})\n"
            "sys.stdout.write('\\n@@ROWS@@' + json.dumps(rows, default=float))\n")
    try:
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=timeout)
    except subprocess.TimeoutExpired:
        raise TimeoutError(f"no result within {timeout:.0f} s") from None
    if res.returncode != 0 or "@@ROWS@@" not in res.stdout:
        tail = (res.stderr.strip().splitlines() or [f"exit status {res.returncode}"])[-1]
        if "ModuleNotFoundError" in res.stderr and f"sonarsift.benchmarks.{name}" in res.stderr:
            raise ImportError(tail)
        raise RuntimeError(tail)
    return json.loads(res.stdout.rsplit("@@ROWS@@", 1)[1])


def perf(*, quick: bool = False, only: Sequence[str] | None = None,
         modules: Sequence[str] = BENCH_MODULES, stream: TextIO | None = None,
         isolate: bool = True, timeout: float = 300.0) -> list[dict]:
    """Run the benchmark modules and print their rows as one table to ``stream``.

    Parameters
    ----------
    quick : bool
        Passed to each module's ``run``.
    only : sequence of str, optional
        Part names (``world``, ``fusion``, ...) or module names to run.
    modules : sequence of str
        Module names under ``benchmarks``.
    isolate : bool
        Run each module in its own interpreter with ``timeout`` seconds, so a
        module that hangs or crashes (e.g. no GL) costs one line, not the table.
    timeout : float
        Seconds per module when isolated.

    Returns
    -------
    list of dict
        Every row, each with ``part`` added.
    """
    stream = sys.stdout if stream is None else stream
    rows: list[dict] = []
    notes: list[str] = []
    for name in modules:
        part = name.removeprefix("bench_")
        if only and part not in only and name not in only:
            continue
        t0 = time.perf_counter()
        try:
            if isolate:
                got = _run_isolated(name, quick, timeout)
            else:
                mod = importlib.import_module(f"sonarsift.benchmarks.{name}")
                if not callable(getattr(mod, "run", None)):
                    notes.append(f"{name}: has no run(quick) function")
                    continue
                got = mod.run(quick=quick)
        except ImportError as exc:
            notes.append(f"{name}: not available ({type(exc).__name__}: {exc})")
            continue
        except Exception as exc:  # one broken benchmark must not hide the others
            notes.append(f"{name}: failed ({type(exc).__name__}: {exc})")
            continue
        print(f"{name}: {len(got)} rows in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        for r in got:
            rows.append({"part": part, **r})
    print(format_table(rows), file=stream)
    for note in notes:
        print(note, file=stream)
    return rows
