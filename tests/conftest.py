from __future__ import annotations

import os
import sys

import pytest


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist, each worker (and every process it starts) gets its share of the
    cores as BLAS/OpenMP threads: two workers with a thread per core each would
    oversubscribe the machine, and torch's spinning OpenMP threads then run several times
    slower. Must run before torch is imported; an explicit OMP_NUM_THREADS is kept."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if hasattr(config, "workerinput") and workers > 1:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (cores or 1) // workers)))


@pytest.fixture(scope="session")
def uasnet_cmd() -> list[str]:
    """The installed CLI, run through this interpreter (no PATH assumptions)."""
    return [sys.executable, "-m", "uasnet"]
