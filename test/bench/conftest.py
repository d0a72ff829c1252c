"""Fixtures of the benchmark tests: a small folder of generated workcells, made once per run."""

import pytest

from bench_support import SEEDS, SMALL, aastar


@pytest.fixture(scope="session")
def workcells(tmp_path_factory):
    """Return the folder of the workcells of SEEDS, generated in one call (small settings)."""
    out = tmp_path_factory.mktemp("workcells")
    aastar("tasks", "generate", "--seed", SEEDS[0], "--count", len(SEEDS), "--out", out, *SMALL)
    return out
