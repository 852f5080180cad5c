"""One module per `uasnet` subcommand: `add_arguments` (standard library only) and `run(args)`,
which imports the work it runs when it runs."""

from __future__ import annotations

import argparse

SEED_MAX = 2**63 - 1
"""A run seed's range, as the scenario's run.seed (numpy's SeedSequence takes no negative)."""


def seed_arg(text: str) -> int:
    """argparse type of a seed option: an integer in 0..SEED_MAX."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"expected an integer in 0..{SEED_MAX}, got {text!r}")
    return value
