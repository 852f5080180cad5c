"""Mission storage and the mission micro-protocol (upload, download, clear), vehicle side.

Items are kept as MISSION_ITEM_INT fields. A new plan replaces the old one only
once every item has arrived and validated (MISSION_ACK ACCEPTED); anything
else leaves the stored plan untouched.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import common as mav

M = mav

NAV_WITH_POSITION = frozenset(
    {
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_NAV_LOITER_UNLIM,
        M.MAV_CMD_NAV_LOITER_TIME,
        M.MAV_CMD_NAV_LAND,
        M.MAV_CMD_NAV_TAKEOFF,
    }
)
FLOWN = NAV_WITH_POSITION | {
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_DO_JUMP,
    M.MAV_CMD_DO_CHANGE_SPEED,
}
# Accepted in a plan so that ordinary GCS plans upload, but without effect in the SITL.
IGNORED = frozenset(
    {
        M.MAV_CMD_DO_MOUNT_CONTROL,
        M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
        M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
        M.MAV_CMD_IMAGE_START_CAPTURE,
        M.MAV_CMD_IMAGE_STOP_CAPTURE,
        M.MAV_CMD_VIDEO_START_CAPTURE,
        M.MAV_CMD_VIDEO_STOP_CAPTURE,
        M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
        M.MAV_CMD_SET_CAMERA_MODE,
        M.MAV_CMD_CONDITION_DELAY,
        M.MAV_CMD_DO_SET_ROI_LOCATION,
        M.MAV_CMD_DO_SET_ROI_NONE,
    }
)
GLOBAL_ITEM_FRAMES = frozenset(
    {
        M.MAV_FRAME_GLOBAL,
        M.MAV_FRAME_GLOBAL_INT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
MISSION_TYPES = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY)
RETRY_S = 0.25
"""Re-request the item still missing this long after the last request (PX4's
MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT, simulated seconds) until the partner's round trip is
known; then sooner (`RttEstimator`), never later."""
RETRY_MIN_S = 0.02
"""The soonest a missing item is asked for again (simulated seconds: two physics steps at
100 Hz)."""
PROTOCOL_TIMEOUT_S = 5.0
"""Give the upload up when the partner has sent nothing for this long (PX4's
MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT)."""
FINAL_ACK_REPEATS = 5
FINAL_ACK_GAP_S = 0.1
"""The final MISSION_ACK of an upload goes out once more every FINAL_ACK_GAP_S, 5 times (half
a second): MAVSDK waits for it at least one 0.5 s timeout without sending anything again, so
on a lossy link one lost ACK would fail the whole upload. (PX4 sends it once, and again if the
last item is repeated, which is kept too.) The repeats stop as soon as the partner starts
anything else with the mission protocol (MAVSDK takes a stray ACCEPTED during its next upload
for a protocol error). A duplicate ACK after the first is ignored by clients."""


class RttEstimator:
    """The partner's round trip (a request out, its item in), smoothed as TCP does (RFC 6298:
    SRTT, RTTVAR, Karn's rule: no sample from an item that was asked for twice), in simulated
    seconds, so it follows the speed-up.

    Why re-ask sooner than PX4's fixed 0.25 s: MAVSDK's upload client counts every 0.5 s
    without a request against the item it sent last (5 and the upload fails) and sends one
    item at most 5 times; with 30 % loss each way two requests 0.25 s apart are both lost
    9 % of the time, which burns its retries without a send. A request soon after the
    answer is overdue (but not before it could be back: a duplicate burns one too) leaves
    only the 5 sends, so only an item lost 5 times fails the upload (benchmarks/
    mission_upload_model.py)."""

    def __init__(self) -> None:
        self.srtt: float | None = None
        self.rttvar = 0.0

    def sample(self, rtt_s: float) -> None:
        rtt_s = max(rtt_s, 0.0)
        if self.srtt is None:
            self.srtt, self.rttvar = rtt_s, rtt_s / 2.0
        else:
            self.rttvar = 0.75 * self.rttvar + 0.25 * abs(self.srtt - rtt_s)
            self.srtt = 0.875 * self.srtt + 0.125 * rtt_s

    def retry_s(self) -> float:
        """How long after a request the item counts as lost."""
        if self.srtt is None:
            return RETRY_S
        return min(RETRY_S, self.srtt + max(RETRY_MIN_S, 4.0 * self.rttvar))


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7

    @classmethod
    def from_msg(cls, msg: mav.MAVLink_message) -> MissionItem:
        """From MISSION_ITEM_INT or the legacy float MISSION_ITEM."""
        if msg.get_type() == "MISSION_ITEM":

            def to_int(v: float) -> int:
                return round(v * 1e7) if math.isfinite(v) else 0x7FFFFFFF

            x, y = to_int(msg.x), to_int(msg.y)
        else:
            x, y = int(msg.x), int(msg.y)
        return cls(
            int(msg.seq),
            int(msg.frame),
            int(msg.command),
            int(msg.current),
            int(msg.autocontinue),
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            x,
            y,
            float(msg.z),
            int(getattr(msg, "mission_type", 0)),
        )


def validate_item(item: MissionItem) -> int:
    """MAV_MISSION_RESULT for one mission item (MAV_MISSION_ACCEPTED if fine)."""
    if item.mission_type != M.MAV_MISSION_TYPE_MISSION:
        return M.MAV_MISSION_ACCEPTED
    cmd = item.command
    if cmd not in FLOWN and cmd not in IGNORED:
        return M.MAV_MISSION_UNSUPPORTED
    if cmd in NAV_WITH_POSITION:
        if item.frame not in GLOBAL_ITEM_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        needs_latlon = cmd in (
            M.MAV_CMD_NAV_WAYPOINT,
            M.MAV_CMD_NAV_LOITER_TIME,
            M.MAV_CMD_NAV_LOITER_UNLIM,
        )
        if needs_latlon and (item.x == 0x7FFFFFFF or not -90e7 <= item.x <= 90e7):
            return M.MAV_MISSION_INVALID_PARAM5_X
        if needs_latlon and (item.y == 0x7FFFFFFF or not -180e7 <= item.y <= 180e7):
            return M.MAV_MISSION_INVALID_PARAM6_Y
        if cmd != M.MAV_CMD_NAV_LAND and not math.isfinite(item.z):
            return M.MAV_MISSION_INVALID_PARAM7
    if cmd == M.MAV_CMD_NAV_LOITER_TIME and not (math.isfinite(item.param1) and item.param1 >= 0):
        return M.MAV_MISSION_INVALID_PARAM1
    if cmd == M.MAV_CMD_DO_JUMP and not (math.isfinite(item.param1) and item.param1 >= 0):
        return M.MAV_MISSION_INVALID_PARAM1
    return M.MAV_MISSION_ACCEPTED


def validate_plan(items: list[MissionItem]) -> int:
    for it in items:
        r = validate_item(it)
        if r != M.MAV_MISSION_ACCEPTED:
            return r
    for it in items:
        if it.command == M.MAV_CMD_DO_JUMP and int(it.param1) >= len(items):
            return M.MAV_MISSION_INVALID_PARAM1
    return M.MAV_MISSION_ACCEPTED


def item_int_msg(
    item: MissionItem, target_system: int, target_component: int, current_seq: int
) -> mav.MAVLink_mission_item_int_message:
    return mav.MAVLink_mission_item_int_message(
        target_system,
        target_component,
        item.seq,
        item.frame,
        item.command,
        1 if item.seq == current_seq else 0,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.mission_type,
    )


def item_float_msg(
    item: MissionItem, target_system: int, target_component: int, current_seq: int
) -> mav.MAVLink_mission_item_message:
    return mav.MAVLink_mission_item_message(
        target_system,
        target_component,
        item.seq,
        item.frame,
        item.command,
        1 if item.seq == current_seq else 0,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x / 1e7,
        item.y / 1e7,
        item.z,
        item.mission_type,
    )


Send = Callable[[mav.MAVLink_message], None]


@dataclass
class _Upload:
    mission_type: int
    count: int
    peer: tuple[int, int]
    use_int: bool
    items: list[MissionItem]
    last_sent_s: float
    last_received_s: float
    send: Send
    """Where the requests go: the link the upload came in on."""
    first_sent_s: float = 0.0
    """When the missing item was first asked for."""
    asked_again: bool = False
    """The missing item was asked for more than once (its round trip is no sample)."""


@dataclass
class _Finished:
    """The last upload that completed, so that a lost final MISSION_ACK can be sent again
    when the partner repeats its last item (as PX4 does), and its repeats."""

    mission_type: int
    count: int
    peer: tuple[int, int]
    result: int
    send: Send
    repeats_left: int = FINAL_ACK_REPEATS
    next_repeat_s: float = 0.0


class MissionProtocol:
    """Vehicle side of the mission protocol for every mission_type.

    `on_plan(mission_type, items)` is called when a new plan is accepted
    (including an empty one after a clear).
    """

    def __init__(self, on_plan: Callable[[int, list[MissionItem]], None]) -> None:
        self.plans: dict[int, list[MissionItem]] = {t: [] for t in MISSION_TYPES}
        self._upload: _Upload | None = None
        self._finished: _Finished | None = None
        self._on_plan = on_plan
        self.current_seq = 0
        self.rtt: dict[tuple[int, int], RttEstimator] = {}
        """Each partner's round trip (by system and component id), kept from one upload to
        the next."""

    # ------------------------------------------------------------------ upload
    def _request(self, up: _Upload, now: float, again: bool = False) -> None:
        seq = len(up.items)
        ts, tc = up.peer
        if up.use_int:
            up.send(mav.MAVLink_mission_request_int_message(ts, tc, seq, up.mission_type))
        else:
            up.send(mav.MAVLink_mission_request_message(ts, tc, seq, up.mission_type))
        up.last_sent_s = now
        if again:
            up.asked_again = True
        else:
            up.first_sent_s, up.asked_again = now, False

    def _ack(self, send: Send, peer: tuple[int, int], result: int, mission_type: int) -> None:
        send(mav.MAVLink_mission_ack_message(peer[0], peer[1], result, mission_type))

    def on_count(self, msg: mav.MAVLink_message, now: float, send: Send) -> None:
        mtype = int(getattr(msg, "mission_type", 0))
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in MISSION_TYPES:
            self._ack(send, peer, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if msg.count == 0:
            self._upload = None
            self._accept(mtype, [])
            self._ack(send, peer, M.MAV_MISSION_ACCEPTED, mtype)
            return
        if msg.count > 10_000:
            self._ack(send, peer, M.MAV_MISSION_NO_SPACE, mtype)
            return
        up = self._upload
        if up is not None and up.peer == peer and up.mission_type == mtype and not up.items:
            up.last_received_s = now  # our first request was lost: ask again
            self._request(up, now, again=True)
            return
        self._upload = _Upload(mtype, int(msg.count), peer, True, [], now, now, send)
        self._finished = None
        self._request(self._upload, now)

    def on_item(self, msg: mav.MAVLink_message, now: float, send: Send) -> None:
        up = self._upload
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0))
        done = self._finished
        if up is None and done is not None and (peer, mtype) == (done.peer, done.mission_type):
            if msg.seq == done.count - 1:  # our final MISSION_ACK was lost: send it again
                self._ack(send, peer, done.result, mtype)
                return
        if up is None or mtype != up.mission_type or peer != up.peer:
            # Not expected: PX4 answers with an error so the sender stops.
            self._ack(send, peer, M.MAV_MISSION_DENIED, mtype)
            return
        up.last_received_s = now
        if msg.seq != len(up.items):
            return  # not the item asked for (PX4 ignores it; the retry asks again)
        if not up.asked_again:
            self.rtt.setdefault(peer, RttEstimator()).sample(now - up.first_sent_s)
        up.items.append(MissionItem.from_msg(msg))
        if len(up.items) < up.count:
            self._request(up, now)
            return
        self._upload = None
        result = validate_plan(up.items)
        if result == M.MAV_MISSION_ACCEPTED:
            self._accept(up.mission_type, up.items)
        self._finished = _Finished(
            up.mission_type, up.count, up.peer, result, up.send,
            next_repeat_s=now + FINAL_ACK_GAP_S,
        )  # fmt: skip
        self._ack(send, up.peer, result, up.mission_type)

    def _accept(self, mtype: int, items: list[MissionItem]) -> None:
        items = [replace(it, current=0) for it in items]
        self.plans[mtype] = items
        self._on_plan(mtype, items)

    def stop_ack_repeats(self, msg: mav.MAVLink_message) -> None:
        """The partner of the last upload has moved on (any other mission message from it):
        no more repeats of that upload's final ACK, which it would take for an answer to what
        it does next."""
        done = self._finished
        if done is not None and done.peer == (msg.get_srcSystem(), msg.get_srcComponent()):
            done.repeats_left = 0

    def on_clear(self, msg: mav.MAVLink_message, send: Send) -> None:
        self.stop_ack_repeats(msg)
        mtype = int(getattr(msg, "mission_type", 0))
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == M.MAV_MISSION_TYPE_ALL:
            for t in MISSION_TYPES:
                self._accept(t, [])
        elif mtype in MISSION_TYPES:
            self._accept(mtype, [])
        else:
            self._ack(send, peer, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        self._upload = None
        self._ack(send, peer, M.MAV_MISSION_ACCEPTED, mtype)

    def on_ack(self, msg: mav.MAVLink_message) -> None:
        """A GCS cancelling its own upload (or ending a download)."""
        self.stop_ack_repeats(msg)
        if self._upload is not None and msg.type != M.MAV_MISSION_ACCEPTED:
            self._upload = None

    def tick(self, now: float) -> None:
        """Re-request the missing item every RETRY_S; give up after PROTOCOL_TIMEOUT_S of
        silence from the partner; repeat a finished upload's final ACK."""
        done = self._finished
        if done is not None and done.repeats_left > 0 and now >= done.next_repeat_s:
            done.repeats_left -= 1
            done.next_repeat_s = now + FINAL_ACK_GAP_S
            self._ack(done.send, done.peer, done.result, done.mission_type)
        up = self._upload
        if up is None:
            return
        if now - up.last_received_s > PROTOCOL_TIMEOUT_S:
            self._upload = None
            self._ack(up.send, up.peer, M.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
        elif now - up.last_sent_s > self._retry_s(up.peer):
            self._request(up, now, again=True)

    def _retry_s(self, peer: tuple[int, int]) -> float:
        est = self.rtt.get(peer)
        return RETRY_S if est is None else est.retry_s()

    @property
    def uploading(self) -> bool:
        """Something to do at the next tick (an upload, or a final ACK to repeat)."""
        done = self._finished
        return self._upload is not None or (done is not None and done.repeats_left > 0)

    # ---------------------------------------------------------------- download
    def on_request_list(self, msg: mav.MAVLink_message, send: Send) -> None:
        self.stop_ack_repeats(msg)
        mtype = int(getattr(msg, "mission_type", 0))
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in MISSION_TYPES:
            self._ack(send, peer, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        send(mav.MAVLink_mission_count_message(peer[0], peer[1], len(self.plans[mtype]), mtype))

    def on_request(self, msg: mav.MAVLink_message, send: Send) -> None:
        self.stop_ack_repeats(msg)
        mtype = int(getattr(msg, "mission_type", 0))
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        items = self.plans.get(mtype)
        if items is None or not 0 <= msg.seq < len(items):
            self._ack(send, peer, M.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        cur = self.current_seq if mtype == M.MAV_MISSION_TYPE_MISSION else -1
        if msg.get_type() == "MISSION_REQUEST_INT":
            send(item_int_msg(items[msg.seq], peer[0], peer[1], cur))
        else:
            send(item_float_msg(items[msg.seq], peer[0], peer[1], cur))
