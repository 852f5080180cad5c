"""The MAVLink mission protocol (mavlink.io/en/services/mission.html), ground/companion side.

Pure state machines for upload (MISSION_COUNT -> MISSION_REQUEST_INT n ->
MISSION_ITEM_INT n ... -> MISSION_ACK), download (MISSION_REQUEST_LIST ->
MISSION_COUNT -> MISSION_REQUEST_INT n -> MISSION_ITEM_INT n ... -> our
MISSION_ACK) and clear (MISSION_CLEAR_ALL -> MISSION_ACK). Timeouts as the
spec's defaults: 1500 ms waiting on a reply that opens or closes a transfer,
250 ms per item in between, 5 retransmissions of the last message before a
transfer fails. `MissionClient` runs them over a Connection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.connection import Connection, Message
from autopilot_bridge.errors import MissionError, VehicleNotFound

MISSION = mavlink.MAV_MISSION_TYPE_MISSION


@dataclass(frozen=True)
class MissionTimeouts:
    default_s: float = 1.5
    item_s: float = 0.25
    retries: int = 5

    def __post_init__(self) -> None:
        if not (self.default_s > 0 and self.item_s > 0 and self.retries >= 0):
            raise ValueError("mission timeouts must be > 0 and retries >= 0")


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT (x, y: degrees * 1e7 in global frames)."""

    command: int
    frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = math.nan
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1
    seq: int = 0
    mission_type: int = MISSION

    @classmethod
    def waypoint(
        cls,
        lat_deg: float,
        lon_deg: float,
        rel_alt_m: float,
        hold_s: float = 0.0,
        acceptance_m: float = 0.0,
    ) -> MissionItem:
        for name, v in (("latitude", lat_deg), ("longitude", lon_deg), ("altitude", rel_alt_m)):
            if not math.isfinite(v):
                raise MissionError(f"waypoint {name} is {v}")
        if not (-90 <= lat_deg <= 90 and -180 <= lon_deg <= 180):
            raise MissionError(f"waypoint ({lat_deg}, {lon_deg}) is not a latitude/longitude")
        return cls(
            mavlink.MAV_CMD_NAV_WAYPOINT,
            param1=hold_s,
            param2=acceptance_m,
            x=round(lat_deg * 1e7),
            y=round(lon_deg * 1e7),
            z=rel_alt_m,
        )

    def message(self, target_system: int, target_component: int) -> Message:
        return mavlink.MAVLink_mission_item_int_message(
            target_system,
            target_component,
            self.seq,
            self.frame,
            self.command,
            1 if self.seq == 0 else 0,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x,
            self.y,
            self.z,
            self.mission_type,
        )

    @classmethod
    def from_message(cls, msg: Message) -> MissionItem:
        return cls(
            int(msg.command),
            int(msg.frame),
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            int(msg.x),
            int(msg.y),
            float(msg.z),
            int(msg.autocontinue),
            int(msg.seq),
            int(getattr(msg, "mission_type", MISSION)),
        )


def mission_result_name(result: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {result}"


class TransferStatus(Enum):
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


class _Transfer:
    """Shared timing and retry logic: resend the last message until progress or retries run out."""

    what = "mission transfer"

    def __init__(
        self,
        target_system: int,
        target_component: int,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts | None = None,
    ) -> None:
        self.target = (target_system, target_component)
        self.mission_type = mission_type
        self.timeouts = timeouts or MissionTimeouts()
        self.status = TransferStatus.RUNNING
        self.error = ""
        self.result: int | None = None
        self.started = False
        self.retries_used = 0
        self.total_retransmissions = 0
        self._last: Message | None = None
        self._deadline = math.inf
        self._waiting_for = ""

    @property
    def done(self) -> bool:
        return self.status is not TransferStatus.RUNNING

    def _start(self, now: float) -> list[Message]:
        raise NotImplementedError

    def on_message(self, msg: Message, now: float) -> list[Message]:
        raise NotImplementedError

    def _send(self, msg: Message, now: float, timeout_s: float, waiting_for: str) -> list[Message]:
        self._last = msg
        self._deadline = now + timeout_s
        self._waiting_for = waiting_for
        self.retries_used = 0
        return [msg]

    def tick(self, now: float) -> list[Message]:
        if not self.started:
            self.started = True
            return self._start(now)
        if self.done or now < self._deadline or self._last is None:
            return []
        if self.retries_used >= self.timeouts.retries:
            self._fail(f"no {self._waiting_for} after {self.retries_used} retries")
            return []
        self.retries_used += 1
        self.total_retransmissions += 1
        timeout = self._deadline_step()
        self._deadline = now + timeout
        return [self._last]

    def _deadline_step(self) -> float:
        return self.timeouts.default_s

    def _ours(self, msg: Message) -> bool:
        if msg.get_srcSystem() != self.target[0]:
            return False
        return int(getattr(msg, "mission_type", MISSION)) == self.mission_type

    def _fail(self, why: str, result: int | None = None) -> None:
        self.status = TransferStatus.FAILED
        self.error = f"{self.what}: {why}"
        self.result = result
        self._deadline = math.inf

    def _finish(self) -> None:
        self.status = TransferStatus.DONE
        self.result = mavlink.MAV_MISSION_ACCEPTED
        self._deadline = math.inf


class MissionUpload(_Transfer):
    what = "mission upload"

    def __init__(
        self,
        items: list[MissionItem],
        target_system: int,
        target_component: int,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts | None = None,
    ) -> None:
        super().__init__(
            target_system, target_component, mission_type, timeouts or MissionTimeouts()
        )
        self.items = [replace(it, seq=i, mission_type=mission_type) for i, it in enumerate(items)]
        self.requested: set[int] = set()
        self._step = self.timeouts.default_s

    def _start(self, now: float) -> list[Message]:
        ts, tc = self.target
        count = mavlink.MAVLink_mission_count_message(ts, tc, len(self.items), self.mission_type)
        what = "MISSION_ACK" if not self.items else "MISSION_REQUEST_INT for item 0"
        return self._send(count, now, self.timeouts.default_s, what)

    def _deadline_step(self) -> float:
        return self._step

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if self.done or not self.started or not self._ours(msg):
            return []
        t = msg.get_type()
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            if not 0 <= seq < len(self.items):
                self._fail(f"the vehicle asked for item {seq} of {len(self.items)}")
                return []
            self.requested.add(seq)
            last = seq == len(self.items) - 1
            self._step = self.timeouts.default_s if last else self.timeouts.item_s
            waiting = "MISSION_ACK" if last else f"MISSION_REQUEST_INT for item {seq + 1}"
            return self._send(self.items[seq].message(*self.target), now, self._step, waiting)
        if t == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                if len(self.requested) < len(self.items):
                    self._fail(
                        f"accepted after only {len(self.requested)} of {len(self.items)} items",
                        msg.type,
                    )
                else:
                    self._finish()
            else:
                self._fail(f"the vehicle answered {mission_result_name(msg.type)}", msg.type)
        return []


class MissionDownload(_Transfer):
    what = "mission download"

    def __init__(
        self,
        target_system: int,
        target_component: int,
        mission_type: int = MISSION,
        timeouts: MissionTimeouts | None = None,
    ) -> None:
        super().__init__(
            target_system, target_component, mission_type, timeouts or MissionTimeouts()
        )
        self.count: int | None = None
        self.items: list[MissionItem] = []
        self._step = self.timeouts.default_s

    def _start(self, now: float) -> list[Message]:
        ts, tc = self.target
        return self._send(
            mavlink.MAVLink_mission_request_list_message(ts, tc, self.mission_type),
            now,
            self.timeouts.default_s,
            "MISSION_COUNT",
        )

    def _deadline_step(self) -> float:
        return self._step

    def _request(self, seq: int, now: float) -> list[Message]:
        ts, tc = self.target
        self._step = self.timeouts.item_s
        return self._send(
            mavlink.MAVLink_mission_request_int_message(ts, tc, seq, self.mission_type),
            now,
            self._step,
            f"MISSION_ITEM_INT {seq}",
        )

    def _ack(self) -> Message:
        ts, tc = self.target
        return mavlink.MAVLink_mission_ack_message(
            ts, tc, mavlink.MAV_MISSION_ACCEPTED, self.mission_type
        )

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if self.done or not self.started or not self._ours(msg):
            return []
        t = msg.get_type()
        if t == "MISSION_COUNT" and self.count is None:
            self.count = int(msg.count)
            if self.count == 0:
                self._finish()
                return [self._ack()]
            return self._request(0, now)
        if t == "MISSION_ITEM_INT" and self.count is not None and msg.seq == len(self.items):
            self.items.append(MissionItem.from_message(msg))
            if len(self.items) == self.count:
                self._finish()
                return [self._ack()]
            return self._request(len(self.items), now)
        if t == "MISSION_ACK" and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self._fail(f"the vehicle answered {mission_result_name(msg.type)}", msg.type)
        return []


class MissionClear(_Transfer):
    what = "mission clear"

    def _start(self, now: float) -> list[Message]:
        ts, tc = self.target
        return self._send(
            mavlink.MAVLink_mission_clear_all_message(ts, tc, self.mission_type),
            now,
            self.timeouts.default_s,
            "MISSION_ACK",
        )

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if self.done or not self.started or not self._ours(msg) or msg.get_type() != "MISSION_ACK":
            return []
        if msg.type == mavlink.MAV_MISSION_ACCEPTED:
            self._finish()
        else:
            self._fail(f"the vehicle answered {mission_result_name(msg.type)}", msg.type)
        return []


class MissionClient:
    """Upload, download and clear missions of the connection's vehicle (raises MissionError)."""

    def __init__(self, conn: Connection, timeouts: MissionTimeouts | None = None) -> None:
        self.conn = conn
        self.timeouts = timeouts or MissionTimeouts()

    def _target(self) -> tuple[int, int]:
        ts, tc = self.conn.target_system, self.conn.target_component
        if ts is None or tc is None:
            raise VehicleNotFound(f"no vehicle on {self.conn.address} yet: wait_for_vehicle first")
        return ts, tc

    def _run(self, tx: _Transfer, n_items: int) -> None:
        t = self.timeouts
        bound = (n_items + 2) * (t.retries + 1) * t.default_s
        if not self.conn.run(tx, bound) and not tx.done:
            tx._fail(f"did not finish within {bound:g} s")
        if tx.status is not TransferStatus.DONE:
            raise MissionError(tx.error)

    def upload(self, items: list[MissionItem], mission_type: int = MISSION) -> None:
        self._run(MissionUpload(items, *self._target(), mission_type, self.timeouts), len(items))

    def download(self, mission_type: int = MISSION) -> list[MissionItem]:
        tx = MissionDownload(*self._target(), mission_type, self.timeouts)
        self._run(tx, 1000)
        return tx.items

    def clear(self, mission_type: int = MISSION) -> None:
        self._run(MissionClear(*self._target(), mission_type, self.timeouts), 0)
