"""Errors a user can cause, reported by the `uasnet` CLI as one line and a non-zero exit.

Every package's own user-facing error (ScenarioError, PolicyError, BridgeError, FleetError)
derives from `UserError`, so one handler (uasnet.cli) reports them all the same way:
`uasnet: FILE: what was wrong` (or `uasnet: --option: what was wrong`).
"""


class UserError(Exception):
    """Something the user can fix (a bad argument, a wrong path, a bad file)."""

    exit_code = 2
    """The process exit status when this ends a command."""


class ScenarioError(UserError):
    """A scenario file cannot be used; the message names file, field and expectation."""
