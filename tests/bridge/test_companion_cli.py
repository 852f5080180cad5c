"""`uasnet companion` on bad input: one clear message and a non-zero exit, never a hang."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.harness.paths import ROOT
from tests.harness.ports import free_udp_port

pytestmark = pytest.mark.timeout(60)


def companion(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "uasnet", "companion", *args],
        capture_output=True, text=True, timeout=50, cwd=ROOT,
    )  # fmt: skip


BASE = ["--scenario", "scenarios/demo.yaml", "--timeout", "2"]


@pytest.mark.parametrize(
    ("args", "code", "needle"),
    [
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
    ],
)  # fmt: skip
def test_bad_input_is_one_clear_error(args: list[str], code: int, needle: str) -> None:
    args = [a.replace("{free}", str(free_udp_port())) for a in args]
    out = companion(*BASE, *args)
    assert out.returncode == code, out.stdout + out.stderr
    assert needle in out.stderr, out.stderr
    assert "Traceback" not in out.stderr
