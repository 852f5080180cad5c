"""Exceptions a user of the bridge can cause or meet; each message names what was wrong."""

from __future__ import annotations

from scenarios.errors import UserError


class BridgeError(UserError):
    """Base class of every error the bridge raises on purpose: the vehicle or the radio did not
    answer, refused, or a link was lost (exit status 1: the command ran and failed)."""

    exit_code = 1


class UrlError(BridgeError, ValueError):
    """A connection URL that cannot be used (scheme, host, port, device or baud rate)."""


class ConnectionFailed(BridgeError):
    """The link could not be opened (port in use, no such serial device, ...)."""


class VehicleNotFound(BridgeError):
    """No autopilot heartbeat arrived on the link in time."""


class LinkLost(BridgeError):
    """The vehicle's heartbeat stopped for longer than the link timeout."""


class CommandError(BridgeError):
    """A command the vehicle answered with something other than MAV_RESULT_ACCEPTED."""

    def __init__(self, message: str, command: int, result: int) -> None:
        super().__init__(message)
        self.command = command
        self.result = result


class CommandTimeout(BridgeError):
    """A command that got no final COMMAND_ACK after every retransmission."""

    def __init__(self, message: str, command: int, attempts: int) -> None:
        super().__init__(message)
        self.command = command
        self.attempts = attempts


class MissionError(BridgeError):
    """A mission upload, download or clear that failed (NACK or timeout)."""


class ParameterError(BridgeError):
    """A parameter that could not be read (unknown to the vehicle, or no answer)."""


class SetpointError(BridgeError, ValueError):
    """A setpoint refused before sending: non-finite field, wrong frame, impossible limits."""


class OffboardError(BridgeError):
    """The offboard session could not start or was ended by the vehicle."""
