"""PX4 flight modes as HEARTBEAT and DO_SET_MODE carry them: custom_mode = main << 16 | sub << 24.

Numbers from PX4's px4_custom_mode.h.
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import Enum
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavlink


class Px4Mode(Enum):
    """(main mode, sub mode)."""

    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_READY = (4, 1)
    AUTO_TAKEOFF = (4, 2)
    AUTO_LOITER = (4, 3)  # MAVSDK "Hold"
    AUTO_MISSION = (4, 4)
    AUTO_RTL = (4, 5)
    AUTO_LAND = (4, 6)
    ACRO = (5, 0)
    OFFBOARD = (6, 0)
    STABILIZED = (7, 0)

    @property
    def main(self) -> int:
        return self.value[0]

    @property
    def sub(self) -> int:
        return self.value[1]

    @property
    def custom_mode(self) -> int:
        return (self.main << 16) | (self.sub << 24)


_BY_NUMBERS: Mapping[tuple[int, int], Px4Mode] = MappingProxyType({m.value: m for m in Px4Mode})
# DO_SET_MODE param1: the base mode with "custom mode" enabled, as MAVSDK sends it.
DO_SET_MODE_BASE = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def mode_from_custom_mode(custom_mode: int) -> Px4Mode | None:
    """The PX4 mode in a HEARTBEAT's custom_mode (None if unknown)."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main != 4:
        sub = 0
    return _BY_NUMBERS.get((main, sub))
