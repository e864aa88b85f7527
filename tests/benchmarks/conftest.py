import concurrent.futures

import pytest
from _bench_helpers import run_cli


@pytest.fixture
def cli(capsys):
    return lambda *argv: run_cli(list(argv), capsys)


class _NoPool:
    def __init__(self, *args, **kwargs):
        raise AssertionError("bench started workers for a folder it should only resume or "
                             "refuse")


@pytest.fixture
def no_workers(monkeypatch):
    """Fail the test if bench starts a process pool (it must resume or refuse without work)."""
    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", _NoPool)
