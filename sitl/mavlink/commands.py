"""COMMAND_LONG / COMMAND_INT handling: every command gets a COMMAND_ACK, handling is idempotent.

A handler returns (MAV_RESULT, reason); a reason is also sent as STATUSTEXT.
Commands that carry a position (DO_REPOSITION, NAV_TAKEOFF, NAV_LAND,
DO_SET_HOME) in a COMMAND_INT must use a global frame, otherwise the answer
is MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from mavproto.px4_modes import Px4Mode, mode_from_request
from sitl.mavlink.autopilot import Autopilot

M = mav
FORCE_MAGIC = 21196
GLOBAL_FRAMES = frozenset(
    {
        M.MAV_FRAME_GLOBAL,
        M.MAV_FRAME_GLOBAL_INT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
RELATIVE = frozenset({M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
POSITIONAL = frozenset(
    {
        M.MAV_CMD_DO_REPOSITION,
        M.MAV_CMD_NAV_TAKEOFF,
        M.MAV_CMD_NAV_LAND,
        M.MAV_CMD_DO_SET_HOME,
    }
)
OFFBOARD_WAIT_S = 2.5
REACH_M = 100_000.0
"""A commanded position must lie within this distance (north and east) of the area's origin:
the area's tangent plane (sitl.model.geodesy) and the telemetry's fields hold there."""
ALTITUDE_BELOW_HOME_M = 1_000.0
ALTITUDE_ABOVE_HOME_M = 10_000.0
MAX_MESSAGE_ID = (1 << 24) - 1
MAX_INTERVAL_US = (1 << 31) - 1
"""MESSAGE_INTERVAL.interval_us is an int32: a longer interval could never be reported."""

# MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME: in current common.xml, not in pymavlink 2.4.50's
RESULT_UNSUPPORTED_MAV_FRAME = getattr(M, "MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME", 9)


@dataclass
class Command:
    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None  # None for COMMAND_LONG
    src: tuple[int, int]

    @classmethod
    def from_msg(cls, msg: mav.MAVLink_message) -> Command:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "COMMAND_INT":
            positional = msg.command in POSITIONAL
            x = msg.x / 1e7 if positional else float(msg.x)
            y = msg.y / 1e7 if positional else float(msg.y)
            if positional and msg.x == 0x7FFFFFFF:
                x = math.nan
            if positional and msg.y == 0x7FFFFFFF:
                y = math.nan
            return cls(
                msg.command,
                (msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z),
                int(msg.frame),
                src,
            )
        return cls(
            msg.command,
            (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7),
            None,
            src,
        )


@dataclass
class Pending:
    """A command answered IN_PROGRESS whose final ACK is still to come."""

    command: Command
    deadline_s: float
    send_ack: Callable[[int], None]


class Services:
    """What command handlers may use beyond the autopilot (provided by the endpoint)."""

    def set_message_interval(self, msgid: int, interval_us: float) -> int:
        raise NotImplementedError

    def get_message_interval(self, msgid: int) -> int:
        raise NotImplementedError

    def request_message(self, msgid: int, params: tuple[float, ...]) -> int:
        raise NotImplementedError

    def set_mission_current(self, seq: int) -> int:
        raise NotImplementedError


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


def _whole(value: float, low: int, high: int) -> int | None:
    """`value` as an int in [low, high], or None if it is not finite or out of range."""
    if not math.isfinite(value) or not low <= value <= high:
        return None
    return int(value)


class CommandHandler:
    def __init__(self, ap: Autopilot, services: Services) -> None:
        self.ap = ap
        self.services = services
        self.pending: Pending | None = None
        self.table: dict[int, Callable[[Command], tuple[int, str]]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            M.MAV_CMD_NAV_TAKEOFF: self.takeoff,
            M.MAV_CMD_NAV_LAND: self.land,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self.rtl,
            M.MAV_CMD_MISSION_START: self.mission_start,
            M.MAV_CMD_DO_SET_MODE: self.set_mode,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self.get_message_interval,
            M.MAV_CMD_REQUEST_MESSAGE: self.request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self.request_capabilities,
            M.MAV_CMD_GET_HOME_POSITION: self.get_home_position,
            M.MAV_CMD_DO_REPOSITION: self.reposition,
            M.MAV_CMD_DO_CHANGE_SPEED: self.change_speed,
            M.MAV_CMD_DO_SET_HOME: self.set_home,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self.set_mission_current,
            M.MAV_CMD_DO_PAUSE_CONTINUE: self.pause_continue,
        }

    # ------------------------------------------------------------ dispatch
    def handle(self, cmd: Command, send_ack: Callable[[int], None]) -> tuple[int, str] | None:
        """Handle one command; returns (result, reason), or None when the ACK was already sent."""
        if cmd.frame is not None and cmd.command in POSITIONAL and cmd.frame not in GLOBAL_FRAMES:
            return (
                RESULT_UNSUPPORTED_MAV_FRAME,
                f"command {cmd.command}: frame {cmd.frame} not supported",
            )
        if self.pending is not None and self.pending.command.command == cmd.command:
            if cmd.params == self.pending.command.params:
                return M.MAV_RESULT_TEMPORARILY_REJECTED, ""  # still in progress
            self.pending = None
        fn = self.table.get(cmd.command)
        if fn is None:
            return M.MAV_RESULT_UNSUPPORTED, ""
        if cmd.command == M.MAV_CMD_DO_SET_MODE:
            return self._set_mode_maybe_pending(cmd, send_ack)
        return fn(cmd)

    def tick(self, now: float) -> None:
        """Finish a pending OFFBOARD switch once the setpoint stream qualifies (or give up)."""
        p = self.pending
        if p is None:
            return
        if self.ap.stream_established():
            self.pending = None
            result, _ = self.ap.set_mode(Px4Mode.OFFBOARD)
            p.send_ack(result)
        elif now >= p.deadline_s or not self.ap.stream_alive():
            self.pending = None
            self.ap.text(
                "Switching to Offboard failed: setpoint stream too slow or stopped",
                M.MAV_SEVERITY_WARNING,
            )
            p.send_ack(M.MAV_RESULT_TEMPORARILY_REJECTED)

    # ------------------------------------------------------------ handlers
    def arm_disarm(self, c: Command) -> tuple[int, str]:
        p1, p2 = c.params[0], c.params[1]
        force = _finite(p2) and round(p2) == FORCE_MAGIC
        if not _finite(p1) or p1 not in (0.0, 1.0):
            return M.MAV_RESULT_DENIED, "ARM_DISARM: param1 must be 0 or 1"
        return self.ap.arm(force) if p1 == 1.0 else self.ap.disarm(force)

    def _alt_amsl(self, c: Command, alt: float) -> float:
        if c.frame in RELATIVE:
            return self.ap.home_alt_amsl_m + alt
        return alt

    def _position_problem(
        self, what: str, lat: float, lon: float, alt_amsl: float | None
    ) -> str | None:
        """Why (lat, lon, alt AMSL) cannot be a target, or None: a position must be finite, a
        real latitude / longitude, within REACH_M of the area and a sane height of home."""
        if not _finite(lat, lon) or not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return f"{what}: latitude/longitude out of range"
        n, e, _ = self.ap.ned_of(lat, lon, 0.0)
        if not (_finite(n, e) and abs(n) <= REACH_M and abs(e) <= REACH_M):
            return f"{what}: more than {REACH_M / 1000:g} km from the area"
        if alt_amsl is not None:
            home = self.ap.home_alt_amsl_m
            if not (_finite(alt_amsl) and home - ALTITUDE_BELOW_HOME_M <= alt_amsl
                    <= home + ALTITUDE_ABOVE_HOME_M):  # fmt: skip
                return f"{what}: altitude out of range"
        return None

    def takeoff(self, c: Command) -> tuple[int, str]:
        p = c.params
        alt = self._alt_amsl(c, p[6]) if _finite(p[6]) else math.nan
        lat, lon, _ = self.ap.global_position()
        why = self._position_problem(
            "Takeoff denied",
            p[4] if _finite(p[4]) else lat,
            p[5] if _finite(p[5]) else lon,
            alt if _finite(alt) else None,
        )
        if why:
            return M.MAV_RESULT_DENIED, why
        return self.ap.takeoff(alt, p[4], p[5])

    def land(self, c: Command) -> tuple[int, str]:
        lat, lon = c.params[4], c.params[5]
        if _finite(lat, lon) and (lat, lon) != (0.0, 0.0):
            why = self._position_problem("Land denied", lat, lon, None)
            if why:
                return M.MAV_RESULT_DENIED, why
        return self.ap.land(lat, lon)

    def rtl(self, c: Command) -> tuple[int, str]:
        return self.ap.set_mode(Px4Mode.AUTO_RTL)

    def mission_start(self, c: Command) -> tuple[int, str]:
        if not self.ap.mission.items:
            return M.MAV_RESULT_DENIED, "Mission start denied: no mission"
        first = c.params[0]
        if _finite(first) and first > 0:
            if first > 65535 or not self.ap.set_current(int(first)):
                return M.MAV_RESULT_DENIED, "Mission start denied: first item out of range"
        return self.ap.set_mode(Px4Mode.AUTO_MISSION)

    def _requested_mode(self, c: Command) -> Px4Mode | None:
        main = _whole(c.params[1], 0, 255)
        sub = _whole(c.params[2], 0, 255) if _finite(c.params[2]) else 0
        if main is None or sub is None:
            return None
        return mode_from_request(main, sub)

    def set_mode(self, c: Command) -> tuple[int, str]:
        mode = self._requested_mode(c)
        if mode is None:
            return M.MAV_RESULT_DENIED, "DO_SET_MODE: unknown PX4 mode"
        return self.ap.set_mode(mode)

    def _set_mode_maybe_pending(
        self, c: Command, send_ack: Callable[[int], None]
    ) -> tuple[int, str] | None:
        mode = self._requested_mode(c)
        if (
            mode is Px4Mode.OFFBOARD
            and self.ap.mode is not Px4Mode.OFFBOARD
            and not self.ap.stream_established()
            and self.ap.stream_recent()
        ):
            # Setpoints are coming but not yet for long enough: answer IN_PROGRESS now, the
            # final ACK when the stream qualifies (PX4's > 2 Hz for > 1 s rule).
            self.pending = Pending(c, self.ap.time_s + OFFBOARD_WAIT_S, send_ack)
            send_ack(M.MAV_RESULT_IN_PROGRESS)
            return None
        return self.set_mode(c)

    def set_message_interval(self, c: Command) -> tuple[int, str]:
        msgid, us = _whole(c.params[0], 0, MAX_MESSAGE_ID), c.params[1]
        if (
            msgid is None
            or not _finite(us)
            or not (us in (-1.0, 0.0) or 1 <= us <= MAX_INTERVAL_US)
        ):
            return M.MAV_RESULT_DENIED, "SET_MESSAGE_INTERVAL: bad message id or interval"
        return self.services.set_message_interval(msgid, us), ""

    def get_message_interval(self, c: Command) -> tuple[int, str]:
        msgid = _whole(c.params[0], 0, MAX_MESSAGE_ID)
        if msgid is None:
            return M.MAV_RESULT_DENIED, ""
        return self.services.get_message_interval(msgid), ""

    def request_message(self, c: Command) -> tuple[int, str]:
        msgid = _whole(c.params[0], 0, MAX_MESSAGE_ID)
        if msgid is None:
            return M.MAV_RESULT_DENIED, ""
        return self.services.request_message(msgid, c.params), ""

    def request_capabilities(self, c: Command) -> tuple[int, str]:
        return self.services.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, c.params), ""

    def get_home_position(self, c: Command) -> tuple[int, str]:
        return self.services.request_message(M.MAVLINK_MSG_ID_HOME_POSITION, c.params), ""

    def reposition(self, c: Command) -> tuple[int, str]:
        p = c.params
        ap = self.ap
        lat, lon, _ = ap.global_position()
        tlat = p[4] if _finite(p[4]) else lat
        tlon = p[5] if _finite(p[5]) else lon
        if not (ap.armed and ap.in_air):
            return M.MAV_RESULT_TEMPORARILY_REJECTED, "Reposition rejected: not flying"
        why = self._position_problem(
            "Reposition denied", tlat, tlon, self._alt_amsl(c, p[6]) if _finite(p[6]) else None
        )
        if why:
            return M.MAV_RESULT_DENIED, why
        if _finite(p[6]):
            alt_amsl = self._alt_amsl(c, p[6])
            n, e, d = ap.ned_of(tlat, tlon, alt_amsl)
        else:
            n, e, _ = ap.ned_of(tlat, tlon, 0.0)
            d = ap.position_ned_m[2]
        speed = p[0] if _finite(p[0]) and p[0] > 0 else -1.0
        return ap.reposition((n, e, d), speed)

    def change_speed(self, c: Command) -> tuple[int, str]:
        p = c.params
        stype = _whole(p[0], 0, 3) if _finite(p[0]) else 1
        if stype is None:
            return M.MAV_RESULT_DENIED, "Change speed denied: speed type must be 0..3"
        speed = p[1] if _finite(p[1]) else -1.0
        if speed > 1000.0:
            return M.MAV_RESULT_DENIED, "Change speed denied: speed out of range"
        return self.ap.change_speed(stype, speed)

    def set_home(self, c: Command) -> tuple[int, str]:
        p = c.params
        ap = self.ap
        if _finite(p[0]) and p[0] == 1:
            ap.set_home(ap.position_ned_m)
            return M.MAV_RESULT_ACCEPTED, ""
        if not _finite(p[4], p[5], p[6]):
            return M.MAV_RESULT_DENIED, "DO_SET_HOME: latitude, longitude and altitude needed"
        alt = self._alt_amsl(c, p[6])
        why = self._position_problem("DO_SET_HOME", p[4], p[5], alt)
        if why:
            return M.MAV_RESULT_DENIED, why
        ap.set_home(ap.ned_of(p[4], p[5], alt))
        return M.MAV_RESULT_ACCEPTED, ""

    def set_mission_current(self, c: Command) -> tuple[int, str]:
        seq = c.params[0]
        if not _finite(seq):
            return M.MAV_RESULT_DENIED, ""
        if seq < 0:
            return M.MAV_RESULT_ACCEPTED, ""
        if seq > 65535:
            return M.MAV_RESULT_DENIED, "Set mission current denied: no such item"
        return self.services.set_mission_current(int(seq)), ""

    def pause_continue(self, c: Command) -> tuple[int, str]:
        p1 = _whole(c.params[0], 0, 1)
        if p1 is None:
            return M.MAV_RESULT_DENIED, ""
        if p1 == 0:
            return self.ap.set_mode(Px4Mode.AUTO_LOITER)
        return self.ap.set_mode(Px4Mode.AUTO_MISSION)
