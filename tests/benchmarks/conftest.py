import pytest
from _bench_helpers import run_cli


@pytest.fixture
def cli(capsys):
    return lambda *argv: run_cli(list(argv), capsys)
