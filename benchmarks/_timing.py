"""Shared pieces of the ``bench_*.py`` scripts: median timing and the table they print."""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable


def median_time(fn: Callable[[], object], repeats: int, *, warmup: bool = False,
                setup: Callable[[], object] | None = None) -> float:
    """Median wall time of ``fn()`` over ``repeats`` runs, seconds.

    ``warmup`` runs it once untimed first (shader compilation, numba dispatch);
    with ``setup``, each run times ``fn(setup())`` and the set-up stays outside
    the timed part.
    """
    if warmup:
        fn() if setup is None else fn(setup())
    times = []
    for _ in range(repeats):
        state = None if setup is None else setup()
        t0 = time.perf_counter()
        fn() if setup is None else fn(state)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(run: Callable[..., list[dict]]) -> None:
    """``python -m sonarsift.benchmarks.bench_<part> [--quick]``: print the rows as one table."""
    from .perf import format_table

    print(format_table(run(quick="--quick" in sys.argv[1:])))
