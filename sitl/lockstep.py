"""Lockstep time for a SITL mission: the fleet's clock moves only while every companion waits.

A companion computer in lockstep (autopilot_bridge.lockstep.LockstepClock) does its work
at one simulated instant, then tells the fleet until when it has nothing to do; the
fleet advances one physics step at a time once every companion is waiting, and wakes a
companion as soon as its vehicle or its radio has sent it something (telemetry every
step, a command's ACK, the radio's scan of a new frame) or its wait is over. So the
companions see the same messages at the same simulated times however fast the machine
is: a lockstep mission is deterministic, and the companion can control at the physics
rate.

Protocol: UDP text datagrams on the control port, one command per datagram.

    companion -> fleet   "hello K"    join as UAV K's companion        -> "time T"
                         "wait U"     idle until simulated time U, or until something
                                      arrives for me                    -> "time T" (later)
                         "bye"        leave (time no longer waits for me)
    anyone    -> fleet   "drop K"     UAV K's companion is gone (its process exited)
                         "time"       -> "ok T"
                         "quit"       -> "bye"
                         "fault ..."  link faults (sitl.control)

T and U are seconds of simulated time, written exactly (Python's float repr). Time
does not move before `expected` companions have joined, nor after every one has left.
A wait always lasts at least one physics step unless something arrives, so "wait U"
with U <= T means "until the next step". A companion that leaves (or is dropped: awake
and silent for `silence_s` wall seconds, or "drop K") no longer holds time back, and the
radio stops waiting for its UAV's beacon; its vehicle flies on, and its failsafe acts
when the setpoints stop. If every companion waits at a radio frame that still lacks a
beacon and nothing is on its way, the frame is resolved after `radio_wait_s` wall
seconds with the silent UAVs idle (`stats.forced_frames`).

Ordering: a wake-up leaves after the telemetry it follows, and a companion's "wait" after
the setpoints it sent, each on another socket. Over loopback, Linux hands a UDP datagram
to the receiving socket within the sending call, so they arrive in that order. Across a
real network they might not: a late setpoint then acts one physics step later, and a run
stays valid but may not repeat to the last bit.
"""

from __future__ import annotations

import selectors
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from mavproto.udp import bind_udp
from sitl.control import fault_command

if TYPE_CHECKING:
    from sitl.fleet import Fleet

Addr = tuple[str, int]
TIME_EPS_S = 1e-9
"""A wait until U is over at simulated time t >= U - this (float sums of physics steps)."""
DEFAULT_SILENCE_S = 30.0
DEFAULT_RADIO_WAIT_S = 5.0
SELECT_PERIOD_S = 0.05


def bind_control(bind: str, port: int) -> socket.socket:
    """The control port's socket (non-blocking); OSError with a clear message if taken."""
    return bind_udp((bind, port), "the lockstep control port")


@dataclass
class Member:
    uav: int
    addr: Addr
    waiting: bool = False
    until_s: float = 0.0
    since_s: float = 0.0
    """Simulated time when the current wait began."""
    mark: int = 0
    """Datagrams sent to this companion up to its last wake-up."""
    awake_since: float = 0.0
    """Wall time (monotonic) of the last wake-up or message."""


@dataclass
class HubStats:
    wakeups: int = 0
    steps: int = 0
    forced_frames: int = 0
    dropped: list[tuple[int, str]] = field(default_factory=list)
    """(UAV, why) of every companion that left or was dropped."""


class LockstepHub:
    """Drives `fleet` in lockstep with `expected` companions over the control socket."""

    def __init__(
        self,
        fleet: Fleet,
        sock: socket.socket,
        expected: int,
        radio_wait_s: float = DEFAULT_RADIO_WAIT_S,
        silence_s: float = DEFAULT_SILENCE_S,
        wall: Callable[[], float] = time.monotonic,
        log: Callable[[str], None] | None = None,
    ) -> None:
        if not 1 <= expected <= fleet.n:
            raise ValueError(f"expected companions must be in 1..{fleet.n}, got {expected}")
        self.fleet = fleet
        self.sock = sock
        self.expected = expected
        self.radio_wait_s = radio_wait_s
        self.silence_s = silence_s
        self._wall = wall
        self._log = log or (lambda line: None)
        self.members: dict[int, Member] = {}
        self.joined: set[int] = set()
        self.gone: set[int] = set()
        self.stats = HubStats()
        self.quit = False

    # ------------------------------------------------------------- protocol
    def _sent_to(self, uav: int) -> int:
        n = self.fleet.endpoints[uav].links[0].stats.sent
        radio = self.fleet.radio
        if radio is not None:
            n += radio.endpoint.links[uav].sent
        return n

    def _send(self, text: str, addr: Addr) -> None:
        try:
            self.sock.sendto(text.encode(), addr)
        except OSError:
            pass  # the companion is gone; it will be dropped when its process exit is seen

    def _member_at(self, addr: Addr) -> Member | None:
        for m in self.members.values():
            if m.addr == addr:
                return m
        return None

    def handle(self, line: str, addr: Addr) -> str | None:
        """One command; returns the immediate reply (None: a wait, answered later)."""
        parts = line.split()
        if not parts:
            return "error empty command"
        cmd, args = parts[0], parts[1:]
        t = self.fleet.time_s
        if cmd == "time" and not args:
            return f"ok {t!r}"
        if cmd == "quit" and not args:
            self.quit = True
            return "bye"
        if cmd in ("hello", "drop") and len(args) == 1:
            try:
                uav = int(args[0])
            except ValueError:
                return f"error {cmd} needs a UAV index, got {args[0]!r}"
            if not 0 <= uav < self.fleet.n:
                return f"error UAV index {uav} is not in 0..{self.fleet.n - 1}"
            if cmd == "drop":
                self.leave(uav, "dropped by the mission")
                return f"ok {t!r}"
            self.members[uav] = Member(uav, addr, mark=self._sent_to(uav), awake_since=self._wall())
            self.joined.add(uav)
            self.gone.discard(uav)
            self._log(f"companion of UAV {uav} joined at t = {t:.3f} s")
            return f"time {t!r}"
        member = self._member_at(addr)
        if cmd == "bye" and not args:
            if member is not None:
                self.leave(member.uav, "left")
            return None
        if cmd == "wait" and len(args) == 1:
            if member is None:
                return "error not a companion: send 'hello K' first"
            try:
                until = float(args[0])
            except ValueError:
                return f"error wait needs a simulated time in seconds, got {args[0]!r}"
            member.waiting, member.until_s, member.since_s = True, until, t
            return None
        if cmd == "fault":
            return fault_command(self.fleet, args)
        if cmd == "step":
            return "error time is driven by the companions here (serve --companions)"
        return f"error unknown command {line.strip()[:40]!r}"

    def leave(self, uav: int, why: str) -> None:
        """UAV `uav`'s companion is gone: time and the radio stop waiting for it."""
        self.joined.add(uav)  # a companion that died before joining counts as having come
        if uav in self.gone:
            return
        self.gone.add(uav)
        self.members.pop(uav, None)
        self.stats.dropped.append((uav, why))
        if self.fleet.radio is not None:
            self.fleet.radio.set_absent(uav)
        self._log(f"companion of UAV {uav} {why} at t = {self.fleet.time_s:.3f} s")

    # ----------------------------------------------------------------- loop
    def _read_control(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(256)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue
            member = self._member_at(addr)
            if member is not None:
                member.awake_since = self._wall()
            reply = self.handle(data.decode(errors="replace"), addr)
            if reply is not None:
                self._send(reply, addr)

    def _wake(self) -> None:
        t = self.fleet.time_s
        for m in self.members.values():
            if not m.waiting:
                continue
            sent = self._sent_to(m.uav)
            if sent != m.mark or (t > m.since_s and t >= m.until_s - TIME_EPS_S):
                m.waiting, m.mark, m.awake_since = False, sent, self._wall()
                self.stats.wakeups += 1
                self._send(f"time {t!r}", m.addr)

    def _drop_silent(self) -> None:
        now = self._wall()
        for m in list(self.members.values()):
            if not m.waiting and now - m.awake_since > self.silence_s:
                self.leave(m.uav, f"silent for {self.silence_s:g} s (wall) and dropped")

    @property
    def ready(self) -> bool:
        """Every expected companion has come, some are still here, and all of them wait."""
        return (
            len(self.joined) >= self.expected
            and bool(self.members)
            and all(m.waiting for m in self.members.values())
        )

    def serve(
        self,
        should_stop: Callable[[], bool],
        duration_s: float | None = None,
        on_tick: Callable[[Fleet], None] | None = None,
    ) -> None:
        """Run until should_stop(), "quit", or simulated time duration_s. `on_tick(fleet)`
        runs after every physics step, as in `Fleet.run_realtime` (e.g. fault injection at
        a given simulated instant)."""
        fleet = self.fleet
        sel = selectors.DefaultSelector()
        sel.register(self.sock, selectors.EVENT_READ)
        for ep in fleet.endpoints:
            for link in ep.links:
                sel.register(link.sock, selectors.EVENT_READ)
        if fleet.radio is not None:
            for s in fleet.radio.endpoint.sockets:
                sel.register(s, selectors.EVENT_READ)
        stalled_since: float | None = None
        try:
            while not (self.quit or should_stop()):
                if duration_s is not None and fleet.time_s >= duration_s - TIME_EPS_S:
                    break
                self._read_control()
                fleet.poll()
                self._wake()
                self._drop_silent()
                if self.ready:
                    if not fleet.held:
                        fleet.tick(poll=False)
                        self.stats.steps += 1
                        if on_tick is not None:
                            on_tick(fleet)
                        stalled_since = None
                        if fleet.stats.ticks % 100 == 0:
                            for tl in fleet.tlogs:
                                tl.flush()
                        continue
                    now = self._wall()
                    stalled_since = stalled_since or now
                    if now - stalled_since >= self.radio_wait_s and fleet.radio is not None:
                        fleet.radio.endpoint.force_resolve()
                        self.stats.forced_frames += 1
                        self._log(
                            f"radio frame {fleet.radio.frame} resolved without every beacon "
                            f"after {self.radio_wait_s:g} s (wall) with every companion waiting"
                        )
                        stalled_since = None
                        continue
                else:
                    stalled_since = None
                sel.select(timeout=SELECT_PERIOD_S)
        finally:
            sel.close()
