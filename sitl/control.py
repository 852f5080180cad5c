"""Control-port commands every serve mode understands (real time, lockstep, companions).

    "fault K blackout S [API|GCS]"  vehicle K's links (or one of them) drop everything, both
                                    ways, for S simulated seconds from now   -> "ok T"
    "fault K loss P [API|GCS]"      ... drop each datagram with probability P -> "ok T"
    "fault K clear"                 no fault on vehicle K's links            -> "ok T"

so that a test harness outside the process (MAVSDK, pymavlink, a CI script) can cut a
vehicle's link and watch what its client does (sitl.mavlink.link, Fleet.set_link_fault).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sitl.fleet import Fleet

LINK_NAMES = ("API", "GCS")


def fault_command(fleet: Fleet, args: list[str]) -> str:
    """Apply one "fault ..." command (args after the word "fault"); the reply line."""
    usage = "error usage: fault K blackout SECONDS | fault K loss P | fault K clear [API|GCS]"
    if len(args) < 2:
        return usage
    try:
        k = int(args[0])
    except ValueError:
        return f"error fault needs a vehicle index, got {args[0]!r}"
    if not 0 <= k < fleet.n:
        return f"error vehicle index {k} is not in 0..{fleet.n - 1}"
    what, rest = args[1], args[2:]
    value: float | None = None
    if what in ("blackout", "loss"):
        if not rest:
            return usage
        try:
            value = float(rest[0])
        except ValueError:
            return f"error fault {what} needs a number, got {rest[0]!r}"
        rest = rest[1:]
    elif what != "clear":
        return usage
    links = LINK_NAMES
    if rest:
        if len(rest) > 1 or rest[0].upper() not in LINK_NAMES:
            return f"error link must be API or GCS, got {' '.join(rest)!r}"
        links = (rest[0].upper(),)
    if what == "blackout":
        assert value is not None
        if not (math.isfinite(value) and 0.0 <= value <= 86_400.0):
            return f"error blackout must be 0..86400 simulated seconds, got {value:g}"
        fleet.set_link_fault(k, blackout_s=value, links=links)
    elif what == "loss":
        assert value is not None
        if not 0.0 <= value <= 1.0:
            return f"error loss must be a probability in [0, 1], got {value:g}"
        fleet.set_link_fault(k, loss=value, links=links)
    else:
        fleet.set_link_fault(k, blackout_s=-math.inf, loss=0.0, links=links)
    return f"ok {fleet.time_s!r}"
