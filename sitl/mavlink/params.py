"""The parameters the simulated vehicle really uses, with PX4 names, types and bytewise encoding."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from scenarios.schema import Scenario

INT32 = mav.MAV_PARAM_TYPE_INT32
REAL32 = mav.MAV_PARAM_TYPE_REAL32
_INT_TYPES = frozenset(
    {
        mav.MAV_PARAM_TYPE_UINT8,
        mav.MAV_PARAM_TYPE_INT8,
        mav.MAV_PARAM_TYPE_UINT16,
        mav.MAV_PARAM_TYPE_INT16,
        mav.MAV_PARAM_TYPE_UINT32,
        mav.MAV_PARAM_TYPE_INT32,
    }
)


@dataclass(frozen=True)
class ParamSpec:
    name: str
    type: int
    default: float
    description: str
    min: float = -math.inf
    max: float = math.inf


def param_specs(scenario: Scenario, sysid: int, gps_noise_m: float) -> list[ParamSpec]:
    """Every parameter the vehicle honours (defaults from PX4, limits from the scenario)."""
    lim = scenario.fleet.limits
    return [
        ParamSpec("COM_OF_LOSS_T", REAL32, 1.0, "offboard setpoint stream loss timeout (s)", 0, 60),
        ParamSpec(
            "COM_OBL_RC_ACT",
            INT32,
            3,
            "offboard loss action: 3 return, 4 land, 5 hold (0-2 act as hold)",
            0,
            7,
        ),
        ParamSpec("COM_FAIL_ACT_T", REAL32, 5.0, "hold before a failsafe action (s)", 0, 25),
        ParamSpec("COM_DISARM_LAND", REAL32, 2.0, "disarm after landing (s), < 0 off", -1, 20),
        ParamSpec(
            "COM_DISARM_PRFLT", REAL32, 10.0, "disarm if armed but not flown (s), < 0 off", -1, 1000
        ),
        ParamSpec("MIS_TAKEOFF_ALT", REAL32, 2.5, "takeoff altitude above ground (m)", 0, 500),
        ParamSpec("MPC_TKO_SPEED", REAL32, 1.5, "takeoff climb rate (m/s)", 0.1, 10),
        ParamSpec(
            "MPC_XY_CRUISE",
            REAL32,
            min(5.0, lim.v_max_m_s),
            "default horizontal speed in missions and RTL (m/s)",
            0.1,
            100,
        ),
        ParamSpec(
            "MPC_XY_VEL_MAX", REAL32, lim.v_max_m_s, "horizontal speed limit (m/s)", 0.1, 100
        ),
        ParamSpec("MPC_Z_VEL_MAX_UP", REAL32, lim.v_up_max_m_s, "climb rate limit (m/s)", 0.1, 20),
        ParamSpec(
            "MPC_Z_VEL_MAX_DN", REAL32, lim.v_down_max_m_s, "descent rate limit (m/s)", 0.1, 20
        ),
        ParamSpec(
            "MPC_LAND_SPEED",
            REAL32,
            min(0.7, lim.v_down_max_m_s),
            "final landing descent rate (m/s)",
            0.1,
            10,
        ),
        ParamSpec(
            "MPC_LAND_ALT2", REAL32, 5.0, "below this height descend at MPC_LAND_SPEED (m)", 0, 100
        ),
        ParamSpec("MPC_YAWRAUTO_MAX", REAL32, 45.0, "yaw rate limit (deg/s)", 1, 360),
        ParamSpec("NAV_ACC_RAD", REAL32, 2.0, "default waypoint acceptance radius (m)", 0.05, 200),
        ParamSpec("RTL_RETURN_ALT", REAL32, 60.0, "return altitude above home (m)", 0, 500),
        ParamSpec(
            "RTL_LAND_DELAY", REAL32, 0.0, "hover over home before landing (s), < 0: stay", -1, 300
        ),
        ParamSpec("BAT_CRIT_THR", REAL32, 0.07, "arming refused below this charge (0-1)", 0, 1),
        ParamSpec("SIM_GPS_BLOCK", INT32, 0, "1: GPS has no fix (pre-arm checks fail)", 0, 1),
        ParamSpec(
            "SIM_GPS_NOISE", REAL32, gps_noise_m, "GPS_RAW_INT position noise sigma (m)", 0, 100
        ),
        ParamSpec(
            "SIM_GPS_VNOISE",
            REAL32,
            gps_noise_m / 3.0,
            "GPS_RAW_INT ground-velocity noise sigma per axis (m/s; default SIM_GPS_NOISE / 3)",
            0,
            20,
        ),
        ParamSpec("MAV_SYS_ID", INT32, sysid, "system id (read-only here)", sysid, sysid),
        ParamSpec("MAV_TYPE", INT32, mav.MAV_TYPE_QUADROTOR, "vehicle type (read-only)", 2, 2),
        ParamSpec("SYS_AUTOSTART", INT32, 10015, "airframe (read-only)", 10015, 10015),
    ]


def encode_bytewise(value: float, ptype: int) -> float:
    """PX4 carries integers bit for bit in PARAM_VALUE.param_value (PARAM_ENCODE_BYTEWISE)."""
    if ptype in _INT_TYPES:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_bytewise(raw: float, ptype: int) -> float:
    if ptype in _INT_TYPES:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


class ParamStore:
    """Name -> value with PX4 types; order fixes param_index."""

    def __init__(self, specs: list[ParamSpec]) -> None:
        self._specs = list(specs)
        self._index = {s.name: i for i, s in enumerate(self._specs)}
        self._values = [float(s.default) for s in self._specs]
        self._by_name = {s.name: float(s.default) for s in self._specs}

    def __len__(self) -> int:
        return len(self._specs)

    def __getitem__(self, name: str) -> float:
        return self._by_name[name]

    def names(self) -> list[str]:
        return [s.name for s in self._specs]

    def index_of(self, name: str) -> int | None:
        return self._index.get(name)

    def spec(self, index: int) -> ParamSpec:
        return self._specs[index]

    def value(self, index: int) -> float:
        return self._values[index]

    def set(self, name: str, raw: float, ptype: int) -> tuple[bool, str]:
        """Apply a PARAM_SET. Returns (changed, reason if refused)."""
        i = self._index.get(name)
        if i is None:
            return False, f"unknown parameter {name}"
        spec = self._specs[i]
        if spec.min == spec.max:
            return False, f"{name} is read-only"
        if ptype in _INT_TYPES:
            value = decode_bytewise(raw, ptype)
        elif ptype == REAL32:
            value = float(raw)
        else:
            return False, f"{name}: unsupported parameter type {ptype}"
        if not math.isfinite(value):
            return False, f"{name}: value must be finite"
        if spec.type == INT32:
            if abs(value - round(value)) > 1e-6:
                return False, f"{name} is an integer parameter"
            value = float(round(value))
        if not spec.min <= value <= spec.max:
            return False, f"{name}: {value:g} outside [{spec.min:g}, {spec.max:g}]"
        self._values[i] = value
        self._by_name[name] = value
        return True, ""
