"""Free UDP ports on 127.0.0.1 (probed, then released: a test binds them right after)."""

from __future__ import annotations

import socket


def free_udp_port() -> int:
    """One free UDP port on 127.0.0.1."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_block(n: int, taken: set[int] | None = None, attempts: int = 200) -> int:
    """A base port with n consecutive UDP ports free on 127.0.0.1 (probed, then released),
    none of them in `taken`, which gets them added (so one caller never hands out a port
    twice)."""
    taken = set() if taken is None else taken
    for _ in range(attempts):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            base = int(s.getsockname()[1])
        ports = set(range(base, base + n))
        if base + n >= 65000 or ports & taken:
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
