"""The offboard session: stream setpoints, switch to OFFBOARD, keep streaming, watch the link.

PX4 accepts OFFBOARD only once setpoints have arrived at > 2 Hz for > 1 s and
leaves it (failsafe) when they stop for COM_OF_LOSS_T. So the session streams
first (`warmup_s`), then sends DO_SET_MODE (custom main mode 6), retrying until
`start_timeout_s` while the vehicle answers TEMPORARILY_REJECTED or not at all (a
vehicle that runs behind our clock, e.g. a loaded SITL at a speed-up, may take longer
than one command's wait to give its final answer), and waits for the HEARTBEAT to show
OFFBOARD. The stream (`SetpointStream`, >= 10 Hz) is a handler the connection
ticks, from the caller's waits or a background thread. A vehicle heartbeat
timeout marks the session LINK_LOST; the vehicle leaving OFFBOARD on its own
marks it FAILSAFE. `hold()` (AUTO.LOITER: main 4, sub 3) and
`return_and_land()` (RTL) end it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import Enum
from typing import TypedDict

from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.commands import (
    CommandClient,
    CommandOutcome,
    CommandStatus,
    raise_for_outcome,
)
from autopilot_bridge.connection import Connection, LinkState, Message
from autopilot_bridge.errors import LinkLost, OffboardError, SetpointError
from autopilot_bridge.setpoints import (
    LocalSetpoint,
    PositionBounds,
    VelocityLimits,
    position_setpoint,
    validate_setpoint,
    velocity_setpoint,
    velocity_toward,
)
from mavproto.px4_modes import Px4Mode, mode_from_heartbeat

MIN_RATE_HZ = 10.0
DEFAULT_RATE_HZ = 20.0
DEFAULT_WARMUP_S = 1.2  # PX4: > 1 s of > 2 Hz setpoints before OFFBOARD
DEFAULT_START_TIMEOUT_S = 10.0
MODE_CONFIRM_TIMEOUT_S = 3.0  # as MAVSDK: the heartbeat must show OFFBOARD within 3 s


class SetpointStream:
    """Sends the current setpoint every 1/rate_hz clock seconds (pure: ticked with a clock)."""

    def __init__(
        self,
        target_system: int,
        target_component: int,
        rate_hz: float = DEFAULT_RATE_HZ,
        limits: VelocityLimits | None = None,
        boot_time_s: float = 0.0,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz >= MIN_RATE_HZ):
            raise OffboardError(f"setpoint rate must be >= {MIN_RATE_HZ:g} Hz, got {rate_hz}")
        self.target = (target_system, target_component)
        self.period_s = 1.0 / rate_hz
        self.limits = limits
        self.boot_time_s = boot_time_s
        self.setpoint: LocalSetpoint | None = None
        self.running = True
        self.sent = 0
        self.last_sent_s: float | None = None
        self.max_gap_s = 0.0
        self._next_s = -math.inf

    @property
    def done(self) -> bool:
        return not self.running

    def set(self, sp: LocalSetpoint) -> None:
        """Replace the streamed setpoint (checked again here); it goes out on the next tick."""
        self.setpoint = validate_setpoint(sp, self.limits)
        self._next_s = -math.inf

    def on_message(self, msg: Message, now: float) -> list[Message]:
        return []

    def tick(self, now: float) -> list[Message]:
        if not self.running or self.setpoint is None or now < self._next_s:
            return []
        if self.last_sent_s is not None:
            self.max_gap_s = max(self.max_gap_s, now - self.last_sent_s)
        # keep the cadence, but never burst to catch up after a stall
        nxt = self._next_s + self.period_s if math.isfinite(self._next_s) else now + self.period_s
        self._next_s = nxt if nxt > now else now + self.period_s
        self.last_sent_s = now
        self.sent += 1
        boot_ms = int(max(0.0, now - self.boot_time_s) * 1000)
        return [self.setpoint.message(*self.target, boot_ms)]

    def stop(self) -> None:
        self.running = False


class OffboardState(Enum):
    IDLE = "idle"
    STARTING = "starting"  # streaming, switch to OFFBOARD under way
    ACTIVE = "active"  # the vehicle is in OFFBOARD
    FAILSAFE = "failsafe"  # the vehicle left OFFBOARD on its own
    LINK_LOST = "link lost"  # no vehicle heartbeat for the link timeout
    STOPPED = "stopped"


class OffboardOptions(TypedDict, total=False):
    """The keyword arguments of `OffboardSession` that `Vehicle.offboard` passes on."""

    warmup_s: float
    start_timeout_s: float
    on_event: Callable[[OffboardState, str], None] | None


class OffboardSession:
    """Offboard control of one vehicle through a Connection and its CommandClient."""

    def __init__(
        self,
        conn: Connection,
        commands: CommandClient,
        limits: VelocityLimits,
        *,
        rate_hz: float = DEFAULT_RATE_HZ,
        bounds: PositionBounds | None = None,
        warmup_s: float = DEFAULT_WARMUP_S,
        start_timeout_s: float = DEFAULT_START_TIMEOUT_S,
        on_event: Callable[[OffboardState, str], None] | None = None,
    ) -> None:
        ts, tc = conn.target_system, conn.target_component
        if ts is None or tc is None:
            raise OffboardError(f"no vehicle on {conn.address} yet: wait_for_vehicle first")
        self.conn = conn
        self.commands = commands
        self.limits = limits
        self.bounds = bounds
        self.warmup_s = warmup_s
        self.start_timeout_s = start_timeout_s
        self.stream = SetpointStream(ts, tc, rate_hz, limits, boot_time_s=conn.clock.now())
        self.state = OffboardState.IDLE
        self.reason = ""
        # DO_SET_MODE OFFBOARD attempts that the vehicle refused for now / left unanswered
        self.mode_rejections = 0
        self.mode_timeouts = 0
        self.switch_outcome: CommandOutcome | None = None
        self._on_event = on_event
        conn.on_link_lost(self._link_lost)
        conn.add_listener(self._watch_mode)

    # -------------------------------------------------------------- setpoints
    def set_setpoint(self, sp: LocalSetpoint) -> LocalSetpoint:
        """Replace the streamed setpoint; while streaming, the new one goes out at once
        (a decision should not wait for the stream's next tick on another thread)."""
        with self.conn.lock:
            self.stream.set(sp)
            if self.stream.running and self.conn.has_handler(self.stream):
                for msg in self.stream.tick(self.conn.clock.now()):
                    self.conn.send(msg)
        return sp

    def close(self) -> None:
        """Stop streaming and stop watching the link (the vehicle's mode is left as it is)."""
        self._stop_stream()
        self.conn.remove_listener(self._watch_mode)
        self.conn.remove_link_lost_callback(self._link_lost)

    def set_velocity(
        self, north_m_s: float, east_m_s: float, down_m_s: float, yaw_rad: float | None = None
    ) -> LocalSetpoint:
        """Fly at this NED velocity, clamped to the vehicle's limits (yaw None: leave the
        heading)."""
        sp = velocity_setpoint(north_m_s, east_m_s, down_m_s, yaw_rad, limits=self.limits)
        return self.set_setpoint(sp)

    def set_velocity_toward(
        self,
        direction: tuple[float, float, float],
        cruise_speed_m_s: float,
        yaw_rad: float | None = None,
    ) -> LocalSetpoint:
        """Fly along `direction` (NED, any length; zero: stop) at the cruise speed."""
        sp = velocity_toward(direction, cruise_speed_m_s, limits=self.limits, yaw_rad=yaw_rad)
        return self.set_setpoint(sp)

    def set_position(
        self, north_m: float, east_m: float, down_m: float, yaw_rad: float | None = None
    ) -> LocalSetpoint:
        """Fly to this local NED waypoint, clamped into the session's bounds."""
        sp = position_setpoint(north_m, east_m, down_m, yaw_rad, bounds=self.bounds)
        return self.set_setpoint(sp)

    # ------------------------------------------------------------- watchdog
    def _event(self, state: OffboardState, reason: str) -> None:
        self.state, self.reason = state, reason
        if self._on_event is not None:
            self._on_event(state, reason)

    def _link_lost(self, now: float) -> None:
        if self.state in (OffboardState.STARTING, OffboardState.ACTIVE, OffboardState.FAILSAFE):
            self._event(
                OffboardState.LINK_LOST,
                f"no heartbeat from the vehicle for {self.conn.watchdog.timeout_s:g} s",
            )

    def _watch_mode(self, msg: Message, now: float) -> None:
        if msg.get_type() != "HEARTBEAT" or msg.get_srcSystem() != self.conn.target_system:
            return
        if msg.get_srcComponent() != self.conn.target_component:
            return
        mode = mode_from_heartbeat(int(msg.custom_mode))
        if self.state is OffboardState.LINK_LOST:
            # the link is back: report where the vehicle is now
            if mode is Px4Mode.OFFBOARD:
                self._event(OffboardState.ACTIVE, "link back, vehicle still in OFFBOARD")
            else:
                self._event(
                    OffboardState.FAILSAFE,
                    f"link back, vehicle in {mode.name if mode else 'unknown mode'}",
                )
        elif self.state is OffboardState.ACTIVE and mode is not Px4Mode.OFFBOARD:
            self._event(
                OffboardState.FAILSAFE,
                f"vehicle left OFFBOARD for {mode.name if mode else 'an unknown mode'}",
            )
        elif self.state is OffboardState.FAILSAFE and mode is Px4Mode.OFFBOARD:
            self._event(OffboardState.ACTIVE, "vehicle back in OFFBOARD")

    def vehicle_mode(self) -> Px4Mode | None:
        hb = self.conn.watchdog.heartbeat
        return None if hb is None else mode_from_heartbeat(int(hb.custom_mode))

    def check(self) -> OffboardState:
        """Raise LinkLost or OffboardError if the session is no longer in control."""
        if self.state is OffboardState.LINK_LOST:
            raise LinkLost(f"offboard session on {self.conn.address}: {self.reason}")
        if self.state is OffboardState.FAILSAFE:
            raise OffboardError(f"offboard session on {self.conn.address}: {self.reason}")
        return self.state

    # ---------------------------------------------------------------- start
    def _mode_command(self, mode: Px4Mode) -> CommandOutcome:
        hb = self.conn.watchdog.heartbeat
        armed = hb is not None and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        )
        return self.commands.send(
            self.commands.request_long(mavlink.MAV_CMD_DO_SET_MODE, base, mode.main, mode.sub)
        )

    def start(self) -> None:
        """Stream, switch to OFFBOARD and return once the vehicle's heartbeat shows it."""
        if self.stream.setpoint is None:
            raise OffboardError("set a setpoint (set_velocity / set_position) before start()")
        if self.state is OffboardState.ACTIVE:
            return
        self.conn.ensure_link()
        clock = self.conn.clock
        deadline = clock.now() + self.start_timeout_s
        self.state = OffboardState.STARTING
        if not self.conn.has_handler(self.stream):
            self.stream.running = True
            self.conn.add_handler(self.stream)
        try:
            self.conn.spin_for(self.warmup_s)
            while True:
                self.conn.ensure_link()
                out = self._mode_command(Px4Mode.OFFBOARD)
                self.switch_outcome = out
                if out.accepted:
                    break
                timed_out = out.status is CommandStatus.TIMED_OUT
                rejected = out.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                if not (timed_out or rejected) or clock.now() >= deadline:
                    raise_for_outcome(out)
                if timed_out:
                    self.mode_timeouts += 1
                else:
                    self.mode_rejections += 1
                self.conn.spin_for(0.2)
            ok = self.conn.spin_until(
                lambda: self.vehicle_mode() is Px4Mode.OFFBOARD, MODE_CONFIRM_TIMEOUT_S
            )
            if not ok:
                raise OffboardError(
                    f"DO_SET_MODE OFFBOARD accepted, but the heartbeat did not show OFFBOARD "
                    f"within {MODE_CONFIRM_TIMEOUT_S:g} s"
                )
        except BaseException:
            self._stop_stream()
            self.state = OffboardState.IDLE
            raise
        self._event(OffboardState.ACTIVE, "vehicle in OFFBOARD")

    def start_background(self) -> None:
        """Let a daemon thread keep the stream and the watchdog going (real-time clocks)."""
        self.conn.start_background()

    # ----------------------------------------------------------------- stop
    def _stop_stream(self) -> None:
        with self.conn.lock:
            self.stream.stop()
            self.conn.remove_handler(self.stream)

    def _end(self, command: Callable[[], CommandOutcome], what: str) -> None:
        # Stop streaming only once the vehicle has accepted what to do instead: a refused
        # command leaves it streaming in OFFBOARD rather than dropping into failsafe.
        raise_for_outcome(command())
        self._stop_stream()
        self._event(OffboardState.STOPPED, what)

    def hold(self) -> None:
        """End offboard by holding position (AUTO.LOITER); raises if the vehicle refuses."""
        self._end(lambda: self._mode_command(Px4Mode.AUTO_LOITER), "holding (AUTO.LOITER)")

    def return_and_land(self) -> None:
        """End offboard by returning to launch and landing (RTL)."""
        self._end(
            lambda: self.commands.send(
                self.commands.request_long(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            ),
            "returning to launch (RTL)",
        )

    def stop_streaming(self) -> None:
        """Stop the stream without a mode change (the vehicle's failsafe will act)."""
        self._stop_stream()
        self._event(OffboardState.STOPPED, "stream stopped")

    @property
    def link_ok(self) -> bool:
        return self.conn.link_state() is LinkState.CONNECTED


__all__ = ["OffboardSession", "OffboardState", "SetpointError", "SetpointStream"]
