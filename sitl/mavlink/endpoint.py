"""One simulated UAV as a MAVLink 2 system: its links, and the dispatch of what arrives on them."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mav

from mavproto.px4_modes import mode_from_set_mode
from sitl.mavlink.autopilot import Autopilot
from sitl.mavlink.commands import Command, CommandHandler, Services
from sitl.mavlink.link import Addr, Link
from sitl.mavlink.mission import MissionProtocol
from sitl.mavlink.params import ParamStore, encode_bytewise
from sitl.mavlink.setpoints import SetpointError, parse_global, parse_local
from sitl.mavlink.telemetry import API_RATES, GCS_RATES, StreamScheduler, Telemetry, VehicleStatus

M = mav
COMPID = M.MAV_COMP_ID_AUTOPILOT1
TEXT_MIN_INTERVAL_S = 1.0
REACHED_REPEATS = 10
"""The last MISSION_ITEM_REACHED goes out again with this many streamed MISSION_CURRENTs
(PX4: "send the reached message another 10 times")."""
FTP_NAK = 129
FTP_ERR_FAIL = 1
FTP_ERR_UNKNOWN_COMMAND = 7
FTP_ERR_FILE_NOT_FOUND = 10
FTP_OPEN_RO = 4


@dataclass
class _Throttle:
    last_s: float = -math.inf
    suppressed: int = 0


class VehicleEndpoint(Services):
    def __init__(
        self,
        ap: Autopilot,
        params: ParamStore,
        links: list[Link],
        rng: np.random.Generator,
        uid: int,
        strict: bool = False,
    ) -> None:
        self.ap = ap
        self.strict = strict  # re-raise handler errors (tests), instead of counting them
        self.sysid = ap.sysid
        self.params = params
        self.links = links
        self.status = VehicleStatus()
        self.telemetry = Telemetry(ap, self.status, rng, uid)
        rates = [API_RATES, GCS_RATES]
        phase = (self.sysid * 0.6180339887) % 1.0  # golden-ratio spread over the fleet
        self.streams = {
            id(link): StreamScheduler(rates[min(i, 1)], 0.0, phase) for i, link in enumerate(links)
        }
        self._link_streams = [(link, self.streams[id(link)]) for link in links]
        self.mission = MissionProtocol(self._on_plan)
        self._last_reached = -1
        self._reached_repeats: dict[int, int] = {}
        self.commands = CommandHandler(ap, self)
        self._link: Link | None = None
        self._deferred: list[tuple[Link, mav.MAVLink_message]] = []
        self._throttles: dict[str, _Throttle] = {}
        self._dispatch = {
            "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_setpoint,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_setpoint,
            "SET_MODE": self._on_set_mode,
            "PARAM_REQUEST_LIST": self._on_param_list,
            "PARAM_REQUEST_READ": self._on_param_read,
            "PARAM_SET": self._on_param_set,
            "MISSION_COUNT": lambda m: self.mission.on_count(m, self.ap.time_s, self._send),
            "MISSION_ITEM_INT": lambda m: self.mission.on_item(m, self.ap.time_s, self._send),
            "MISSION_ITEM": lambda m: self.mission.on_item(m, self.ap.time_s, self._send),
            "MISSION_REQUEST_LIST": lambda m: self.mission.on_request_list(m, self._send),
            "MISSION_REQUEST_INT": lambda m: self.mission.on_request(m, self._send),
            "MISSION_REQUEST": lambda m: self.mission.on_request(m, self._send),
            "MISSION_CLEAR_ALL": lambda m: self.mission.on_clear(m, self._send),
            "MISSION_ACK": self.mission.on_ack,
            "MISSION_SET_CURRENT": self._on_mission_set_current,
            "TIMESYNC": self._on_timesync,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
        }

    # ---------------------------------------------------------------- io
    def _send(self, msg: mav.MAVLink_message) -> None:
        """Reply on the link the message being handled came in on."""
        (self._link or self.links[0]).send(msg)

    def broadcast(self, msg: mav.MAVLink_message) -> None:
        for link in self.links:
            link.send(msg)

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO, key: str = "") -> None:
        """STATUSTEXT on every link; with a key, at most one per TEXT_MIN_INTERVAL_S."""
        if key:
            th = self._throttles.setdefault(key, _Throttle())
            if self.ap.time_s - th.last_s < TEXT_MIN_INTERVAL_S:
                th.suppressed += 1
                return
            if th.suppressed:
                text = f"{text} (+{th.suppressed} more)"
            th.last_s, th.suppressed = self.ap.time_s, 0
        self.broadcast(mav.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0))

    def poll(self, now: float) -> int:
        """Handle everything waiting on this vehicle's links; returns the number of messages."""
        n = 0
        for link in self.links:
            for msg, addr in link.receive(now):
                n += 1
                self.handle(msg, link, addr)
        self.status.bad_frames = sum(link.bad_frames for link in self.links)
        return n

    def handle(self, msg: mav.MAVLink_message, link: Link, addr: Addr) -> None:
        if link.verifier is not None:
            ok, why = link.verifier.check(bytes(msg.get_msgbuf()), msg.get_msgId())
            if not ok:
                self.status.rejected_signing += 1
                self.statustext(
                    f"Rejected {why} message ({self.status.rejected_signing} so far)",
                    M.MAV_SEVERITY_WARNING,
                    key="signing",
                )
                return
        link.remember(addr)
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.sysid):
            self.status.foreign += 1
            return
        tcomp = getattr(msg, "target_component", None)
        if tcomp is not None and tcomp not in (0, COMPID) and msg.get_type() != "MISSION_ACK":
            self.status.foreign += 1
            return
        fn = self._dispatch.get(msg.get_type())
        if fn is None:
            return
        self._link = link
        try:
            fn(msg)
        except Exception as exc:
            # Hostile or odd input must never take the vehicle down: count, report, go on.
            self.status.handler_errors += 1
            if self.strict:
                raise
            self.statustext(
                f"Ignored bad {msg.get_type()}: {type(exc).__name__}",
                M.MAV_SEVERITY_WARNING,
                key="handler",
            )
        finally:
            self._link = None

    def tick(self, now: float) -> None:
        """After the physics step: pending commands, mission timeouts, events, telemetry."""
        for link in self.links:
            link.time_s = now  # the time its sends are stamped (tlog) and faulted at
        if self.commands.pending is not None:
            self.commands.tick(now)
        if self.mission.uploading:
            self.mission.tick(now)
        if self.ap.events:
            self._drain_events()
        for link, sched in self._link_streams:
            if now < sched.earliest_s:
                continue
            builders = self.telemetry.builders
            for msgid in sched.due(now):
                build = builders.get(msgid)
                if build is not None:
                    try:
                        link.send(build())
                    except (struct.error, OverflowError, ValueError):
                        # a value that does not fit its field: skip this one message
                        self.status.handler_errors += 1
                        if self.strict:
                            raise
                    if msgid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
                        self._repeat_reached(link)

    def _repeat_reached(self, link: Link) -> None:
        """With the streamed MISSION_CURRENT, the last MISSION_ITEM_REACHED again, up to
        REACHED_REPEATS times per link (PX4's MavlinkMissionManager::send): a client that
        lost it (MAVSDK needs one to call a mission finished) hears it within a second."""
        left = self._reached_repeats.get(id(link), 0)
        if left > 0 and self._last_reached >= 0 and self.ap.mission.items:
            self._reached_repeats[id(link)] = left - 1
            link.send(mav.MAVLink_mission_item_reached_message(self._last_reached))

    def _drain_events(self) -> None:
        ap = self.ap
        if not ap.events:
            return
        events, ap.events = ap.events, []
        for ev in events:
            if ev.kind == "text":
                self.statustext(ev.text, ev.severity)
            elif ev.kind == "reached":
                self.broadcast(mav.MAVLink_mission_item_reached_message(ev.seq))
                self.broadcast(self.telemetry.mission_current())
                self._last_reached = ev.seq
                self._reached_repeats = {id(link): REACHED_REPEATS for link in self.links}
            elif ev.kind == "current":
                self.broadcast(self.telemetry.mission_current())
            elif ev.kind == "home":
                self.broadcast(self.telemetry.home_position())
            elif ev.kind == "mode":
                self.broadcast(self.telemetry.heartbeat())

    # ------------------------------------------------------------ commands
    def _on_command(self, msg: mav.MAVLink_message) -> None:
        cmd = Command.from_msg(msg)
        link = self._link or self.links[0]
        src = cmd.src

        def ack(result: int, progress: int = 0) -> None:
            link.send(
                mav.MAVLink_command_ack_message(cmd.command, result, progress, 0, src[0], src[1])
            )

        out = self.commands.handle(cmd, ack)
        if out is None:
            return
        result, reason = out
        ack(result)
        deferred, self._deferred = self._deferred, []
        for dlink, dmsg in deferred:
            dlink.send(dmsg)
        if reason:
            sev = M.MAV_SEVERITY_INFO if result == M.MAV_RESULT_ACCEPTED else M.MAV_SEVERITY_WARNING
            self.statustext(reason, sev)
        self._drain_events()

    def _on_set_mode(self, msg: mav.MAVLink_message) -> None:
        """Legacy SET_MODE: handled like DO_SET_MODE and, as PX4 does, acked as command 176."""
        mode = mode_from_set_mode(int(msg.custom_mode))
        if mode is None:
            result, reason = M.MAV_RESULT_DENIED, "SET_MODE: unknown PX4 mode"
        else:
            result, reason = self.ap.set_mode(mode)
        self._send(
            mav.MAVLink_command_ack_message(
                M.MAV_CMD_DO_SET_MODE, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )
        if reason:
            self.statustext(reason, M.MAV_SEVERITY_WARNING)
        self._drain_events()

    # Services ---------------------------------------------------------
    def set_message_interval(self, msgid: int, interval_us: float) -> int:
        if msgid not in self.telemetry.builders:
            return M.MAV_RESULT_DENIED
        link = self._link or self.links[0]
        self.streams[id(link)].set_interval(msgid, interval_us, self.ap.time_s)
        return M.MAV_RESULT_ACCEPTED

    def get_message_interval(self, msgid: int) -> int:
        if msgid not in self.telemetry.builders:
            return M.MAV_RESULT_DENIED
        link = self._link or self.links[0]
        self._deferred.append(
            (
                link,
                mav.MAVLink_message_interval_message(
                    msgid, self.streams[id(link)].interval_us(msgid)
                ),
            )
        )
        return M.MAV_RESULT_ACCEPTED

    def request_message(self, msgid: int, params: tuple[float, ...]) -> int:
        if msgid == M.MAVLINK_MSG_ID_PARAM_VALUE:
            idx = params[1]
            if not math.isfinite(idx) or not 0 <= idx < len(self.params):
                return M.MAV_RESULT_DENIED
            self._send(self._param_value(int(idx)))
            return M.MAV_RESULT_ACCEPTED
        build = self.telemetry.builders.get(msgid)
        if build is None:
            return M.MAV_RESULT_UNSUPPORTED
        # ACK first (as PX4 does), then the message
        self._deferred.append((self._link or self.links[0], build()))
        return M.MAV_RESULT_ACCEPTED

    def set_mission_current(self, seq: int) -> int:
        if not self.ap.set_current(seq):
            return M.MAV_RESULT_DENIED
        self.mission.current_seq = seq
        self.broadcast(self.telemetry.mission_current())
        return M.MAV_RESULT_ACCEPTED

    # ----------------------------------------------------------- setpoints
    def _on_setpoint(self, msg: mav.MAVLink_message) -> None:
        ap = self.ap
        try:
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                sp = parse_local(msg, ap.origin_ned_m, ap.position_ned_m, ap.yaw_rad)
            else:
                sp = parse_global(msg, ap.area_home, ap.home_alt_amsl_m)
        except SetpointError as exc:
            self.status.rejected_setpoints += 1
            self.statustext(f"Setpoint rejected: {exc}", M.MAV_SEVERITY_WARNING, key="setpoint")
            return
        if ap.on_setpoint(sp):
            self.status.clamped_setpoints += 1
            self.statustext(
                "Setpoint clamped to the velocity limits", M.MAV_SEVERITY_NOTICE, key="clamp"
            )

    # ------------------------------------------------------------- params
    def _param_value(self, index: int) -> mav.MAVLink_message:
        spec = self.params.spec(index)
        return mav.MAVLink_param_value_message(
            spec.name.encode(),
            encode_bytewise(self.params.value(index), spec.type),
            spec.type,
            len(self.params),
            index,
        )

    def _on_param_list(self, msg: mav.MAVLink_message) -> None:
        for i in range(len(self.params)):
            self._send(self._param_value(i))

    def _on_param_read(self, msg: mav.MAVLink_message) -> None:
        if msg.param_index >= 0:
            if msg.param_index < len(self.params):
                self._send(self._param_value(msg.param_index))
            return
        name = (
            msg.param_id.decode(errors="replace")
            if isinstance(msg.param_id, bytes)
            else str(msg.param_id)
        )
        idx = self.params.index_of(name)
        if idx is None:
            self.statustext(f"Unknown parameter {name}", M.MAV_SEVERITY_WARNING, key="param")
            return
        self._send(self._param_value(idx))

    def _on_param_set(self, msg: mav.MAVLink_message) -> None:
        name = (
            msg.param_id.decode(errors="replace")
            if isinstance(msg.param_id, bytes)
            else str(msg.param_id)
        )
        idx = self.params.index_of(name)
        if idx is None:
            self.statustext(f"Unknown parameter {name}", M.MAV_SEVERITY_WARNING, key="param")
            return
        changed, why = self.params.set(name, msg.param_value, msg.param_type)
        if why:
            self.statustext(f"Param set refused: {why}", M.MAV_SEVERITY_WARNING, key="param")
        pv = self._param_value(idx)
        (self._link or self.links[0]).send(pv)
        if changed:
            for link in self.links:
                if link is not self._link:
                    link.send(pv)

    # -------------------------------------------------------------- misc
    def _on_plan(self, mission_type: int, items: list) -> None:
        if mission_type == M.MAV_MISSION_TYPE_MISSION:
            self.ap.set_plan(items)
            self.mission.current_seq = 0
            self._last_reached, self._reached_repeats = -1, {}

    def _on_mission_set_current(self, msg: mav.MAVLink_message) -> None:
        self.mission.stop_ack_repeats(msg)
        if self.ap.set_current(int(msg.seq)):
            self.mission.current_seq = int(msg.seq)
        self._send(self.telemetry.mission_current())

    def _on_timesync(self, msg: mav.MAVLink_message) -> None:
        if msg.tc1 == 0:
            self._send(mav.MAVLink_timesync_message(int(self.ap.time_s * 1e9), msg.ts1))

    def _on_ftp(self, msg: mav.MAVLink_message) -> None:
        """No MAVLink-FTP here: NAK every request at once so clients fall back (MAVProxy)."""
        payload = bytes(msg.payload)
        if len(payload) < 12:
            return
        seq = int.from_bytes(payload[0:2], "little")
        session, opcode = payload[2], payload[3]
        err = FTP_ERR_FILE_NOT_FOUND if opcode == FTP_OPEN_RO else FTP_ERR_UNKNOWN_COMMAND
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2] = session
        reply[3] = FTP_NAK
        reply[4] = 1
        reply[5] = opcode
        reply[12] = err
        self._send(
            mav.MAVLink_file_transfer_protocol_message(
                0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)
            )
        )
