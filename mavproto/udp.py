"""Binding a UDP socket, with an error that says what could not be bound where."""

from __future__ import annotations

import socket
from collections.abc import Callable

Address = tuple[str, int]


def bind_udp(
    address: Address,
    what: str,
    error: Callable[[str], Exception] = OSError,
    receive_buffer_bytes: int | None = None,
) -> socket.socket:
    """A non-blocking UDP socket bound to `address` (port 0: any free port).

    On failure the socket is closed and `error("cannot bind WHAT to HOST:PORT: why")` raised:
    a port in use, an address not on this machine, or a port outside 0..65535.
    """
    host, port = address
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        if receive_buffer_bytes is not None:
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer_bytes)
            except OSError:
                pass  # the kernel's limit applies instead
        sock.bind((host, port))
    except (OSError, OverflowError, TypeError) as exc:
        sock.close()
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise error(f"cannot bind {what} to {host}:{port}: {why}") from exc
    sock.setblocking(False)
    return sock
