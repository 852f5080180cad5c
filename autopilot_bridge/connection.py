"""The MAVLink link to one vehicle: transport, our heartbeat, the vehicle's heartbeat watchdog.

pymavlink provides the transport (UDP in/out, serial) and the MAVLink 2 codec.
Protocol logic lives in small state machines (`Handler`): the connection feeds
each incoming message and a clock value to every registered handler, sends
what they return, and drops the ones that are done. Everything runs in
`spin_once`; `spin_until` repeats it until a condition holds or a timeout
passes (never forever). A background thread can do the spinning instead
(`start_background`), e.g. to keep a setpoint stream going while the caller
blocks on something else.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any, Protocol, TypedDict

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.clock import Clock, MonotonicClock
from autopilot_bridge.errors import ConnectionFailed, LinkLost, VehicleNotFound
from autopilot_bridge.urls import LinkAddress, parse_url
from mavproto.signing import (
    SignatureVerifier,
    SigningKeyError,
    check_key,
    keep_timestamp_current,
    sign_outgoing,
)


class Message(Protocol):
    """A decoded pymavlink message (`MAVLink_message` of the common dialect or of the radio's).

    pymavlink ships no type information, so this names what the bridge calls on one; its
    fields (`msg.custom_mode`, `msg.x`, ...) differ per message type and read as Any.
    """

    def get_type(self) -> str: ...

    def get_msgId(self) -> int: ...

    def get_srcSystem(self) -> int: ...

    def get_srcComponent(self) -> int: ...

    def get_msgbuf(self) -> bytearray: ...

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes: ...

    def __getattr__(self, name: str) -> Any: ...


ONBOARD_COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
DEFAULT_LINK_TIMEOUT_S = 3.0  # as MAVSDK: a system is gone after 3 s without heartbeat
DEFAULT_HEARTBEAT_PERIOD_S = 1.0
POLL_PERIOD_S = 0.005
MAX_READS_PER_SPIN = 256
_NOT_A_VEHICLE_TYPES = frozenset(
    {
        mavlink.MAV_TYPE_GCS,
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink.MAV_TYPE_GIMBAL,
        mavlink.MAV_TYPE_ADSB,
        mavlink.MAV_TYPE_CAMERA,
        mavlink.MAV_TYPE_CHARGING_STATION,
        mavlink.MAV_TYPE_FLARM,
        mavlink.MAV_TYPE_SERVO,
        mavlink.MAV_TYPE_ODID,
    }
)


class Handler(Protocol):
    """A protocol state machine the connection drives."""

    @property
    def done(self) -> bool:
        """True once it needs no more messages (the connection then drops it)."""
        ...

    def on_message(self, msg: Message, now: float) -> list[Message]:
        """React to one incoming message; returns the messages to send."""
        ...

    def tick(self, now: float) -> list[Message]:
        """Time has passed; returns the messages to send (retransmissions, stream)."""
        ...


class LinkState(Enum):
    WAITING = "waiting"  # no vehicle heartbeat yet
    CONNECTED = "connected"
    LOST = "lost"  # heartbeat missing for longer than the timeout


def is_autopilot_heartbeat(msg: Message) -> bool:
    """A HEARTBEAT from a flight controller (not a GCS, companion, camera, radio, ...)."""
    return (
        msg.get_type() == "HEARTBEAT"
        and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
        and msg.type not in _NOT_A_VEHICLE_TYPES
    )


@dataclass
class HeartbeatWatchdog:
    """Link-loss detection from the vehicle's heartbeat. Pure: fed messages and clock values.

    The first autopilot heartbeat (from `target_system` if given) picks the vehicle;
    after that only its heartbeats count.
    """

    timeout_s: float = DEFAULT_LINK_TIMEOUT_S
    target_system: int | None = None
    target_component: int | None = None
    last_heartbeat_s: float | None = None
    heartbeat: Message | None = None
    losses: int = 0
    _lost: bool = False

    def on_message(self, msg: Message, now: float) -> bool:
        """True if msg is the vehicle's heartbeat."""
        if not is_autopilot_heartbeat(msg):
            return False
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if self.target_system is not None and sysid != self.target_system:
            return False
        if self.target_component is not None and compid != self.target_component:
            return False
        self.target_system, self.target_component = sysid, compid
        self.last_heartbeat_s = now
        self.heartbeat = msg
        self._lost = False
        return True

    def state(self, now: float) -> LinkState:
        if self.last_heartbeat_s is None:
            return LinkState.WAITING
        if now - self.last_heartbeat_s > self.timeout_s:
            return LinkState.LOST
        return LinkState.CONNECTED

    def check(self, now: float) -> bool:
        """True exactly once per loss: when the heartbeat has just timed out."""
        if self.state(now) is LinkState.LOST and not self._lost:
            self._lost = True
            self.losses += 1
            return True
        return False


@dataclass
class LinkStats:
    received: int = 0
    sent: int = 0
    bad_data: int = 0
    rejected_signing: int = 0
    send_errors: int = 0


class ConnectionOptions(TypedDict, total=False):
    """The keyword arguments of `Connection` (as `Vehicle.connect` passes them on)."""

    source_system: int
    source_component: int
    target_system: int | None
    signing_key: bytes | str | None
    clock: Clock | None
    wall: Callable[[], float]
    heartbeat_period_s: float
    link_timeout_s: float


class Connection:
    """One MAVLink 2 link to one vehicle, seen from the companion computer.

    url: `udpin://HOST:PORT`, `udpout://HOST:PORT` or `serial:///dev/DEVICE:BAUD`.
    source_system: our system id; components of one vehicle share it, so by default the
    vehicle's (1 for a single PX4). We are component 191 (MAV_COMP_ID_ONBOARD_COMPUTER)
    and say MAV_TYPE_ONBOARD_CONTROLLER in our heartbeat.
    signing_key: 32 bytes (or 64 hex characters): sign everything we send and accept only
    frames signed with it (RADIO_STATUS excepted, as the spec allows).
    """

    def __init__(
        self,
        url: str | LinkAddress,
        *,
        source_system: int = 1,
        source_component: int = ONBOARD_COMPONENT_ID,
        target_system: int | None = None,
        signing_key: bytes | str | None = None,
        clock: Clock | None = None,
        wall: Callable[[], float] = time.time,
        heartbeat_period_s: float = DEFAULT_HEARTBEAT_PERIOD_S,
        link_timeout_s: float = DEFAULT_LINK_TIMEOUT_S,
    ) -> None:
        self.address = url if isinstance(url, LinkAddress) else parse_url(url)
        if not 1 <= source_system <= 255 or not 1 <= source_component <= 255:
            raise ValueError("source_system and source_component must be in 1..255")
        if not heartbeat_period_s > 0 or not link_timeout_s > 0:
            raise ValueError("heartbeat_period_s and link_timeout_s must be > 0")
        self.clock: Clock = clock or MonotonicClock()
        self._wall = wall
        self.heartbeat_period_s = heartbeat_period_s
        self.watchdog = HeartbeatWatchdog(link_timeout_s, target_system)
        self.stats = LinkStats()
        self._tx = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._tx.robust_parsing = True
        self._rx = self._fresh_parser()
        self._verifier: SignatureVerifier | None = None
        if signing_key is not None:
            try:
                key = check_key(signing_key)
            except SigningKeyError as exc:
                raise ConnectionFailed(f"{self.address}: {exc}") from exc
            sign_outgoing(self._tx, key, wall)
            self._verifier = SignatureVerifier(key, wall)
        self._handlers: list[Handler] = []
        self._listeners: list[Callable[[Message, float], None]] = []
        self._link_lost_callbacks: list[Callable[[float], None]] = []
        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._next_heartbeat = -float("inf")
        self._closed = False
        self.last_received: dict[str, Message] = {}
        self._transport = self._open()

    # ------------------------------------------------------------------ transport
    def _open(self) -> mavutil.mavfile:
        a = self.address
        try:
            if a.kind == "serial":
                return mavutil.mavlink_connection(a.device, baud=a.baud, autoreconnect=False)
            return mavutil.mavlink_connection(a.pymavlink_device(), input=a.kind == "udpin")
        except OSError as exc:
            raise ConnectionFailed(f"cannot open {a}: {exc.strerror or exc}") from exc
        except Exception as exc:  # pyserial raises SerialException (not OSError) for a bad device
            raise ConnectionFailed(f"cannot open {a}: {exc}") from exc

    def _fresh_parser(self) -> mavlink.MAVLink:
        rx = mavlink.MAVLink(None, srcSystem=self._tx.srcSystem, srcComponent=self._tx.srcComponent)
        rx.robust_parsing = True
        return rx

    @property
    def local_port(self) -> int | None:
        """The UDP port we are bound to (useful with udpin://...:0), None for serial."""
        sock = getattr(self._transport, "port", None)
        if sock is None:
            return None
        try:
            return int(sock.getsockname()[1])
        except (AttributeError, OSError):
            return None

    @property
    def fileno(self) -> int | None:
        fd = getattr(self._transport, "fd", None)
        return fd if isinstance(fd, int) else None

    @property
    def source_system(self) -> int:
        return int(self._tx.srcSystem)

    @property
    def source_component(self) -> int:
        return int(self._tx.srcComponent)

    @property
    def signing(self) -> bool:
        return self._verifier is not None

    def send(self, msg: Message) -> None:
        """Encode (and sign) one message and send it."""
        with self._lock:
            if self._closed:
                raise ConnectionFailed(f"{self.address}: connection is closed")
            tx = self._tx
            keep_timestamp_current(tx, self._wall)
            buf = msg.pack(tx)
            tx.seq = (tx.seq + 1) % 256
            try:
                self._transport.write(buf)
                self.stats.sent += 1
            except OSError:
                self.stats.send_errors += 1  # UDP is lossy; the protocols retransmit

    def _read(self) -> list[Message]:
        out: list[Message] = []
        for _ in range(MAX_READS_PER_SPIN):
            try:
                data = self._transport.recv(4096)
            except OSError:
                break
            if not data:
                break
            if isinstance(data, str):
                data = data.encode("latin-1")
            try:
                msgs = self._rx.parse_buffer(bytes(data)) or []
            except Exception:  # pymavlink raises assorted errors on hostile input
                self.stats.bad_data += 1
                self._rx = self._fresh_parser()
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA" or m.get_msgId() < 0:
                    self.stats.bad_data += 1
                    continue
                if self._verifier is not None:
                    ok, _ = self._verifier.check(bytes(m.get_msgbuf()), m.get_msgId())
                    if not ok:
                        self.stats.rejected_signing += 1
                        continue
                out.append(m)
        self.stats.received += len(out)
        return out

    # -------------------------------------------------------------------- handlers
    def add_handler(self, handler: Handler) -> None:
        """Drive this state machine from now on (until it is done or removed)."""
        with self._lock:
            self._handlers.append(handler)
            out = handler.tick(self.clock.now())
            for m in out:
                self.send(m)

    def has_handler(self, handler: Handler) -> bool:
        with self._lock:
            return handler in self._handlers

    @property
    def lock(self) -> threading.RLock:
        """Held while the link is serviced; hold it to change a handler's state atomically."""
        return self._lock

    def remove_handler(self, handler: Handler) -> None:
        with self._lock:
            if handler in self._handlers:
                self._handlers.remove(handler)

    def add_listener(self, fn: Callable[[Message, float], None]) -> None:
        """Call fn(msg, now) for every accepted incoming message (telemetry trackers)."""
        with self._lock:
            self._listeners.append(fn)

    def remove_listener(self, fn: Callable[[Message, float], None]) -> None:
        with self._lock:
            if fn in self._listeners:
                self._listeners.remove(fn)

    def on_link_lost(self, fn: Callable[[float], None]) -> None:
        """Call fn(now) each time the vehicle's heartbeat times out."""
        with self._lock:
            self._link_lost_callbacks.append(fn)

    def remove_link_lost_callback(self, fn: Callable[[float], None]) -> None:
        with self._lock:
            if fn in self._link_lost_callbacks:
                self._link_lost_callbacks.remove(fn)

    # ----------------------------------------------------------------- the loop
    def heartbeat_message(self) -> Message:
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
            mavlink.MAV_AUTOPILOT_INVALID,
            0,
            0,
            mavlink.MAV_STATE_ACTIVE,
            3,
        )

    def spin_once(self) -> int:
        """Read what has arrived, feed it to the handlers, tick them, send; returns #messages."""
        with self._lock:
            if self._closed:
                return 0
            now = self.clock.now()
            msgs = self._read()
            out: list[Message] = []
            for m in msgs:
                self.watchdog.on_message(m, now)
                self.last_received[m.get_type()] = m
                for fn in self._listeners:
                    fn(m, now)
                for h in list(self._handlers):
                    out.extend(h.on_message(m, now))
            for h in list(self._handlers):
                out.extend(h.tick(now))
            if now >= self._next_heartbeat:
                out.insert(0, self.heartbeat_message())
                self._next_heartbeat = now + self.heartbeat_period_s
            for m in out:
                self.send(m)
            self._handlers = [h for h in self._handlers if not h.done]
            if self.watchdog.check(now):
                for on_lost in self._link_lost_callbacks:
                    on_lost(now)
            self._cond.notify_all()
            return len(msgs)

    def spin_until(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        """Spin until condition() holds (True) or timeout_s clock seconds pass (False)."""
        deadline = self.clock.now() + timeout_s
        while True:
            with self._lock:
                if condition():
                    return True
            now = self.clock.now()
            if now >= deadline:
                return False
            if self.background_running:
                with self._cond:
                    self._cond.wait(POLL_PERIOD_S * 4)
            else:
                self.clock.wait(min(POLL_PERIOD_S, deadline - now), self.fileno)
                self.spin_once()

    def spin_for(self, seconds: float) -> None:
        """Keep the link serviced for `seconds` clock seconds."""
        self.spin_until(lambda: False, seconds)

    def run(self, handler: Handler, timeout_s: float) -> bool:
        """Drive one handler until it is done (True) or timeout_s passes (False)."""
        self.add_handler(handler)
        try:
            return self.spin_until(lambda: handler.done, timeout_s)
        finally:
            self.remove_handler(handler)

    # ----------------------------------------------------------------- vehicle
    @property
    def target_system(self) -> int | None:
        return self.watchdog.target_system

    @property
    def target_component(self) -> int | None:
        return self.watchdog.target_component

    def link_state(self) -> LinkState:
        return self.watchdog.state(self.clock.now())

    def wait_for_vehicle(self, timeout_s: float = 10.0) -> Message:
        """Block until an autopilot heartbeat arrives; returns it or raises VehicleNotFound."""
        ok = self.spin_until(lambda: self.watchdog.heartbeat is not None, timeout_s)
        if not ok or self.watchdog.heartbeat is None:
            hint = ""
            if self.stats.rejected_signing:
                hint = (
                    f"; {self.stats.rejected_signing} messages were refused for their signature "
                    "(check the signing key)"
                )
            elif self.stats.received:
                hint = f"; {self.stats.received} messages came, none an autopilot heartbeat"
            elif self.address.kind == "udpout":
                hint = "; is the vehicle listening on that address?"
            raise VehicleNotFound(
                f"no autopilot heartbeat on {self.address} within {timeout_s:g} s{hint}"
            )
        return self.watchdog.heartbeat

    def ensure_link(self) -> None:
        """Raise LinkLost if the vehicle's heartbeat has timed out."""
        w = self.watchdog
        if w.state(self.clock.now()) is LinkState.LOST:
            raise LinkLost(
                f"link to system {w.target_system} on {self.address} lost: no heartbeat for "
                f"more than {w.timeout_s:g} s"
            )

    # -------------------------------------------------------------- background
    @property
    def background_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start_background(self) -> None:
        """Spin in a daemon thread (real-time clocks only) until stop_background/close."""
        if self.background_running:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._background, name="mavlink-link", daemon=True)
        self._thread.start()

    def _background(self) -> None:
        while not self._stop.is_set():
            self.clock.wait(POLL_PERIOD_S, self.fileno)
            self.spin_once()

    def stop_background(self, timeout_s: float = 2.0) -> None:
        t = self._thread
        if t is None:
            return
        self._stop.set()
        t.join(timeout_s)
        self._thread = None

    def close(self) -> None:
        self.stop_background()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._handlers.clear()
            try:
                self._transport.close()
            except OSError:
                pass

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
