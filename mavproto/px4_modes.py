"""PX4 flight modes and their custom_mode encoding (px4_custom_mode.h): main << 16 | sub << 24.

Two readings of the numbers, as in PX4:
- what a vehicle *reports* (HEARTBEAT.custom_mode): `mode_from_heartbeat`, exact, so an
  AUTO main mode without a sub mode is no mode a client knows (None);
- what a client *asks for* (DO_SET_MODE params 2-3, SET_MODE.custom_mode):
  `mode_from_request`, with commander's rules: AUTO without a sub mode means AUTO.MISSION,
  and the sub mode only matters for AUTO.
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import Enum
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mav


class Px4Mode(Enum):
    """(main mode, sub mode) as PX4 numbers them."""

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

    @property
    def is_auto(self) -> bool:
        return self.main == 4

    @property
    def needs_manual_input(self) -> bool:
        """Modes PX4 flies from stick input; the SITL has no RC, so it refuses them."""
        return self in (Px4Mode.MANUAL, Px4Mode.ACRO, Px4Mode.STABILIZED)

    @property
    def base_mode_flags(self) -> int:
        """The MAV_MODE_FLAG bits PX4 sets in HEARTBEAT.base_mode (armed bit apart)."""
        flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self in (
            Px4Mode.MANUAL,
            Px4Mode.ACRO,
            Px4Mode.STABILIZED,
            Px4Mode.ALTCTL,
            Px4Mode.POSCTL,
        ):
            flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self is not Px4Mode.MANUAL and self is not Px4Mode.ACRO:
            flags |= mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.is_auto or self in (Px4Mode.POSCTL, Px4Mode.OFFBOARD):
            flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.is_auto:
            flags |= mav.MAV_MODE_FLAG_AUTO_ENABLED
        return flags


_BY_NUMBERS: Mapping[tuple[int, int], Px4Mode] = MappingProxyType({m.value: m for m in Px4Mode})

DO_SET_MODE_BASE = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED
"""DO_SET_MODE param1: the base mode with "custom mode" enabled, as MAVSDK sends it."""


def split_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main mode, sub mode) of a custom_mode value."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_from_heartbeat(custom_mode: int) -> Px4Mode | None:
    """The mode a vehicle reports in HEARTBEAT.custom_mode, or None if PX4 has no such mode."""
    main, sub = split_custom_mode(custom_mode)
    if main != 4:
        sub = 0
    return _BY_NUMBERS.get((main, sub))


def mode_from_request(main: int, sub: int) -> Px4Mode | None:
    """The mode DO_SET_MODE (p2 = main, p3 = sub) asks for, or None if PX4 knows no such mode.

    AUTO with sub mode 0 means AUTO.MISSION, as in PX4's commander.
    """
    if main == 4 and sub == 0:
        return Px4Mode.AUTO_MISSION
    if main != 4:
        sub = 0
    return _BY_NUMBERS.get((main, sub))


def mode_from_set_mode(custom_mode: int) -> Px4Mode | None:
    """The mode a SET_MODE message's custom_mode asks for (commander's rules, as DO_SET_MODE)."""
    return mode_from_request(*split_custom_mode(custom_mode))
