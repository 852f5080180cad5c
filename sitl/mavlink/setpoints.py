"""SET_POSITION_TARGET_* -> a per-axis setpoint in the area's NED frame, type_mask bit by bit.

Bits (POSITION_TARGET_TYPEMASK): 1/2/4 ignore x/y/z, 8/16/32 ignore vx/vy/vz,
64/128/256 ignore ax/ay/az, 512 acceleration is force, 1024 ignore yaw,
2048 ignore yaw rate. An axis may carry position, velocity or both (velocity
is then a feed-forward). Fields the mask uses must be finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mav

from scenarios.schema import Home
from sitl.model.geodesy import geodetic_to_ned

IGNORE_POS = (1, 2, 4)
IGNORE_VEL = (8, 16, 32)
IGNORE_ACC = (64, 128, 256)
FORCE = 512
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048

LOCAL_FRAMES = MappingProxyType(
    {
        mav.MAV_FRAME_LOCAL_NED: "LOCAL_NED",
        mav.MAV_FRAME_LOCAL_OFFSET_NED: "LOCAL_OFFSET_NED",
        mav.MAV_FRAME_BODY_NED: "BODY_NED",
        mav.MAV_FRAME_BODY_OFFSET_NED: "BODY_OFFSET_NED",
        mav.MAV_FRAME_BODY_FRD: "BODY_FRD",
    }
)
GLOBAL_FRAMES = MappingProxyType(
    {
        mav.MAV_FRAME_GLOBAL: "GLOBAL",
        mav.MAV_FRAME_GLOBAL_INT: "GLOBAL_INT",
        mav.MAV_FRAME_GLOBAL_RELATIVE_ALT: "GLOBAL_RELATIVE_ALT",
        mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "GLOBAL_RELATIVE_ALT_INT",
        mav.MAV_FRAME_GLOBAL_TERRAIN_ALT: "GLOBAL_TERRAIN_ALT",
        mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: "GLOBAL_TERRAIN_ALT_INT",
    }
)
_RELATIVE_ALT = frozenset(
    {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)
_TERRAIN_ALT = frozenset({mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})

Axis3 = tuple[float | None, float | None, float | None]
MAX_ABS_POSITION = 1e7  # m (local frames) or degrees/metres (global): anything beyond is garbage


@dataclass(frozen=True)
class Setpoint:
    """What to follow, per axis; None = not commanded on that axis. Area NED frame, rad."""

    position_ned_m: Axis3
    velocity_ned_m_s: Axis3
    yaw_rad: float | None
    yaw_rate_rad_s: float | None
    type_mask: int
    frame: int


class SetpointError(ValueError):
    """A setpoint the vehicle will not follow (reported, never silently dropped)."""


def _rotate_yaw(north: float, east: float, yaw: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return c * north - s * east, s * north + c * east


def _check_common(mask: int, fields: dict[str, float]) -> None:
    uses_pos = [not mask & b for b in IGNORE_POS]
    uses_vel = [not mask & b for b in IGNORE_VEL]
    uses_acc = [not mask & b for b in IGNORE_ACC]
    if not any(uses_pos) and not any(uses_vel):
        if any(uses_acc):
            raise SetpointError("acceleration/force-only setpoints are not supported")
        if mask & IGNORE_YAW and mask & IGNORE_YAW_RATE:
            raise SetpointError(f"type_mask {mask} ignores every field")
    names = []
    for axis, (p, v) in enumerate(zip(uses_pos, uses_vel, strict=True)):
        if p:
            names.append("xyz"[axis])
        if v:
            names.append("v" + "xyz"[axis])
    if not mask & IGNORE_YAW:
        names.append("yaw")
    elif not mask & IGNORE_YAW_RATE:
        names.append("yaw_rate")
    for n in names:
        if not math.isfinite(fields[n]):
            raise SetpointError(f"non-finite {n} ({fields[n]}) in a field type_mask {mask} uses")
        if n in ("x", "y", "z") and abs(fields[n]) > MAX_ABS_POSITION:
            raise SetpointError(f"{n} = {fields[n]:g} is out of range")


def _yaw_parts(mask: int, yaw: float, yaw_rate: float) -> tuple[float | None, float | None]:
    if not mask & IGNORE_YAW:
        return yaw, None
    if not mask & IGNORE_YAW_RATE:
        return None, yaw_rate
    return None, None


def parse_local(
    msg: mav.MAVLink_set_position_target_local_ned_message,
    origin: tuple[float, float, float],
    cur_pos: tuple[float, float, float],
    cur_yaw: float,
) -> Setpoint:
    """SET_POSITION_TARGET_LOCAL_NED -> Setpoint in the area frame (origin: the local frame's)."""
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    if frame not in LOCAL_FRAMES:
        raise SetpointError(f"unsupported frame {frame} for SET_POSITION_TARGET_LOCAL_NED")
    f = {
        "x": msg.x,
        "y": msg.y,
        "z": msg.z,
        "vx": msg.vx,
        "vy": msg.vy,
        "vz": msg.vz,
        "yaw": msg.yaw,
        "yaw_rate": msg.yaw_rate,
    }
    _check_common(mask, f)
    px, py, pz = msg.x, msg.y, msg.z
    vx, vy, vz = msg.vx, msg.vy, msg.vz
    body = frame in (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED, mav.MAV_FRAME_BODY_FRD)
    if body:
        if not (mask & IGNORE_VEL[0] and mask & IGNORE_VEL[1]):
            vx, vy = _rotate_yaw(
                vx if math.isfinite(vx) else 0.0, vy if math.isfinite(vy) else 0.0, cur_yaw
            )
    if frame in (mav.MAV_FRAME_BODY_OFFSET_NED, mav.MAV_FRAME_BODY_FRD):
        if not (mask & IGNORE_POS[0] and mask & IGNORE_POS[1]):
            px, py = _rotate_yaw(
                px if math.isfinite(px) else 0.0, py if math.isfinite(py) else 0.0, cur_yaw
            )
        base = cur_pos
    elif frame == mav.MAV_FRAME_LOCAL_OFFSET_NED:
        base = cur_pos
    else:
        base = origin
    pos = tuple(None if mask & IGNORE_POS[a] else base[a] + (px, py, pz)[a] for a in range(3))
    vel = tuple(None if mask & IGNORE_VEL[a] else float((vx, vy, vz)[a]) for a in range(3))
    yaw, yaw_rate = _yaw_parts(mask, msg.yaw, msg.yaw_rate)
    return Setpoint(pos, vel, yaw, yaw_rate, mask, frame)  # type: ignore[arg-type]


def parse_global(
    msg: mav.MAVLink_set_position_target_global_int_message,
    area_home: Home,
    home_alt_amsl_m: float,
) -> Setpoint:
    """SET_POSITION_TARGET_GLOBAL_INT -> Setpoint in the area frame (flat ground at home alt)."""
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    if frame not in GLOBAL_FRAMES:
        raise SetpointError(f"unsupported frame {frame} for SET_POSITION_TARGET_GLOBAL_INT")
    lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
    f = {
        "x": lat,
        "y": lon,
        "z": msg.alt,
        "vx": msg.vx,
        "vy": msg.vy,
        "vz": msg.vz,
        "yaw": msg.yaw,
        "yaw_rate": msg.yaw_rate,
    }
    _check_common(mask, f)
    if frame in _RELATIVE_ALT:
        alt_amsl = home_alt_amsl_m + msg.alt
    elif frame in _TERRAIN_ALT:
        alt_amsl = area_home.alt_m + msg.alt
    else:
        alt_amsl = msg.alt
    uses_h = not (mask & IGNORE_POS[0] and mask & IGNORE_POS[1])
    if uses_h and not (mask & IGNORE_POS[0] == 0 and mask & IGNORE_POS[1] == 0):
        raise SetpointError("latitude and longitude must be used together")
    n, e, d = geodetic_to_ned(lat, lon, alt_amsl if math.isfinite(alt_amsl) else 0.0, area_home)
    pos = (
        None if mask & IGNORE_POS[0] else n,
        None if mask & IGNORE_POS[1] else e,
        None if mask & IGNORE_POS[2] else d,
    )
    vel = tuple(
        None if mask & IGNORE_VEL[a] else float((msg.vx, msg.vy, msg.vz)[a]) for a in range(3)
    )
    yaw, yaw_rate = _yaw_parts(mask, msg.yaw, msg.yaw_rate)
    return Setpoint(pos, vel, yaw, yaw_rate, mask, frame)  # type: ignore[arg-type]
