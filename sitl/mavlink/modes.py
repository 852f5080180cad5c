"""PX4 flight modes and their custom_mode encoding (px4_custom_mode.h): main << 16 | sub << 24."""

from __future__ import annotations

from enum import Enum
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mav


class FlightMode(Enum):
    """(main mode, sub mode) as PX4 numbers them."""

    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_READY = (4, 1)
    AUTO_TAKEOFF = (4, 2)
    AUTO_LOITER = (4, 3)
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

    @property
    def is_auto(self) -> bool:
        return self.main == 4

    @property
    def needs_manual_input(self) -> bool:
        """Modes PX4 flies from stick input; the SITL has no RC, so it refuses them."""
        return self in (FlightMode.MANUAL, FlightMode.ACRO, FlightMode.STABILIZED)

    @property
    def base_mode_flags(self) -> int:
        """The MAV_MODE_FLAG bits PX4 sets in HEARTBEAT.base_mode (armed bit apart)."""
        flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self in (
            FlightMode.MANUAL,
            FlightMode.ACRO,
            FlightMode.STABILIZED,
            FlightMode.ALTCTL,
            FlightMode.POSCTL,
        ):
            flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self is not FlightMode.MANUAL and self is not FlightMode.ACRO:
            flags |= mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.is_auto or self in (FlightMode.POSCTL, FlightMode.OFFBOARD):
            flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.is_auto:
            flags |= mav.MAV_MODE_FLAG_AUTO_ENABLED
        return flags


_BY_NUMBERS = MappingProxyType({m.value: m for m in FlightMode})


def mode_from_numbers(main: int, sub: int) -> FlightMode | None:
    """The mode DO_SET_MODE (p2 = main, p3 = sub) asks for, or None if PX4 knows no such mode.

    AUTO with sub-mode 0 means AUTO.MISSION, as in PX4's commander.
    """
    if main == 4 and sub == 0:
        return FlightMode.AUTO_MISSION
    if main != 4:
        sub = 0
    return _BY_NUMBERS.get((main, sub))


def mode_from_custom_mode(custom_mode: int) -> FlightMode | None:
    return mode_from_numbers((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
