"""`uasnet companion` on bad input: one clear message and a non-zero exit, never a hang."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.harness.paths import ROOT
from tests.harness.ports import free_udp_block

pytestmark = pytest.mark.timeout(60)


BASE = ["--scenario", "scenarios/demo.yaml", "--timeout", "2"]
CASES = [
    (["--connect", "tcp://1.2.3.4:5", "--radio", "udpout://127.0.0.1:9", "--uav", "0"], 1,
     "tcp"),
    (["--connect", "udpin://127.0.0.1:{free}", "--radio", "udpout://127.0.0.1:9",
      "--uav", "0"], 1, "heartbeat"),
    (["--connect", "udpin://127.0.0.1:{free}", "--radio", "udpin://127.0.0.1:9",
      "--uav", "0"], 1, "udpout"),
    (["--connect", "udpin://127.0.0.1:{free}", "--radio", "udpout://127.0.0.1:9",
      "--uav", "7"], 2, "UAVs 0..2"),
    (["--connect", "udpin://127.0.0.1:{free}", "--radio", "udpout://127.0.0.1:9",
      "--uav", "0", "--policy", "rstd"], 2, "aoi problem"),
    (["--connect", "udpin://127.0.0.1:{free}", "--radio", "udpout://127.0.0.1:9",
      "--uav", "0", "--lockstep", "127.0.0.1:{free}"], 1,
     "no answer from the lockstep control port"),
    (["--connect", "udpin://127.0.0.1:{free}", "--radio", "udpout://127.0.0.1:9",
      "--uav", "0", "--lockstep", "serial:///dev/x"], 1, "expected HOST:PORT"),
    (["--connect", "udpin://127.0.0.1:{free}", "--radio", "udpout://127.0.0.1:9",
      "--uav", "0", "--signing-key", "abc"], 1, "signing key must be"),
    (["--connect", "udpin://127.0.0.1:{free}", "--radio", "udpout://127.0.0.1:9",
      "--uav", "0", "--speedup", "inf"], 2, "--speedup must be in (0, 10000], got inf"),
    (["--connect", "udpin://127.0.0.1:{free}", "--radio", "udpout://127.0.0.1:9",
      "--uav", "0", "--timeout", "-1"], 2, "--timeout must be positive (seconds), got -1.0"),
]  # fmt: skip


@pytest.fixture(scope="module")
def outcomes() -> dict[int, tuple[int, str]]:
    """Every case's `uasnet companion` run, all at once (each waits out its own 2 s timeout
    or fails at once): case index -> (exit code, stderr)."""
    taken: set[int] = set()
    procs = []
    for args, _, _ in CASES:
        args = [a.replace("{free}", str(free_udp_block(1, taken))) for a in args]
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "uasnet", "companion", *BASE, *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        ))  # fmt: skip
    out = {}
    for i, p in enumerate(procs):
        _, err = p.communicate(timeout=50)
        out[i] = (p.returncode, err)
    return out


@pytest.mark.parametrize("case", range(len(CASES)), ids=[c[2] for c in CASES])
def test_bad_input_is_one_clear_error(outcomes: dict[int, tuple[int, str]], case: int) -> None:
    _, code, needle = CASES[case]
    returncode, stderr = outcomes[case]
    assert returncode == code, stderr
    assert needle in stderr, stderr
    assert "Traceback" not in stderr
