"""The sensor-radio endpoint: one MAVLink component per UAV over UDP, all on one shared World.

Radio k is system 1+k, component RADIO_COMPID (158, MAV_COMP_ID_PERIPHERAL), bound
to bind_address:base_port+k (base_port 0: ephemeral ports, see `addresses`). It
answers whoever talks to it (the companion connects with udpout) and sends those
peers a HEARTBEAT at 1 Hz of wall time (MAV_TYPE_GENERIC, MAV_AUTOPILOT_INVALID,
no CUSTOM_MODE_ENABLED). The frame logic is sitl.radio.frames.FrameEngine; this
module only moves messages. Driven either by `serve()` (its own loop) or by a host
(the SITL fleet) calling `poll()` when a socket is readable and `tick()` often.
"""

from __future__ import annotations

import ipaddress
import selectors
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavproto.radio_dialect import RADIO_COMPID, SENSOR_NONE, load_dialect
from mavproto.udp import bind_udp
from scenarios.schema import Problem, Scenario
from sitl.clock import Clock
from sitl.model.interface import NO_SENSOR
from sitl.radio.frames import (
    DEFAULT_WINDOW_FRACTION,
    Beacon,
    FrameEngine,
    FrameRecord,
    RadioStats,
    VehicleProvider,
)
from sitl.radio.messages import MessageBuilder
from sitl.radio.wire import Wire, WireStats

Addr = tuple[str, int]
DEFAULT_BASE_PORT = 24600
"""Radio k binds base_port + k (clear of PX4's 14540+k, 14550, 14580+k and 18570+k)."""
MAX_PEERS = 4
PEER_TIMEOUT_S = 10.0
MAX_DATAGRAMS_PER_POLL = 256


class RadioError(OSError):
    """The radio cannot be opened (e.g. the port is in use, or a non-loopback address)."""


class FunctionClock:
    """A Clock read from a function, e.g. the fleet's own simulated time (`lambda: fleet.time_s`).

    Never asks to wait: its host calls `tick()` at every physics step, which meets the
    radio's deadlines to within one step."""

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now

    def now(self) -> float:
        return self._now()

    def wall_delay_until(self, sim_t: float) -> float:
        return 0.0


@dataclass(frozen=True)
class RadioConfig:
    bind_address: str = "127.0.0.1"
    base_port: int = DEFAULT_BASE_PORT
    """Radio k binds base_port + k; 0 binds ephemeral ports."""
    lockstep: bool = True
    """Lockstep: a frame is resolved when every UAV has beaconed. Real time: also when the
    beacon window closes."""
    window_fraction: float = DEFAULT_WINDOW_FRACTION
    heartbeat_period_s: float = 1.0
    """Wall seconds between heartbeats."""
    strict: bool = False
    """Raise on an error while handling a message instead of counting it (tests)."""


def _is_loopback(addr: str) -> bool:
    try:
        return ipaddress.ip_address(addr).is_loopback
    except ValueError:
        return addr == "localhost"


class RadioLink:
    """The UDP socket and MAVLink framing of one UAV's radio."""

    def __init__(self, uav: int, bind: Addr, dialect: Any, wall: Callable[[], float]) -> None:
        self.uav = uav
        self.sock = bind_udp(bind, f"radio {uav}", RadioError)
        self.address: Addr = self.sock.getsockname()
        self.wire = Wire(dialect, 1 + uav, RADIO_COMPID)
        self.peers: dict[Addr, float] = {}
        self._wall = wall
        self.sent = 0
        """Datagrams sent (a lockstep host wakes this UAV's companion when it grows)."""
        self.send_errors = 0

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self) -> list[tuple[Any, Addr]]:
        out = []
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                data, addr = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                continue  # ICMP errors from earlier sends
            msgs = self.wire.unpack(data)
            if msgs:
                self.peers[addr] = self._wall()
                if len(self.peers) > MAX_PEERS:
                    del self.peers[min(self.peers, key=self.peers.__getitem__)]
            out += [(m, addr) for m in msgs]
        return out

    def send(self, msg: Any, to: Addr | None = None) -> None:
        """To one address, or to every recent peer."""
        self._send(self.wire.pack(msg), to)

    def _send(self, buf: bytes, to: Addr | None) -> None:
        for peer in [to] if to is not None else list(self.peers):
            try:
                self.sock.sendto(buf, peer)
                self.sent += 1
            except OSError:
                self.send_errors += 1

    def heartbeat(self) -> None:
        now = self._wall()
        for peer, seen in list(self.peers.items()):
            if now - seen > PEER_TIMEOUT_S:
                del self.peers[peer]
        if self.peers:
            self._send(self.wire.heartbeat(), None)

    def close(self) -> None:
        self.sock.close()


class RadioEndpoint:
    """Every UAV's radio, one shared World (batch 1) stepped at the frame boundaries.

    provider() returns the fleet's actual (position_ned_m (I, 3), velocity_ned_m_s (I, 3));
    clock is the SITL's frame clock (LockstepClock or ScaledClock: simulated seconds)."""

    def __init__(
        self,
        scenario: Scenario,
        provider: VehicleProvider,
        clock: Clock,
        config: RadioConfig | None = None,
        on_frame: Callable[[FrameRecord], None] | None = None,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = cfg = config or RadioConfig()
        if not _is_loopback(cfg.bind_address):
            raise RadioError(
                f"the sensor radio binds to loopback only (got {cfg.bind_address}): its links "
                "are unsigned"
            )
        self.scenario = scenario
        self.clock = clock
        self.dialect = load_dialect()
        self.engine = FrameEngine(
            scenario,
            provider,
            MessageBuilder(self.dialect),
            lockstep=cfg.lockstep,
            window_fraction=cfg.window_fraction,
            on_frame=on_frame,
        )
        self._wall = wall
        self._next_heartbeat = wall()
        self._reply_to: dict[int, Addr] = {}  # where each UAV's last beacon came from
        self._pending_scans: dict[int, tuple[int, Addr]] = {}  # scans of a future frame
        self.handler_errors = 0
        self.links: list[RadioLink] = []
        try:
            for k in range(self.engine.n_uav):
                port = cfg.base_port + k if cfg.base_port else 0
                self.links.append(RadioLink(k, (cfg.bind_address, port), self.dialect, wall))
        except BaseException:
            self.close()
            raise
        self._handlers = {
            "UASNET_RADIO_SCAN": self._on_scan,
            "UASNET_BEACON": self._on_beacon,
            "UASNET_DATA_ACK": self._on_ack,
            "UASNET_SURVEY_REQUEST": self._on_survey,
        }

    # --------------------------------------------------------------- public
    @property
    def addresses(self) -> list[Addr]:
        """(host, port) of each UAV's radio."""
        return [link.address for link in self.links]

    @property
    def sockets(self) -> list[socket.socket]:
        """The radios' sockets, for a host's selector (call `poll()` when one is readable)."""
        return [link.sock for link in self.links]

    @property
    def stats(self) -> RadioStats:
        return self.engine.stats

    @property
    def wire_stats(self) -> list[WireStats]:
        return [link.wire.stats for link in self.links]

    @property
    def records(self) -> list[FrameRecord]:
        return self.engine.records

    @property
    def holding(self) -> bool:
        """Lockstep: the current frame waits for beacons (don't move the clock past it)."""
        return self.engine.holding

    @property
    def done(self) -> bool:
        return self.engine.done

    @property
    def frame(self) -> int:
        return self.engine.world.frame

    def start_episode(self, seed: int) -> None:
        """Reset the world with `seed`, the vehicles where the provider says; frame 0 starts now."""
        self.engine.start(seed, self.clock.now())

    def tick(self) -> None:
        """Heartbeats, the beacon window, frame boundaries (call it at least every few ms)."""
        now = self._wall()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + self.config.heartbeat_period_s
            for link in self.links:
                link.heartbeat()
        if self.engine.current is not None:
            self._advance()

    def poll(self) -> int:
        """Read and answer every waiting message; returns how many were handled."""
        self.tick()
        n = 0
        for link in self.links:
            for msg, addr in link.receive():
                n += 1
                handler = self._handlers.get(msg.get_type())
                if handler is None:
                    continue
                try:
                    handler(link, msg, addr)
                except Exception:
                    if self.config.strict:
                        raise
                    self.handler_errors += 1
        self.tick()
        return n

    def set_absent(self, uav: int) -> None:
        """UAV `uav` has no companion any more (it died or left): frames no longer wait for
        its beacon (lockstep), it does nothing in them."""
        self.engine.set_absent(uav)
        self._advance()

    def force_resolve(self) -> None:
        """Resolve the current frame now; the UAVs that did not beacon do nothing."""
        self._send_all(self.engine.force_resolve(self.clock.now()))
        self._advance()

    def serve(self, should_stop: Callable[[], bool], max_wait_s: float = 0.01) -> None:
        """Own loop: answer messages as they come, act on deadlines, until should_stop()."""
        sel = selectors.DefaultSelector()
        for link in self.links:
            sel.register(link.sock, selectors.EVENT_READ)
        try:
            while not should_stop():
                sel.select(timeout=self._wait_s(max_wait_s))
                self.poll()
        finally:
            sel.close()

    def close(self) -> None:
        self.engine.flush_acks()
        for link in self.links:
            link.close()
        self.links = []

    # ------------------------------------------------------------- internal
    def _wait_s(self, max_wait_s: float) -> float:
        deadline = self.engine.next_deadline()
        wait = max_wait_s
        if deadline is not None and self.clock.now() < deadline:
            delay = self.clock.wall_delay_until(deadline)
            if delay > 0:
                wait = min(wait, delay)
        elif deadline is not None:
            wait = 0.0
        return min(wait, max(0.0, self._next_heartbeat - self._wall()))

    def _send_all(self, out: list[tuple[int, Any]]) -> None:
        for uav, msg in out:
            self.links[uav].send(msg, self._reply_to.get(uav))

    def _advance(self) -> None:
        """Resolve / begin frames as due, then answer the scans that waited for a new frame."""
        self._send_all(self.engine.advance(self.clock.now()))
        f = self.engine.current
        if self._pending_scans and f is not None:
            for uav, (min_frame, addr) in list(self._pending_scans.items()):
                if f.index >= min_frame:
                    del self._pending_scans[uav]
                    self._answer_scan(self.links[uav], min_frame, addr)

    def _answer_scan(self, link: RadioLink, min_frame: int, addr: Addr) -> bool:
        msgs = self.engine.scan(link.uav, min_frame)
        for m in msgs:
            link.send(m, addr)
        return bool(msgs)

    def _on_scan(self, link: RadioLink, msg: Any, addr: Addr) -> None:
        self._advance()  # the boundary may just have passed
        if not self._answer_scan(link, int(msg.frame_index), addr):
            # a scan for a frame that has not begun: answered the moment it begins
            self._pending_scans[link.uav] = (int(msg.frame_index), addr)

    def _on_beacon(self, link: RadioLink, msg: Any, addr: Addr) -> None:
        sensor = NO_SENSOR if msg.sensor_id == SENSOR_NONE else int(msg.sensor_id)
        b = Beacon(
            sensor,
            int(msg.modulation),
            float(msg.speed_m_s),
            (float(msg.velocity_n_m_s), float(msg.velocity_e_m_s)),
        )
        verdict, msgs = self.engine.beacon(link.uav, int(msg.frame_index), b)
        if verdict == "accepted":  # results go where the frame's beacon came from
            self._reply_to[link.uav] = addr
        for m in msgs:
            link.send(m, addr)
        self._advance()

    def _on_ack(self, link: RadioLink, msg: Any, addr: Addr) -> None:
        self.engine.ack(link.uav, int(msg.frame_index), int(msg.sensor_id))

    def _on_survey(self, link: RadioLink, msg: Any, addr: Addr) -> None:
        w = self.engine.world
        problem = int(self.scenario.problem is Problem.AOI)
        for m in self.engine.builder.survey(w.sensors_ne, w.n_uav, link.uav, problem, w.dt):
            link.send(m, addr)
