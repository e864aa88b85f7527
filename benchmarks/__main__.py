"""``python -m sonarsift.benchmarks``: every speed benchmark, one table (``sonarsift perf``)."""

import sys

from .perf import perf

perf(quick="--quick" in sys.argv[1:])
