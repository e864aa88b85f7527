"""The ``sonarsift`` command and the speed benchmarks."""
