"""When a hosted radio's episode starts by itself (`FleetRadioConfig.start`).

"airborne": after the first physics step at which every vehicle is in the air at (nearly)
the mission altitude; "offboard": also every vehicle in OFFBOARD for OFFBOARD_SETTLE_S.
("now" and "manual" are the host's: at creation, or when it is told.) Vehicles whose
companion is gone do not count. The rule reads its fleet through `FleetView`: the time,
the positions and each vehicle's in_air and mode.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, Protocol

import numpy as np

from mavproto.px4_modes import Px4Mode
from sitl.model.arrays import FloatArray

EpisodeStart = Literal["airborne", "offboard", "now", "manual"]
EPISODE_STARTS: tuple[EpisodeStart, ...] = ("airborne", "offboard", "now", "manual")
OFFBOARD_SETTLE_S = 2.0
"""'offboard' start: how long every vehicle must have been in OFFBOARD (simulated seconds),
so that the last companion to take control has seen it in a heartbeat (1 Hz) and is waiting
for the first scan."""


class AutopilotView(Protocol):
    """What the rule reads of one vehicle (an `Autopilot`)."""

    @property
    def in_air(self) -> bool: ...

    @property
    def mode(self) -> Px4Mode: ...


class FleetView(Protocol):
    """What the rule reads of the fleet (a `Fleet`)."""

    @property
    def time_s(self) -> float: ...

    @property
    def position_ned_m(self) -> FloatArray:
        """(vehicles, 3), the area's NED frame."""
        ...

    @property
    def autopilots(self) -> Sequence[AutopilotView]: ...


class EpisodeStartRule:
    """Asked after every physics step (`due`) until the episode has started."""

    def __init__(self, fleet: FleetView, start: EpisodeStart, min_height_m: float) -> None:
        self.fleet = fleet
        self.start = start
        self.min_height_m = min_height_m
        """'airborne': every vehicle at least this high above home."""
        self._offboard_since_s: float | None = None

    def due(self, present: Sequence[int]) -> bool:
        """Whether an automatic start is due now; `present`: the UAVs that still have a
        companion."""
        if self.start == "airborne":
            return self.airborne(present)
        if self.start == "offboard":
            return self.under_control(present)
        return False

    def airborne(self, present: Sequence[int]) -> bool:
        """Every present vehicle in the air at (nearly) the mission altitude."""
        aps = self.fleet.autopilots
        if not present or not all(aps[k].in_air for k in present):
            return False
        return bool(np.all(-self.fleet.position_ned_m[list(present), 2] >= self.min_height_m))

    def under_control(self, present: Sequence[int]) -> bool:
        """Airborne, and every present vehicle in OFFBOARD for at least OFFBOARD_SETTLE_S."""
        aps = self.fleet.autopilots
        if not (self.airborne(present) and all(aps[k].mode is Px4Mode.OFFBOARD for k in present)):
            self._offboard_since_s = None
            return False
        now = self.fleet.time_s
        if self._offboard_since_s is None:
            self._offboard_since_s = now
        return now - self._offboard_since_s >= OFFBOARD_SETTLE_S
