"""Errors a user can cause, reported by the CLI as one line and a non-zero exit."""


class UserError(Exception):
    """Something the user can fix (a bad argument, a wrong path); exit status 2."""
