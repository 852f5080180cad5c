"""Free UDP ports on 127.0.0.1 (probed, then released: the process that binds them comes later).

A probed port stays free only until someone else binds it. The kernel hands out ports to
every `bind(port 0)` from its ephemeral range (/proc/sys/net/ipv4/ip_local_port_range), and
those happen all the time here (every test socket, every other suite running beside this
one), so the ports are drawn at random below that range instead, where nobody gets a port
without asking for it by number; only when there is no room below it do they come from the
kernel.

Under pytest-xdist (`make test` runs two workers) each worker draws from its own window of
that range, so two workers never probe the same port: a block with its offsets lies wholly
inside its worker's window. pytest-xdist names the worker in the environment
(PYTEST_XDIST_WORKER "gw0", "gw1", ... and PYTEST_XDIST_WORKER_COUNT).
"""

from __future__ import annotations

import os
import random
import socket
from pathlib import Path

from scenarios.schema import PX4_API_LOCAL_OFFSET, PX4_GCS_LOCAL_OFFSET

LOWEST = 20_000
"""Clear of the well-known MAVLink ports (14540-14600, 14550, 18570-18600)."""
OFFSET_ROOM = 4_100
"""Room above a block for the offsets a SITL adds to it (PX4's API + 40, GCS + 4020)."""
MIN_BASES = 1_000
"""The fewest base ports a pytest-xdist worker's window must offer (its blocks' offsets need
OFFSET_ROOM more above them)."""
AVOID = range(24_590, 24_620)
"""The sensor radio's default ports (24600 + k)."""
_draw = random.SystemRandom()


def ephemeral_low() -> int:
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32_768  # Linux's default


def worker_window(low: int, high: int, environ: dict[str, str] | None = None) -> tuple[int, int]:
    """The part [low, high) of the port range that this pytest-xdist worker draws from: all of
    it outside xdist, else the worker's own equal share."""
    env = os.environ if environ is None else environ
    worker = env.get("PYTEST_XDIST_WORKER", "")
    count = int(env.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if count <= 1 or not worker.startswith("gw"):
        return low, high
    width = (high - low) // count
    if width < OFFSET_ROOM + MIN_BASES:
        raise RuntimeError(
            f"{count} pytest-xdist workers leave {width} ports each below the ephemeral range; "
            f"the port harness needs {OFFSET_ROOM + MIN_BASES} per worker (use fewer workers)"
        )
    index = int(worker[2:])
    return low + index * width, low + (index + 1) * width


def _kernel_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    """One free UDP port on 127.0.0.1."""
    return free_udp_block(1)


def free_udp_block(
    n: int, taken: set[int] | None = None, attempts: int = 200, offsets: tuple[int, ...] = (0,)
) -> int:
    """A base port with the n consecutive UDP ports base + o + k (k < n) free on 127.0.0.1 for
    every o in `offsets` (probed, then released), none of them in `taken`, which gets them
    added (so one caller never hands out a port twice)."""
    taken = set() if taken is None else taken
    low, high = worker_window(LOWEST, ephemeral_low())
    top = high - OFFSET_ROOM - n
    for _ in range(attempts):
        base = _draw.randrange(low, top) if top > low else _kernel_port()
        ports = {base + o + k for o in offsets for k in range(n)}
        if max(ports) >= 65000 or ports & taken or any(p in AVOID for p in ports):
            continue
        socks = []
        try:
            for port in sorted(ports):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", port))
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
        taken |= ports
        return base
    raise RuntimeError("no free block of UDP ports on 127.0.0.1")


def free_api_block(n: int, taken: set[int]) -> int:
    """An API base port for n vehicles that bind PX4's layout (vehicle k: base + 40 + k, its
    partner base + k): every port of both blocks free and added to `taken`."""
    return free_udp_block(n, taken, offsets=(0, PX4_API_LOCAL_OFFSET))


def free_gcs_port(n: int, taken: set[int]) -> int:
    """A GCS port for n vehicles that bind PX4's layout (vehicle k: port + 4020 + k): all of
    them free and added to `taken`."""
    return free_udp_block(n, taken, offsets=(0, PX4_GCS_LOCAL_OFFSET))
