"""Telemetry into a vehicle state, with the Kalman filter's position and velocity estimate.

`TelemetryTracker.on_message(msg, now)` takes, from the vehicle's system only:
HEARTBEAT (PX4 mode, armed), EXTENDED_SYS_STATE (landed state),
LOCAL_POSITION_NED, GLOBAL_POSITION_INT, GPS_RAW_INT, HOME_POSITION and
BATTERY_STATUS. GPS fixes are converted to the local NED frame about
HOME_POSITION (its lat/lon/alt and its local x, y, z) with a flat-earth
approximation, then fused into the filter with their reported accuracy
(eph/epv), and their ground speed and course as a horizontal velocity
(`fuse_gps_velocity`); LOCAL_POSITION_NED is fused too unless
`fuse_local_position` is off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.connection import Message
from autopilot_bridge.estimator import PositionVelocityFilter, Vec3
from mavproto.px4_modes import Px4Mode, mode_from_heartbeat

EARTH_RADIUS_M = 6_378_137.0
UNKNOWN_U16 = 65535
DEFAULT_GPS_SIGMA_M = 2.0
MIN_GPS_SIGMA_M = 0.05
IN_AIR_STATES = frozenset(
    {
        mavlink.MAV_LANDED_STATE_IN_AIR,
        mavlink.MAV_LANDED_STATE_TAKEOFF,
        mavlink.MAV_LANDED_STATE_LANDING,
    }
)


def geodetic_to_local(
    lat_deg: float, lon_deg: float, alt_m: float, origin: tuple[float, float, float]
) -> Vec3:
    """NED metres of (lat, lon, alt) relative to origin (lat, lon, alt), flat earth."""
    lat0, lon0, alt0 = origin
    north = math.radians(lat_deg - lat0) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return north, east, alt0 - alt_m


@dataclass(frozen=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    local: Vec3  # where home is in the local NED frame

    def to_local(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> Vec3:
        n, e, d = geodetic_to_local(
            lat_deg, lon_deg, alt_amsl_m, (self.lat_deg, self.lon_deg, self.alt_amsl_m)
        )
        return n + self.local[0], e + self.local[1], d + self.local[2]


@dataclass(frozen=True)
class GpsFix:
    time_s: float
    fix_type: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    eph_m: float | None
    epv_m: float | None
    satellites: int
    local: Vec3 | None  # converted about HOME_POSITION (None until home is known)


@dataclass
class VehicleState:
    """What the companion knows about its vehicle (None / defaults until reported)."""

    system_id: int | None = None
    mode: Px4Mode | None = None
    custom_mode: int = 0
    armed: bool = False
    system_status: int = mavlink.MAV_STATE_UNINIT
    landed_state: int = mavlink.MAV_LANDED_STATE_UNDEFINED
    local_position: Vec3 | None = None
    local_velocity: Vec3 | None = None
    local_time_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    relative_alt_m: float | None = None
    heading_deg: float | None = None
    gps: GpsFix | None = None
    home: Home | None = None
    battery_remaining_pct: int | None = None
    battery_voltage_v: float | None = None
    battery_current_a: float | None = None
    estimated_position: Vec3 | None = None
    estimated_velocity: Vec3 | None = None
    estimate_time_s: float | None = None
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def in_air(self) -> bool:
        return self.landed_state in IN_AIR_STATES

    @property
    def landed_state_name(self) -> str:
        entry = mavlink.enums["MAV_LANDED_STATE"].get(self.landed_state)
        return entry.name.removeprefix("MAV_LANDED_STATE_") if entry else str(self.landed_state)


class TelemetryTracker:
    """Keeps a VehicleState up to date from the vehicle's messages (a connection listener)."""

    def __init__(
        self,
        target_system: int | None = None,
        estimator: PositionVelocityFilter | None = None,
        fuse_local_position: bool = True,
        local_position_sigma_m: float = 0.5,
        local_velocity_sigma_m_s: float = 0.3,
        default_gps_sigma_m: float = DEFAULT_GPS_SIGMA_M,
        fuse_gps_velocity: bool = True,
        gps_velocity_sigma_m_s: float = 0.5,
    ) -> None:
        self.target_system = target_system
        self.estimator = estimator or PositionVelocityFilter()
        self.fuse_local_position = fuse_local_position
        self.local_position_sigma_m = local_position_sigma_m
        self.local_velocity_sigma_m_s = local_velocity_sigma_m_s
        self.default_gps_sigma_m = default_gps_sigma_m
        self.fuse_gps_velocity = fuse_gps_velocity
        self.gps_velocity_sigma_m_s = gps_velocity_sigma_m_s
        self.state = VehicleState(system_id=target_system)
        self._handlers = {
            "HEARTBEAT": self._heartbeat,
            "EXTENDED_SYS_STATE": self._extended_sys_state,
            "LOCAL_POSITION_NED": self._local_position,
            "GLOBAL_POSITION_INT": self._global_position,
            "GPS_RAW_INT": self._gps_raw,
            "HOME_POSITION": self._home,
            "BATTERY_STATUS": self._battery,
        }

    def __call__(self, msg: Message, now: float) -> None:
        self.on_message(msg, now)

    def on_message(self, msg: Message, now: float) -> None:
        fn = self._handlers.get(msg.get_type())
        if fn is None:
            return
        if self.target_system is not None and msg.get_srcSystem() != self.target_system:
            return
        if msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1 and msg.get_type() in (
            "HEARTBEAT",
            "BATTERY_STATUS",
        ):
            return  # other components of the vehicle (radio, camera) have their own heartbeat
        counts = self.state.counts
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
        fn(msg, now)

    def _store_estimate(self) -> None:
        est, s = self.estimator, self.state
        s.estimated_position, s.estimated_velocity = est.position, est.velocity
        s.estimate_time_s = est.time_s

    def _heartbeat(self, msg: Message, now: float) -> None:
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return
        s = self.state
        s.system_id = msg.get_srcSystem()
        s.custom_mode = int(msg.custom_mode)
        s.mode = (
            mode_from_heartbeat(s.custom_mode)
            if (msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
            else None
        )
        s.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        s.system_status = int(msg.system_status)

    def _extended_sys_state(self, msg: Message, now: float) -> None:
        self.state.landed_state = int(msg.landed_state)

    def _local_position(self, msg: Message, now: float) -> None:
        s = self.state
        s.local_position = (msg.x, msg.y, msg.z)
        s.local_velocity = (msg.vx, msg.vy, msg.vz)
        s.local_time_s = now
        if self.fuse_local_position:
            self.estimator.update_position(now, s.local_position, self.local_position_sigma_m)
            self.estimator.update_velocity(now, s.local_velocity, self.local_velocity_sigma_m_s)
            self._store_estimate()

    def _global_position(self, msg: Message, now: float) -> None:
        s = self.state
        s.lat_deg, s.lon_deg = msg.lat / 1e7, msg.lon / 1e7
        s.alt_amsl_m, s.relative_alt_m = msg.alt / 1000.0, msg.relative_alt / 1000.0
        s.heading_deg = None if msg.hdg == UNKNOWN_U16 else msg.hdg / 100.0

    def _gps_raw(self, msg: Message, now: float) -> None:
        s = self.state
        eph = None if msg.eph == UNKNOWN_U16 else msg.eph / 100.0
        epv = None if msg.epv == UNKNOWN_U16 else msg.epv / 100.0
        lat, lon, alt = msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0
        has_fix = msg.fix_type >= mavlink.GPS_FIX_TYPE_3D_FIX
        local = s.home.to_local(lat, lon, alt) if (s.home is not None and has_fix) else None
        s.gps = GpsFix(
            now, int(msg.fix_type), lat, lon, alt, eph, epv, int(msg.satellites_visible), local
        )
        if local is not None:
            h = max(eph if eph is not None else self.default_gps_sigma_m, MIN_GPS_SIGMA_M)
            v = max(epv if epv is not None else 1.5 * h, MIN_GPS_SIGMA_M)
            self.estimator.update_position(now, local, (h, h, v))
            if self.fuse_gps_velocity and msg.vel != UNKNOWN_U16 and msg.cog != UNKNOWN_U16:
                speed, course = msg.vel / 100.0, math.radians(msg.cog / 100.0)
                self.estimator.update_horizontal_velocity(
                    now,
                    (speed * math.cos(course), speed * math.sin(course)),
                    self.gps_velocity_sigma_m_s,
                )
            self._store_estimate()

    def _home(self, msg: Message, now: float) -> None:
        self.state.home = Home(
            msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0, (msg.x, msg.y, msg.z)
        )

    def _battery(self, msg: Message, now: float) -> None:
        s = self.state
        s.battery_remaining_pct = None if msg.battery_remaining < 0 else int(msg.battery_remaining)
        cells = [v for v in msg.voltages if v != UNKNOWN_U16]
        s.battery_voltage_v = sum(cells) / 1000.0 if cells else None
        s.battery_current_a = None if msg.current_battery < 0 else msg.current_battery / 100.0
