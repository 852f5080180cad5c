"""Telemetry: message builders from the autopilot state and a per-link stream scheduler."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np
from pymavlink.dialects.v20 import common as mav

from mavproto.px4_modes import Px4Mode
from sitl.mavlink.autopilot import Autopilot

M = mav
G = 9.80665
CELLS = 4
CELL_FULL_V, CELL_EMPTY_V = 4.2, 3.5
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
)
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # "PX4 1.15.0", official

# Default rates (Hz): the API link streams like PX4's "onboard" profile, the GCS link like "normal".
API_RATES = MappingProxyType(
    {
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
        M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
        M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
    }
)
GCS_RATES = MappingProxyType(
    {
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 2.0,
        M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
        M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.0,
    }
)


class VehicleStatus:
    """Counters that clients see in SYS_STATUS (refused input is visible here)."""

    def __init__(self) -> None:
        self.rejected_signing = 0
        self.rejected_setpoints = 0
        self.clamped_setpoints = 0
        self.bad_frames = 0
        self.foreign = 0
        self.handler_errors = 0


class Telemetry:
    """Builds every message the vehicle sends; one per vehicle, shared by its links."""

    def __init__(
        self, ap: Autopilot, status: VehicleStatus, rng: np.random.Generator, uid: int
    ) -> None:
        self.ap = ap
        self.status = status
        self.rng = rng
        self.uid = uid
        self.builders: dict[int, Callable[[], mav.MAVLink_message]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target_local_ned,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self.gps_global_origin,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
        }

    @property
    def boot_ms(self) -> int:
        return int(self.ap.time_s * 1000) & 0xFFFFFFFF

    def heartbeat(self) -> mav.MAVLink_message:
        ap = self.ap
        base = ap.mode.base_mode_flags | (M.MAV_MODE_FLAG_SAFETY_ARMED if ap.armed else 0)
        if ap.failsafe_until_s is not None:
            state = M.MAV_STATE_CRITICAL
        else:
            state = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, ap.mode.custom_mode, state, 3
        )

    def _battery(self) -> tuple[float, float]:
        ap = self.ap
        volts = CELLS * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * ap.battery_fraction)
        amps = ap.power_w / volts if ap.armed else 0.2
        return volts, amps

    def sys_status(self) -> mav.MAVLink_message:
        ap = self.ap
        health = SENSORS
        if not ap.gps_ok():
            health &= ~M.MAV_SYS_STATUS_SENSOR_GPS
        if ap.prearm_failure() is None:
            health |= PREARM
        volts, amps = self._battery()
        st = self.status
        errors = st.rejected_signing + st.rejected_setpoints + st.bad_frames
        return mav.MAVLink_sys_status_message(
            SENSORS | PREARM,
            SENSORS | PREARM,
            health,
            250,
            int(volts * 1000),
            int(amps * 100),
            round(ap.battery_fraction * 100),
            0,
            min(errors, 65535),
            min(st.rejected_signing, 65535),
            min(st.rejected_setpoints, 65535),
            min(st.clamped_setpoints, 65535),
            min(st.bad_frames, 65535),
        )

    def battery_status(self) -> mav.MAVLink_message:
        ap = self.ap
        volts, amps = self._battery()
        cells = [int(volts * 1000)] + [65535] * 9
        used_wh = ap.battery_capacity_wh - ap.battery_wh
        return mav.MAVLink_battery_status_message(
            0,
            M.MAV_BATTERY_FUNCTION_ALL,
            M.MAV_BATTERY_TYPE_LIPO,
            32767,
            cells,
            int(amps * 100),
            int(used_wh / volts * 1000),
            int(used_wh * 36),
            round(ap.battery_fraction * 100),
            int(ap.battery_wh / max(ap.power_w, 1.0) * 3600) if ap.armed else 0,
            M.MAV_BATTERY_CHARGE_STATE_OK
            if ap.battery_fraction > 0.15
            else M.MAV_BATTERY_CHARGE_STATE_LOW,
        )

    def extended_sys_state(self) -> mav.MAVLink_message:
        return mav.MAVLink_extended_sys_state_message(
            M.MAV_VTOL_STATE_UNDEFINED, self.ap.landed_state
        )

    def _hdg_cdeg(self) -> int:
        return round(math.degrees(self.ap.yaw_rad) % 360.0 * 100) % 36000

    def global_position_int(self) -> mav.MAVLink_message:
        ap = self.ap
        lat, lon, alt = ap.global_position()
        v = ap.velocity_ned_m_s
        return mav.MAVLink_global_position_int_message(
            self.boot_ms,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            round((ap.home_ned_m[2] - ap.position_ned_m[2]) * 1000),
            round(v[0] * 100),
            round(v[1] * 100),
            round(v[2] * 100),
            self._hdg_cdeg(),
        )

    def local_position_ned(self) -> mav.MAVLink_message:
        ap = self.ap
        x, y, z = ap.local(ap.position_ned_m)
        v = ap.velocity_ned_m_s
        return mav.MAVLink_local_position_ned_message(self.boot_ms, x, y, z, v[0], v[1], v[2])

    def attitude(self) -> mav.MAVLink_message:
        ap = self.ap
        a = ap.acceleration_ned_m_s2
        c, s = math.cos(ap.yaw_rad), math.sin(ap.yaw_rad)
        fwd, right = c * a[0] + s * a[1], -s * a[0] + c * a[1]
        pitch = -math.atan2(fwd, G) if ap.in_air else 0.0
        roll = math.atan2(right, G) if ap.in_air else 0.0
        return mav.MAVLink_attitude_message(
            self.boot_ms, roll, pitch, ap.yaw_rad, 0.0, 0.0, ap.yaw_rate_rad_s
        )

    def gps_raw_int(self) -> mav.MAVLink_message:
        ap = self.ap
        lat, lon, alt = ap.global_position()
        sigma = ap.p("SIM_GPS_NOISE")
        if not ap.gps_ok():
            return mav.MAVLink_gps_raw_int_message(
                int(ap.time_s * 1e6), M.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 65535, 65535, 65535, 65535, 0
            )
        if sigma > 0:
            dn, de, dd = self.rng.normal(0.0, sigma, 3)
            lat += math.degrees(dn / 6_378_137.0)
            lon += math.degrees(de / (6_378_137.0 * math.cos(math.radians(lat))))
            alt -= 1.5 * dd
        vn, ve = ap.velocity_ned_m_s[0], ap.velocity_ned_m_s[1]
        sigma_v = ap.p("SIM_GPS_VNOISE")
        if sigma_v > 0:  # the receiver's Doppler velocity: noisy like its position
            dvn, dve = self.rng.normal(0.0, sigma_v, 2)
            vn, ve = vn + dvn, ve + dve
        speed = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) % 360 * 100) if speed > 0.2 else 65535
        eph = max(round(sigma * 100), 30)
        return mav.MAVLink_gps_raw_int_message(
            int(ap.time_s * 1e6),
            M.GPS_FIX_TYPE_3D_FIX,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            eph,
            int(eph * 1.5),
            round(speed * 100),
            cog,
            14,
        )

    def mission_current(self) -> mav.MAVLink_message:
        run = self.ap.mission
        mode = 1 if self.ap.mode is Px4Mode.AUTO_MISSION else 2
        return mav.MAVLink_mission_current_message(
            run.current if run.items else 0, len(run.items), run.state, mode
        )

    def position_target_local_ned(self) -> mav.MAVLink_message:
        ap = self.ap
        c = ap.control
        mask = 64 | 128 | 256
        x, y, z = ap.local((c.target_north_m, c.target_east_m, c.target_down_m))
        for track, ignore_position in ((c.track_north, 1), (c.track_east, 2), (c.track_down, 4)):
            if not track:
                mask |= ignore_position
        sp = ap.setpoint if ap.mode is Px4Mode.OFFBOARD else None
        yaw, yaw_rate = ap.yaw_rad, 0.0
        if sp is not None and sp.yaw_rad is None:
            mask |= 1024
            yaw_rate = ap.yaw_rate_rad_s
        else:
            mask |= 2048
        return mav.MAVLink_position_target_local_ned_message(
            self.boot_ms,
            M.MAV_FRAME_LOCAL_NED,
            mask,
            x,
            y,
            z,
            c.feedforward_north_m_s,
            c.feedforward_east_m_s,
            c.feedforward_down_m_s,
            0.0,
            0.0,
            0.0,
            yaw,
            yaw_rate,
        )

    def home_position(self) -> mav.MAVLink_message:
        ap = self.ap
        lat, lon, alt = ap.ned_to_geo(ap.home_ned_m)
        x, y, z = ap.local(ap.home_ned_m)
        return mav.MAVLink_home_position_message(
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            x,
            y,
            z,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            int(ap.time_s * 1e6),
        )

    def gps_global_origin(self) -> mav.MAVLink_message:
        ap = self.ap
        lat, lon, alt = ap.ned_to_geo(ap.origin_ned_m)
        return mav.MAVLink_gps_global_origin_message(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), int(ap.time_s * 1e6)
        )

    def autopilot_version(self) -> mav.MAVLink_message:
        return mav.MAVLink_autopilot_version_message(
            CAPABILITIES,
            FLIGHT_SW_VERSION,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0x26AC,
            0x0016,
            self.uid,
            [0] * 18,
        )

    def system_time(self) -> mav.MAVLink_message:
        return mav.MAVLink_system_time_message(0, self.boot_ms)


class StreamScheduler:
    """Which message is due when, on one link; SET_MESSAGE_INTERVAL changes it."""

    def __init__(
        self, default_rates_hz: Mapping[int, float], now: float, phase: float = 0.0
    ) -> None:
        """phase in [0, 1): where in each period this link's messages go out (a fleet spreads
        its vehicles over the period so that their 1 Hz messages do not all leave at once)."""
        self.default_periods_s = {k: 1.0 / hz for k, hz in default_rates_hz.items()}
        self.periods_s: dict[int, float] = dict(self.default_periods_s)
        self.next_due_s: dict[int, float] = {
            k: now + phase * iv for k, iv in self.periods_s.items()
        }
        self.next_due_s[M.MAVLINK_MSG_ID_HEARTBEAT] = now  # announce ourselves at once
        self.earliest_s = min(self.next_due_s.values())

    def set_interval(self, msgid: int, interval_us: float, now: float) -> None:
        """interval_us: > 0 period, 0 default, -1 off (MAV_CMD_SET_MESSAGE_INTERVAL)."""
        if interval_us == 0:
            if msgid in self.default_periods_s:
                self.periods_s[msgid] = self.default_periods_s[msgid]
            else:
                self.periods_s.pop(msgid, None)
        elif interval_us < 0:
            self.periods_s.pop(msgid, None)
        else:
            self.periods_s[msgid] = interval_us / 1e6
        if msgid in self.periods_s:
            self.next_due_s[msgid] = now
        else:
            self.next_due_s.pop(msgid, None)
        self.earliest_s = min(self.next_due_s.values(), default=math.inf)

    def interval_us(self, msgid: int) -> int:
        iv = self.periods_s.get(msgid)
        return -1 if iv is None else round(iv * 1e6)

    def due(self, now: float) -> list[int]:
        if now < self.earliest_s:
            return []
        out = []
        nd = self.next_due_s
        for k, t in nd.items():
            if t <= now:
                out.append(k)
                iv = self.periods_s[k]
                nxt = t + iv  # keep the cadence, but never try to catch up a backlog
                nd[k] = nxt if nxt > now else now + iv
        self.earliest_s = min(nd.values(), default=math.inf)
        return out
