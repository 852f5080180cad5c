"""The MAVLink command protocol (mavlink.io/en/services/command.html), sender side.

`CommandTransaction` is a pure state machine: `tick(now)` sends the command
(first call) and retransmits it when no COMMAND_ACK came within `timeout_s`
(COMMAND_LONG with `confirmation` 1, 2, ...; COMMAND_INT has no such field),
`on_message(msg, now)` takes the COMMAND_ACK. MAV_RESULT_IN_PROGRESS stops the
retransmissions and extends the wait to `in_progress_timeout_s` from each
progress report; any other result ends it. After `retries` retransmissions
without an answer it ends as TIMED_OUT. `CommandClient` runs transactions
over a Connection and turns failures into exceptions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.connection import Connection, Message
from autopilot_bridge.errors import CommandError, CommandTimeout, VehicleNotFound

DEFAULT_TIMEOUT_S = 0.5  # MAVSDK's default
DEFAULT_RETRIES = 3
DEFAULT_IN_PROGRESS_TIMEOUT_S = 3.0
DEFAULT_MAX_TOTAL_S = 30.0  # a command may report progress, but never for ever
# MAV_RESULT values of the current spec that pymavlink 2.4.50's common.py lacks
MAV_RESULT_CANCELLED = 6
MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME = 9
_EXTRA_RESULT_NAMES: Mapping[int, str] = MappingProxyType(
    {
        MAV_RESULT_CANCELLED: "MAV_RESULT_CANCELLED",
        MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME: "MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME",
    }
)


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    name = entry.name.removeprefix("MAV_CMD_") if entry is not None else "UNKNOWN"
    return f"{name} ({command})"


def result_name(result: int | None) -> str:
    if result is None:
        return "no answer"
    if result in _EXTRA_RESULT_NAMES:
        return _EXTRA_RESULT_NAMES[result]
    entry = mavlink.enums["MAV_RESULT"].get(result)
    if entry is None or entry.name.endswith("ENUM_END"):
        return f"MAV_RESULT {result}"
    return entry.name


@dataclass(frozen=True)
class CommandRequest:
    """One command: COMMAND_LONG when frame is None, else COMMAND_INT (x, y as integers)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    target_system: int
    target_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1
    frame: int | None = None

    @classmethod
    def long(
        cls,
        command: int,
        *params: float,
        target_system: int,
        target_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
    ) -> CommandRequest:
        if len(params) > 7:
            raise ValueError(f"{command_name(command)}: at most 7 parameters, got {len(params)}")
        p1, p2, p3, p4, p5, p6, p7 = (*(float(v) for v in params), *(0.0,) * (7 - len(params)))
        return cls(command, (p1, p2, p3, p4, p5, p6, p7), target_system, target_component)

    @classmethod
    def int_(
        cls,
        command: int,
        frame: int,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        *,
        target_system: int,
        target_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
    ) -> CommandRequest:
        return cls(
            command,
            (p1, p2, p3, p4, float(int(x)), float(int(y)), z),
            target_system,
            target_component,
            frame,
        )

    def message(self, confirmation: int) -> Message:
        p = self.params
        if self.frame is None:
            return mavlink.MAVLink_command_long_message(
                self.target_system, self.target_component, self.command, min(confirmation, 255), *p
            )
        return mavlink.MAVLink_command_int_message(
            self.target_system,
            self.target_component,
            self.frame,
            self.command,
            0,
            0,
            p[0],
            p[1],
            p[2],
            p[3],
            int(p[4]),
            int(p[5]),
            p[6],
        )


class CommandStatus(Enum):
    NOT_SENT = "not sent"
    WAITING = "waiting"  # sent, no ACK yet
    IN_PROGRESS = "in progress"
    DONE = "done"  # a final COMMAND_ACK came (see result)
    TIMED_OUT = "timed out"


@dataclass(frozen=True)
class CommandOutcome:
    command: int
    status: CommandStatus
    result: int | None  # MAV_RESULT, None if no final ACK
    attempts: int
    elapsed_s: float
    progress: int = 0
    result_param2: int = 0
    in_progress_reports: int = 0

    @property
    def accepted(self) -> bool:
        return self.status is CommandStatus.DONE and self.result == mavlink.MAV_RESULT_ACCEPTED

    def describe(self) -> str:
        if self.status is CommandStatus.TIMED_OUT:
            return (
                f"{command_name(self.command)}: no answer from the vehicle after "
                f"{self.attempts} attempts in {self.elapsed_s:.2f} s"
            )
        return f"{command_name(self.command)}: {result_name(self.result)}"


class CommandTransaction:
    """One command's exchange; pure (fed messages and clock values, returns what to send)."""

    def __init__(
        self,
        request: CommandRequest,
        our_system: int,
        our_component: int,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        retries: int = DEFAULT_RETRIES,
        in_progress_timeout_s: float = DEFAULT_IN_PROGRESS_TIMEOUT_S,
    ) -> None:
        if not (timeout_s > 0 and in_progress_timeout_s > 0 and retries >= 0):
            raise ValueError("timeouts must be > 0 and retries >= 0")
        self.request = request
        self.our = (our_system, our_component)
        self.timeout_s = timeout_s
        self.retries = retries
        self.in_progress_timeout_s = in_progress_timeout_s
        self.status = CommandStatus.NOT_SENT
        self.attempts = 0
        self.result: int | None = None
        self.progress = 0
        self.result_param2 = 0
        self.in_progress_reports = 0
        self.started_s = math.nan
        self.finished_s = math.nan
        self.deadline_s = math.inf

    @property
    def done(self) -> bool:
        return self.status in (CommandStatus.DONE, CommandStatus.TIMED_OUT)

    def _send(self, now: float) -> list[Message]:
        msg = self.request.message(confirmation=self.attempts)
        self.attempts += 1
        self.deadline_s = now + self.timeout_s
        return [msg]

    def tick(self, now: float) -> list[Message]:
        if self.status is CommandStatus.NOT_SENT:
            self.status = CommandStatus.WAITING
            self.started_s = now
            return self._send(now)
        if self.done or now < self.deadline_s:
            return []
        if self.status is CommandStatus.WAITING and self.attempts <= self.retries:
            return self._send(now)
        self._finish(CommandStatus.TIMED_OUT, now)
        return []

    def on_message(self, msg: Message, now: float) -> list[Message]:
        if self.done or self.status is CommandStatus.NOT_SENT or msg.get_type() != "COMMAND_ACK":
            return []
        if msg.command != self.request.command:
            return []
        if msg.get_srcSystem() != self.request.target_system:
            return []
        # MAVLink 1 ACKs have no target fields; 0 means "everybody".
        ts, tc = getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)
        if ts not in (0, self.our[0]) or tc not in (0, self.our[1]):
            return []
        self.progress = int(getattr(msg, "progress", 0) or 0)
        self.result_param2 = int(getattr(msg, "result_param2", 0) or 0)
        if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
            self.status = CommandStatus.IN_PROGRESS
            self.in_progress_reports += 1
            self.deadline_s = now + self.in_progress_timeout_s
            return []
        self.result = int(msg.result)
        self._finish(CommandStatus.DONE, now)
        return []

    def abort(self, now: float) -> None:
        """Give up (the caller's overall limit passed)."""
        if not self.done:
            self._finish(CommandStatus.TIMED_OUT, now)

    def _finish(self, status: CommandStatus, now: float) -> None:
        self.status = status
        self.finished_s = now
        self.deadline_s = math.inf

    def outcome(self) -> CommandOutcome:
        end = self.finished_s if math.isfinite(self.finished_s) else math.nan
        return CommandOutcome(
            self.request.command,
            self.status,
            self.result,
            self.attempts,
            end - self.started_s,
            self.progress,
            self.result_param2,
            self.in_progress_reports,
        )


def raise_for_outcome(outcome: CommandOutcome) -> CommandOutcome:
    """Return an accepted outcome; raise CommandTimeout / CommandError for anything else."""
    if outcome.accepted:
        return outcome
    if outcome.status is not CommandStatus.DONE:
        raise CommandTimeout(outcome.describe(), outcome.command, outcome.attempts)
    hint = {
        mavlink.MAV_RESULT_DENIED: "the vehicle refused it (check its STATUSTEXT for why)",
        mavlink.MAV_RESULT_TEMPORARILY_REJECTED: "not possible right now, try again later",
        mavlink.MAV_RESULT_UNSUPPORTED: "the vehicle does not know this command",
        mavlink.MAV_RESULT_FAILED: "the vehicle tried and failed",
        MAV_RESULT_CANCELLED: "the vehicle cancelled it",
        MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME: "the frame is not supported",
    }.get(outcome.result or 0, "")
    raise CommandError(
        f"{outcome.describe()}" + (f": {hint}" if hint else ""),
        outcome.command,
        outcome.result if outcome.result is not None else -1,
    )


class CommandClient:
    """Sends commands to the connection's vehicle and waits (bounded) for the final answer."""

    def __init__(
        self,
        conn: Connection,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        retries: int = DEFAULT_RETRIES,
        in_progress_timeout_s: float = DEFAULT_IN_PROGRESS_TIMEOUT_S,
        max_total_s: float = DEFAULT_MAX_TOTAL_S,
    ) -> None:
        self.conn = conn
        self.timeout_s = timeout_s
        self.retries = retries
        self.in_progress_timeout_s = in_progress_timeout_s
        self.max_total_s = max_total_s

    def _target(self) -> tuple[int, int]:
        ts, tc = self.conn.target_system, self.conn.target_component
        if ts is None or tc is None:
            raise VehicleNotFound(f"no vehicle on {self.conn.address} yet: wait_for_vehicle first")
        return ts, tc

    def request_long(self, command: int, *params: float) -> CommandRequest:
        ts, tc = self._target()
        return CommandRequest.long(command, *params, target_system=ts, target_component=tc)

    def send(self, request: CommandRequest) -> CommandOutcome:
        """Run one command to its end (accepted, refused or timed out); never raises for those."""
        tx = CommandTransaction(
            request,
            self.conn.source_system,
            self.conn.source_component,
            self.timeout_s,
            self.retries,
            self.in_progress_timeout_s,
        )
        if not self.conn.run(tx, self.max_total_s):
            tx.abort(self.conn.clock.now())
        return tx.outcome()

    def long(self, command: int, *params: float) -> CommandOutcome:
        """COMMAND_LONG; raises CommandError / CommandTimeout unless ACCEPTED."""
        return raise_for_outcome(self.send(self.request_long(command, *params)))

    def int_(
        self,
        command: int,
        frame: int,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
    ) -> CommandOutcome:
        """COMMAND_INT; raises CommandError / CommandTimeout unless ACCEPTED."""
        ts, tc = self._target()
        req = CommandRequest.int_(
            command, frame, p1, p2, p3, p4, x, y, z, target_system=ts, target_component=tc
        )
        return raise_for_outcome(self.send(req))
