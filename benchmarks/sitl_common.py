"""Shared helpers of the SITL benchmarks (JSON out; not timed tests)."""

from __future__ import annotations

import json
import os
import platform
import socket
import sys
from pathlib import Path
from typing import Any

from scenarios import Scenario, scenario_from_dict


def scenario(count: int, physics_hz: float = 100.0) -> Scenario:
    return scenario_from_dict(
        {
            "name": "bench",
            "problem": "aoi",
            "time": {"physics_hz": physics_hz},
            "fleet": {"count": min(count, 1000), "start": "grid", "wind_sigma_m_sqrt_s": 0.5},
        }
    )


def sinks(base: int, n: int) -> list[socket.socket]:
    """Bind n UDP sockets base..base+n-1 on loopback so telemetry has somewhere to go."""
    out = []
    for k in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)
        s.bind(("127.0.0.1", base + k))
        out.append(s)
    return out


def free_base(n: int) -> int:
    import random

    for _ in range(100):
        base = random.randint(20000, 60000 - n)
        try:
            for s in sinks(base, n):
                s.close()
            return base
        except OSError:
            continue
    raise RuntimeError("no free port block")


def environment() -> dict[str, Any]:
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
    }


def emit(result: dict[str, Any], out: str | None) -> None:
    text = json.dumps(result, indent=2)
    print(text)
    if out:
        p = Path(out)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(p.suffix + ".tmp")
        tmp.write_text(text + "\n")
        tmp.replace(p)
