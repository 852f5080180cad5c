"""Reading parameters (mavlink.io/en/services/parameter.html): PARAM_REQUEST_READ by name.

`ParamRead` is a pure state machine: it sends PARAM_REQUEST_READ (index -1,
by name), retransmits it after `timeout_s` without the matching PARAM_VALUE,
and ends with the value or TIMED_OUT after `retries` retransmissions. PX4
sends integer parameters bytewise (the int's bits in the float field); they
are decoded here.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.connection import Connection, Message
from autopilot_bridge.errors import ParameterError, VehicleNotFound

DEFAULT_TIMEOUT_S = 0.5
DEFAULT_RETRIES = 3
PARAM_ID_LEN = 16
_INT_TYPES = frozenset(
    {
        mavlink.MAV_PARAM_TYPE_UINT8,
        mavlink.MAV_PARAM_TYPE_INT8,
        mavlink.MAV_PARAM_TYPE_UINT16,
        mavlink.MAV_PARAM_TYPE_INT16,
        mavlink.MAV_PARAM_TYPE_UINT32,
        mavlink.MAV_PARAM_TYPE_INT32,
    }
)


def decode_param_value(raw: float, param_type: int) -> float:
    """The value of a PARAM_VALUE, integer types decoded bytewise (PX4)."""
    if param_type in _INT_TYPES:
        (v,) = struct.unpack("<i", struct.pack("<f", raw))
        if param_type == mavlink.MAV_PARAM_TYPE_UINT32:
            v &= 0xFFFFFFFF
        return float(v)
    return float(raw)


def _param_id(msg: Message) -> str:
    pid = msg.param_id
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", errors="replace")
    return str(pid).rstrip("\x00")


@dataclass(frozen=True)
class ParamValue:
    name: str
    value: float
    type: int
    index: int


class ParamRead:
    """Read one parameter by name; pure state machine."""

    def __init__(
        self,
        name: str,
        target_system: int,
        target_component: int,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        retries: int = DEFAULT_RETRIES,
    ) -> None:
        if not name or len(name) > PARAM_ID_LEN:
            raise ParameterError(f"parameter name {name!r} must be 1-{PARAM_ID_LEN} characters")
        self.name = name
        self.target = (target_system, target_component)
        self.timeout_s = timeout_s
        self.retries = retries
        self.attempts = 0
        self.deadline_s = -math.inf
        self.value: ParamValue | None = None
        self.timed_out = False

    @property
    def done(self) -> bool:
        return self.value is not None or self.timed_out

    def tick(self, now: float) -> list[Message]:
        if self.done or now < self.deadline_s:
            return []
        if self.attempts > self.retries:
            self.timed_out = True
            return []
        self.attempts += 1
        self.deadline_s = now + self.timeout_s
        return [
            mavlink.MAVLink_param_request_read_message(
                self.target[0], self.target[1], self.name.encode("ascii"), -1
            )
        ]

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if self.done or msg.get_type() != "PARAM_VALUE":
            return []
        if msg.get_srcSystem() != self.target[0] or _param_id(msg) != self.name:
            return []
        self.value = ParamValue(
            self.name,
            decode_param_value(msg.param_value, msg.param_type),
            int(msg.param_type),
            int(msg.param_index),
        )
        return []


def read_param(
    conn: Connection,
    name: str,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
) -> float:
    """Read one parameter of the connection's vehicle; raises ParameterError on no answer."""
    ts, tc = conn.target_system, conn.target_component
    if ts is None or tc is None:
        raise VehicleNotFound(f"no vehicle on {conn.address} yet: wait_for_vehicle first")
    machine = ParamRead(name, ts, tc, timeout_s, retries)
    conn.run(machine, timeout_s * (retries + 2))
    if machine.value is None:
        raise ParameterError(
            f"parameter {name} of system {ts}: no PARAM_VALUE after {machine.attempts} requests "
            "(unknown to the vehicle, or the link is down)"
        )
    return machine.value.value
