"""Encoding and robust decoding of radio datagrams: the project dialect plus the common HEARTBEAT.

One MAVLink message per datagram is what we send; a datagram may hold several
(other senders), and anything else (garbage, truncated frames, bad CRC, ids of
neither dialect) is counted and dropped, never raised.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

from pymavlink.dialects.v20 import common

Message = Any  # a pymavlink message of either dialect


@dataclass
class WireStats:
    received: int = 0
    sent: int = 0
    parse_errors: int = 0
    unknown_ids: int = 0


def peek_msgid(data: bytes) -> int | None:
    """The message id in a datagram's first MAVLink header (None if it has none)."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | (data[8] << 8) | (data[9] << 16)
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return None


class Wire:
    """Encoder/decoder of one MAVLink component (shared sequence numbers for both dialects)."""

    def __init__(self, dialect: ModuleType, sysid: int, compid: int) -> None:
        self.dialect = dialect
        self.sysid, self.compid = sysid, compid
        self.tx = dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._tx_common = common.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._rx = self._parser(dialect)
        self._rx_common = self._parser(common)
        self.stats = WireStats()

    def _parser(self, module: ModuleType) -> Any:
        rx = module.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        rx.robust_parsing = True
        return rx

    def pack(self, msg: Message) -> bytes:
        """Bytes of one message (either dialect), advancing the sequence number."""
        enc = self.tx if msg.get_msgId() in self.dialect.mavlink_map else self._tx_common
        enc.seq = self.tx.seq
        buf = bytes(msg.pack(enc))
        self.tx.seq = (self.tx.seq + 1) % 256
        self.stats.sent += 1
        return buf

    def heartbeat(self) -> bytes:
        """A HEARTBEAT of a non-autopilot component: MAV_TYPE_GENERIC, MAV_AUTOPILOT_INVALID,
        base_mode 0 (no CUSTOM_MODE_ENABLED), so MAVSDK/QGC do not take it for a vehicle."""
        hb = common.MAVLink_heartbeat_message(
            common.MAV_TYPE_GENERIC,
            common.MAV_AUTOPILOT_INVALID,
            0,
            0,
            common.MAV_STATE_ACTIVE,
            3,
        )
        return self.pack(hb)

    def unpack(self, data: bytes) -> list[Message]:
        """The valid messages of one datagram (the dialect's and the common ones)."""
        msgid = peek_msgid(data)
        if msgid is None:
            self.stats.parse_errors += 1
            return []
        if msgid in self.dialect.mavlink_map:
            rx, module = self._rx, self.dialect
        elif msgid in common.mavlink_map:
            rx, module = self._rx_common, common
        else:
            self.stats.unknown_ids += 1
            return []
        try:
            msgs = rx.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on hostile input
            msgs = []
            self.stats.parse_errors += 1
            rx = None
        if rx is None or rx.buf_len() > 0:  # a truncated tail must not poison the next datagram
            if module is self.dialect:
                self._rx = self._parser(module)
            else:
                self._rx_common = self._parser(module)
        out = []
        for m in msgs:
            if m.get_type() == "BAD_DATA" or m.get_msgId() < 0:
                self.stats.parse_errors += 1
                continue
            out.append(m)
        self.stats.received += len(out)
        return out
