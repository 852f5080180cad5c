"""An agent's action -> a checked SET_POSITION_TARGET_LOCAL_NED.

Masks are built from the POSITION_TARGET_TYPEMASK bit meanings (a set bit
means "ignore this field"): velocity + yaw is 2503 and position + yaw 2552, as
MAVSDK sends them to PX4; without yaw the YAW_IGNORE bit is added (3527, 3576).

Every field the mask uses must be finite; velocities are clamped to the
vehicle's limits (its MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN, read by
`read_velocity_limits`), horizontal speed keeping its direction; positions are
clamped into optional bounds; and the frame is checked, all before anything
is sent. Refusals raise SetpointError.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.connection import Connection, Message
from autopilot_bridge.errors import SetpointError
from autopilot_bridge.params import read_param

IGNORE_X = mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
IGNORE_Y = mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
IGNORE_Z = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
IGNORE_VX = mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
IGNORE_VY = mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
IGNORE_VZ = mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
IGNORE_AX = mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
IGNORE_AY = mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
IGNORE_AZ = mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
FORCE_SET = mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET
IGNORE_YAW = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
IGNORE_YAW_RATE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE

IGNORE_POSITION = IGNORE_X | IGNORE_Y | IGNORE_Z
IGNORE_VELOCITY = IGNORE_VX | IGNORE_VY | IGNORE_VZ
IGNORE_ACCELERATION = IGNORE_AX | IGNORE_AY | IGNORE_AZ

VELOCITY_YAW_MASK = IGNORE_POSITION | IGNORE_ACCELERATION | IGNORE_YAW_RATE  # 2503
VELOCITY_MASK = VELOCITY_YAW_MASK | IGNORE_YAW  # 3527
POSITION_YAW_MASK = IGNORE_VELOCITY | IGNORE_ACCELERATION | IGNORE_YAW_RATE  # 2552
POSITION_MASK = POSITION_YAW_MASK | IGNORE_YAW  # 3576

VELOCITY_FRAMES = frozenset({mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED})
POSITION_FRAMES = frozenset({mavlink.MAV_FRAME_LOCAL_NED})
KNOWN_MASKS: Mapping[int, frozenset[int]] = MappingProxyType(
    {
        VELOCITY_YAW_MASK: VELOCITY_FRAMES,
        VELOCITY_MASK: VELOCITY_FRAMES,
        POSITION_YAW_MASK: POSITION_FRAMES,
        POSITION_MASK: POSITION_FRAMES,
    }
)
LIMIT_PARAMS = ("MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN")
_EPS = 1e-9


def frame_name(frame: int) -> str:
    entry = mavlink.enums["MAV_FRAME"].get(frame)
    return f"{entry.name if entry is not None else 'unknown frame'} ({frame})"


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SetpointError(f"{name} is {value!r}, not a number") from None
    if not math.isfinite(v):
        raise SetpointError(f"{name} is {v}: refusing to send a non-finite setpoint")
    return v


def wrap_pi(angle_rad: float) -> float:
    """The angle in [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class VelocityLimits:
    """The vehicle's velocity limits: horizontal speed, climb rate, descent rate."""

    xy_max_m_s: float
    up_max_m_s: float
    down_max_m_s: float

    def __post_init__(self) -> None:
        for name in ("xy_max_m_s", "up_max_m_s", "down_max_m_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise SetpointError(f"velocity limit {name} must be finite and > 0, got {v!r}")


@dataclass(frozen=True)
class PositionBounds:
    """Where waypoints may go, (low, high) in the local NED frame; altitudes are -down."""

    north_m: tuple[float, float] = (-math.inf, math.inf)
    east_m: tuple[float, float] = (-math.inf, math.inf)
    altitude_m: tuple[float, float] = (0.0, math.inf)

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m", "altitude_m"):
            lo, hi = getattr(self, name)
            if math.isnan(lo) or math.isnan(hi) or lo > hi:
                raise SetpointError(f"position bounds {name} must be (low, high), got {(lo, hi)}")


@dataclass(frozen=True)
class LocalSetpoint:
    """A SET_POSITION_TARGET_LOCAL_NED ready to send (already checked and clamped)."""

    frame: int
    type_mask: int
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    clamped: bool = False

    @property
    def is_velocity(self) -> bool:
        return not self.type_mask & IGNORE_VX

    def message(self, target_system: int, target_component: int, time_boot_ms: int = 0) -> Message:
        x, y, z = self.position_ned_m
        vx, vy, vz = self.velocity_ned_m_s
        return mavlink.MAVLink_set_position_target_local_ned_message(
            time_boot_ms & 0xFFFFFFFF,
            target_system,
            target_component,
            self.frame,
            self.type_mask,
            x,
            y,
            z,
            vx,
            vy,
            vz,
            0.0,
            0.0,
            0.0,
            self.yaw_rad,
            0.0,
        )


def clamp_velocity(
    north_m_s: float, east_m_s: float, down_m_s: float, limits: VelocityLimits
) -> tuple[tuple[float, float, float], bool]:
    """Horizontal speed scaled down to xy_max_m_s (direction kept), down clamped to
    [-up_max_m_s, down_max_m_s]; and whether anything was clamped."""
    h = math.hypot(north_m_s, east_m_s)
    clamped = False
    if h > limits.xy_max_m_s:
        s = limits.xy_max_m_s / h
        north_m_s, east_m_s = north_m_s * s, east_m_s * s
        clamped = True
    if down_m_s < -limits.up_max_m_s:
        down_m_s, clamped = -limits.up_max_m_s, True
    elif down_m_s > limits.down_max_m_s:
        down_m_s, clamped = limits.down_max_m_s, True
    return (north_m_s, east_m_s, down_m_s), clamped


def velocity_setpoint(
    north_m_s: float,
    east_m_s: float,
    down_m_s: float,
    yaw_rad: float | None = None,
    *,
    limits: VelocityLimits,
    frame: int = mavlink.MAV_FRAME_LOCAL_NED,
) -> LocalSetpoint:
    """A NED velocity (yaw None: leave the heading) as a checked, clamped setpoint."""
    if frame not in VELOCITY_FRAMES:
        raise SetpointError(
            f"velocity setpoints in {frame_name(frame)} are not supported: use "
            f"{' or '.join(frame_name(f) for f in sorted(VELOCITY_FRAMES))}"
        )
    v = (
        _finite("velocity north", north_m_s),
        _finite("velocity east", east_m_s),
        _finite("velocity down", down_m_s),
    )
    vel, clamped = clamp_velocity(*v, limits)
    if yaw_rad is None:
        return LocalSetpoint(frame, VELOCITY_MASK, velocity_ned_m_s=vel, clamped=clamped)
    yaw = wrap_pi(_finite("yaw", yaw_rad))
    return LocalSetpoint(
        frame, VELOCITY_YAW_MASK, velocity_ned_m_s=vel, yaw_rad=yaw, clamped=clamped
    )


def velocity_toward(
    direction: tuple[float, float, float],
    cruise_speed_m_s: float,
    *,
    limits: VelocityLimits,
    yaw_rad: float | None = None,
) -> LocalSetpoint:
    """Fly along `direction` (NED, any length; zero: stop) at the cruise speed."""
    d = tuple(_finite(f"direction {a}", c) for a, c in zip("NED", direction, strict=True))
    speed = _finite("cruise speed", cruise_speed_m_s)
    if speed < 0:
        raise SetpointError(f"cruise speed must be >= 0, got {speed}")
    norm = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    if norm < _EPS or speed == 0.0:
        return velocity_setpoint(0.0, 0.0, 0.0, yaw_rad, limits=limits)
    s = speed / norm
    return velocity_setpoint(d[0] * s, d[1] * s, d[2] * s, yaw_rad, limits=limits)


def position_setpoint(
    north_m: float,
    east_m: float,
    down_m: float,
    yaw_rad: float | None = None,
    *,
    bounds: PositionBounds | None = None,
    frame: int = mavlink.MAV_FRAME_LOCAL_NED,
) -> LocalSetpoint:
    """A local NED waypoint as a checked setpoint, clamped into `bounds` if given."""
    if frame not in POSITION_FRAMES:
        raise SetpointError(
            f"position setpoints in {frame_name(frame)} are not supported: use "
            f"{' or '.join(frame_name(f) for f in sorted(POSITION_FRAMES))}"
        )
    p = [
        _finite("position north", north_m),
        _finite("position east", east_m),
        _finite("position down", down_m),
    ]
    clamped = False
    if bounds is not None:
        down_m_range = (-bounds.altitude_m[1], -bounds.altitude_m[0])
        lo_hi = (bounds.north_m, bounds.east_m, down_m_range)
        for i, (lo, hi) in enumerate(lo_hi):
            c = min(max(p[i], lo), hi)
            clamped |= c != p[i]
            p[i] = c
    pos = (p[0], p[1], p[2])
    if yaw_rad is None:
        return LocalSetpoint(frame, POSITION_MASK, position_ned_m=pos, clamped=clamped)
    yaw = wrap_pi(_finite("yaw", yaw_rad))
    return LocalSetpoint(frame, POSITION_YAW_MASK, position_ned_m=pos, yaw_rad=yaw, clamped=clamped)


def validate_setpoint(sp: LocalSetpoint, limits: VelocityLimits | None = None) -> LocalSetpoint:
    """Check a setpoint again right before it is sent (mask, frame, finiteness, limits)."""
    frames = KNOWN_MASKS.get(sp.type_mask)
    if frames is None:
        raise SetpointError(f"type_mask {sp.type_mask} is not one the bridge sends")
    if sp.frame not in frames:
        raise SetpointError(f"type_mask {sp.type_mask} cannot be sent in {frame_name(sp.frame)}")
    used: list[tuple[str, float]] = []
    if sp.is_velocity:
        used += list(zip(("vx", "vy", "vz"), sp.velocity_ned_m_s, strict=True))
    else:
        used += list(zip(("x", "y", "z"), sp.position_ned_m, strict=True))
    if not sp.type_mask & IGNORE_YAW:
        used.append(("yaw", sp.yaw_rad))
    for name, v in used:
        _finite(name, v)
    if sp.is_velocity and limits is not None:
        vx, vy, vz = sp.velocity_ned_m_s
        if (
            math.hypot(vx, vy) > limits.xy_max_m_s * (1 + 1e-9) + _EPS
            or vz < -limits.up_max_m_s - _EPS
            or vz > limits.down_max_m_s + _EPS
        ):
            raise SetpointError(
                f"velocity {sp.velocity_ned_m_s} exceeds the vehicle's limits {limits}"
            )
    return sp


def read_velocity_limits(conn: Connection) -> VelocityLimits:
    """The vehicle's MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP and MPC_Z_VEL_MAX_DN (PARAM_REQUEST_READ)."""
    values = [read_param(conn, name) for name in LIMIT_PARAMS]
    try:
        return VelocityLimits(*values)
    except SetpointError as exc:
        raise SetpointError(f"the vehicle's parameters {LIMIT_PARAMS} = {values}: {exc}") from exc
