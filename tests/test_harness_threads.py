"""Under `make test` (two pytest-xdist workers) each worker and the processes it starts use
their share of the cores for BLAS/OpenMP threads (tests/conftest.py)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
pytestmark = pytest.mark.skipif(WORKERS < 2, reason="only under pytest-xdist")


def test_a_worker_and_its_children_use_their_share_of_the_cores() -> None:
    torch = pytest.importorskip("torch")
    share = max(1, len(os.sched_getaffinity(0)) // WORKERS)
    assert int(os.environ["OMP_NUM_THREADS"]) <= share
    assert torch.get_num_threads() <= share
    child = subprocess.run(
        [sys.executable, "-c", "import torch; print(torch.get_num_threads())"],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    assert int(child.stdout) <= share
