"""The bridge's clock in a lockstep SITL mission: simulated time, shared with the fleet.

`LockstepClock(address, uav)` joins the fleet's lockstep control port
(`uasnet sitl serve --lockstep --companions N`, protocol in docs/sitl.md): `now()` is
the simulated time the fleet last granted, `wait(seconds)` tells the fleet "nothing to do
until now + seconds" and blocks until the fleet wakes this companion, which it does as
soon as the vehicle or the radio has sent it something, or the wait is over. Time only
moves while every companion waits, so every bridge timeout is in simulated seconds and a
lockstep mission runs the same however fast the machine is.

Hooks run inside `wait`: `before_wait` ones just before the companion yields (the
runner sends the setpoint for the current instant there), `after_wake` ones as soon as
it is woken (the runner reads the vehicle's telemetry there). There is no background
thread in lockstep: everything runs in the caller's thread.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable

from autopilot_bridge.errors import BridgeError
from autopilot_bridge.urls import parse_url

HELLO_RETRY_S = 0.5
DEFAULT_JOIN_TIMEOUT_S = 10.0
DEFAULT_WAKE_TIMEOUT_S = 120.0
"""Wall seconds a wait may last before the fleet counts as gone (the fleet drops a silent
companion after 30 s and forces a stuck radio frame after 5 s, so a live fleet answers)."""


class LockstepError(BridgeError):
    """The lockstep control port is unreachable, refused us, or stopped answering."""


def parse_control_address(text: str) -> tuple[str, int]:
    """`HOST:PORT` or `udpout://HOST:PORT` -> (host, port)."""
    url = text if "://" in text else f"udpout://{text}"
    addr = parse_url(url)
    if addr.kind != "udpout":
        raise LockstepError(
            f"lockstep control address {text!r}: expected HOST:PORT or udpout://HOST:PORT"
        )
    return addr.host, addr.port


class LockstepClock:
    """A Clock (autopilot_bridge.clock) on the lockstep fleet's simulated time."""

    def __init__(
        self,
        address: str | tuple[str, int],
        uav: int,
        join_timeout_s: float = DEFAULT_JOIN_TIMEOUT_S,
        wake_timeout_s: float = DEFAULT_WAKE_TIMEOUT_S,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        self.peer = parse_control_address(address) if isinstance(address, str) else address
        self.uav = uav
        self.wake_timeout_s = wake_timeout_s
        self._wall = wall
        self.before_wait: list[Callable[[], None]] = []
        self.after_wake: list[Callable[[], None]] = []
        self.waits = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.connect(self.peer)
        except OSError as exc:
            self._sock.close()
            raise LockstepError(f"lockstep control {self._where}: {exc.strerror or exc}") from exc
        self._closed = False
        self.t = self._join(join_timeout_s)

    @property
    def _where(self) -> str:
        return f"{self.peer[0]}:{self.peer[1]}"

    def _send(self, text: str) -> None:
        try:
            self._sock.send(text.encode())
        except OSError:
            pass  # the reply wait below reports a dead fleet

    def _reply(self, timeout_s: float) -> str | None:
        """The next datagram from the fleet within timeout_s wall seconds (None: none).
        Raises ConnectionRefusedError when nobody listens on the control port (ICMP)."""
        self._sock.settimeout(max(timeout_s, 1e-3))
        try:
            return self._sock.recv(256).decode(errors="replace").strip()
        except (TimeoutError, BlockingIOError):
            return None

    def _time_from(self, reply: str) -> float:
        parts = reply.split()
        if parts and parts[0] == "error":
            raise LockstepError(f"lockstep control {self._where} refused: {reply}")
        if len(parts) != 2 or parts[0] != "time":
            raise LockstepError(f"lockstep control {self._where}: unexpected reply {reply!r}")
        t = float(parts[1])
        if not math.isfinite(t):
            raise LockstepError(f"lockstep control {self._where}: bad time {parts[1]!r}")
        return t

    def _join(self, timeout_s: float) -> float:
        deadline = self._wall() + timeout_s
        while self._wall() < deadline:
            self._send(f"hello {self.uav}")
            try:
                reply = self._reply(min(HELLO_RETRY_S, deadline - self._wall()))
            except ConnectionRefusedError:  # not listening yet: the fleet may be starting
                time.sleep(min(HELLO_RETRY_S, max(deadline - self._wall(), 0.0)))
                continue
            if reply is not None:
                return self._time_from(reply)
        self._sock.close()
        raise LockstepError(
            f"no answer from the lockstep control port {self._where} within {timeout_s:g} s: "
            "is `uasnet sitl serve --lockstep --companions N` running there?"
        )

    # ------------------------------------------------------------------ Clock
    def now(self) -> float:
        return self.t

    def wait(self, seconds: float, fileno: int | None = None) -> None:
        """Yield to the fleet until now + seconds, or until something arrives for us (at
        least one physics step unless something arrives)."""
        if self._closed:
            raise LockstepError("the lockstep clock is closed")
        for fn in self.before_wait:
            fn()
        until = self.t + max(float(seconds), 0.0)
        self._send(f"wait {until!r}")
        deadline = self._wall() + self.wake_timeout_s
        while True:
            try:
                reply = self._reply(deadline - self._wall())
            except ConnectionRefusedError:
                raise LockstepError(
                    f"the lockstep fleet at {self._where} is gone (its control port is closed)"
                ) from None
            if reply is not None:
                break
            if self._wall() >= deadline:
                raise LockstepError(
                    f"the lockstep fleet at {self._where} did not wake us within "
                    f"{self.wake_timeout_s:g} s (wall): it stopped or hangs"
                )
        self.t = self._time_from(reply)
        self.waits += 1
        for fn in self.after_wake:
            fn()

    def close(self) -> None:
        """Leave the lockstep (time stops waiting for us)."""
        if self._closed:
            return
        self._closed = True
        self._send("bye")
        self._sock.close()

    def __enter__(self) -> LockstepClock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
