"""Training keeps the memory it frees (policies.learners.allocator): large tensors made
again after others were freed take no new pages from the kernel. Each case runs in a fresh
interpreter, since the setting lasts for the process."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.harness.paths import ROOT

STEPS = 30
PROBE = f"""
import resource, sys, torch
from policies.learners.allocator import keep_freed_memory
kept = keep_freed_memory() if sys.argv[1] == "keep" else None
torch.set_num_threads(1)  # the worker threads' own allocations would vary the layout
def step():  # two 41 MB temporaries, as a gradient step makes them, then both freed
    x = torch.ones(10_240_000)
    y = x * 2.0
    return float(y[-1])
reused = 0
for _ in range({STEPS}):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    step()
    reused += resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before < 1_000
print(kept, reused)
"""


def steps_without_new_pages(mode: str) -> tuple[str, int]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, mode], capture_output=True, text=True, timeout=120,
        cwd=ROOT, check=True,
    ).stdout.split()  # fmt: skip
    return out[0], int(out[1])


def transparent_huge_pages_always() -> bool:
    path = Path("/sys/kernel/mm/transparent_hugepage/enabled")
    return path.is_file() and "[always]" in path.read_text()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_a_freed_large_block_is_reused_without_new_pages() -> None:
    """Each step takes 20,000 new pages from the kernel by default. Kept, most steps take
    none (glibc's memalign leaves a freed block a little too small for the next request at
    times: 26 to 28 of the 30 steps reused them in 10 runs; the bound is 12)."""
    kept, reused = steps_without_new_pages("keep")
    assert kept == "True"
    assert reused >= STEPS * 2 // 5
    if not transparent_huge_pages_always():  # with 2 MB pages every step would fault little
        _, reused_by_default = steps_without_new_pages("default")
        assert reused_by_default == 0
