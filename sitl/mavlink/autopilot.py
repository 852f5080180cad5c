"""The simulated autopilot's flight logic: arming, PX4 modes, offboard, failsafe, missions, RTL.

Pure logic, no I/O. The fleet feeds it the vehicle state every physics tick
(`update`) and integrates the control target it returns with the shared
world-model kinematics (sitl.model.vehicle). Everything it decides runs on
simulated seconds, so every timeout scales with the speed-up. What the
vehicle has to tell its clients (STATUSTEXT, MISSION_ITEM_REACHED, a new
home) goes to `events`, which the endpoint drains.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mav

from mavproto.px4_modes import Px4Mode
from scenarios.schema import Home
from sitl.mavlink.mission import MissionItem
from sitl.mavlink.params import ParamStore
from sitl.mavlink.setpoints import Setpoint
from sitl.model.geodesy import geodetic_to_ned, ned_to_geodetic

M = mav
Vec3 = tuple[float, float, float]


class Control(NamedTuple):
    """One vehicle's control target for the next physics step, in the area's NED frame. The
    fleet turns it into a velocity command (sitl.fleet): per axis the P law towards the
    target where the axis tracks it, plus the feed-forward velocity, then the caps. A tuple,
    so that the fleet stacks a fleet's worth into an (n, 12) array (CONTROL_* columns)."""

    track_north: float
    """1.0: steer to target_north_m on this axis; 0.0: the feed-forward velocity only."""
    track_east: float
    track_down: float
    target_north_m: float
    target_east_m: float
    target_down_m: float
    feedforward_north_m_s: float
    feedforward_east_m_s: float
    feedforward_down_m_s: float
    max_horizontal_speed_m_s: float
    max_climb_speed_m_s: float
    max_descent_speed_m_s: float


IDLE = Control(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
# the columns of an (n, CONTROL_COLUMNS) array of Controls, in field order
CONTROL_COLUMNS = len(Control._fields)
CONTROL_TRACK = slice(0, 3)
CONTROL_TARGET = slice(3, 6)
CONTROL_FEEDFORWARD = slice(6, 9)
CONTROL_MAX_HORIZONTAL, CONTROL_MAX_CLIMB, CONTROL_MAX_DESCENT = 9, 10, 11

IN_AIR_HEIGHT_M = 0.3
ON_GROUND_HEIGHT_M = 0.05
STREAM_MIN_RATE_HZ = 2.0
STREAM_MIN_DURATION_S = 1.0
ALT_ACCEPT_M = 0.8


@dataclass
class Event:
    kind: str  # "text", "reached", "home", "mode"
    severity: int = M.MAV_SEVERITY_INFO
    text: str = ""
    seq: int = 0


@dataclass
class MissionRun:
    items: list[MissionItem] = field(default_factory=list)
    current: int = 0
    state: int = M.MISSION_STATE_NO_MISSION
    item_started_s: float | None = None  # when the vehicle got to the current item's position
    jumps_done: dict[int, int] = field(default_factory=dict)
    speed_m_s: float | None = None


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Autopilot:
    """One simulated PX4 multirotor's commander, navigator and position controller."""

    def __init__(
        self,
        sysid: int,
        area_home: Home,
        start_ne_m: tuple[float, float],
        params: ParamStore,
        battery_wh: float,
    ) -> None:
        self.sysid = sysid
        self.area_home = area_home
        self.origin_ned_m: Vec3 = (float(start_ne_m[0]), float(start_ne_m[1]), 0.0)
        self.params = params
        self.p: Callable[[str], float] = params.__getitem__
        """A parameter's current value by name (bound once: it is read every physics step)."""
        self.battery_capacity_wh = battery_wh
        self.battery_wh = battery_wh
        self.position_ned_m: Vec3 = self.origin_ned_m
        self.velocity_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
        self.acceleration_ned_m_s2: Vec3 = (0.0, 0.0, 0.0)
        self.yaw_rad = 0.0
        self.yaw_rate_rad_s = 0.0
        self.armed = False
        self.mode = Px4Mode.AUTO_LOITER
        self.in_air = False
        self.has_flown = False
        self.armed_since_s = 0.0
        self.landed_since_s = 0.0
        self.home_ned_m: Vec3 = self.origin_ned_m
        self.time_s = 0.0
        self.events: list[Event] = []
        self.mission = MissionRun()
        # mode targets
        self.hold_ned_m: Vec3 = self.origin_ned_m
        self.hold_speed_m_s: float | None = None
        self.takeoff_down_m: float | None = None
        self.land_north_east_m: tuple[float, float] | None = None
        self.rtl_phase = "climb"
        self.rtl_delay_until_s: float | None = None
        self._return_z = 0.0
        # offboard
        self.setpoint: Setpoint | None = None
        self.setpoint_time_s = -math.inf
        self.setpoint_stream_start_s = -math.inf
        self.failsafe_until_s: float | None = None
        self.failsafe_reason = ""
        self.control = IDLE
        self.clamped = False
        self.power_w = 0.0
        self._yaw_dt = 0.0

    # ------------------------------------------------------------- helpers
    def text(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self.events.append(Event("text", severity, text))

    @property
    def height_m(self) -> float:
        """Height above the (flat) ground, the area frame's z = 0."""
        return -self.position_ned_m[2]

    @property
    def home_alt_amsl_m(self) -> float:
        return self.area_home.alt_m - self.home_ned_m[2]

    def global_position(self) -> tuple[float, float, float]:
        return ned_to_geodetic(
            self.position_ned_m[0], self.position_ned_m[1], self.position_ned_m[2], self.area_home
        )

    def ned_to_geo(self, p: Vec3) -> tuple[float, float, float]:
        return ned_to_geodetic(p[0], p[1], p[2], self.area_home)

    def local(self, p: Vec3) -> Vec3:
        o = self.origin_ned_m
        return (p[0] - o[0], p[1] - o[1], p[2] - o[2])

    def ned_of(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> Vec3:
        return geodetic_to_ned(lat_deg, lon_deg, alt_amsl_m, self.area_home)

    def item_position(self, it: MissionItem) -> Vec3:
        """Area-frame position of a mission item (lat/lon 0 or missing: current position)."""
        if (it.x == 0 and it.y == 0) or it.x == 0x7FFFFFFF:
            n, e = self.position_ned_m[0], self.position_ned_m[1]
        else:
            n, e, _ = self.ned_of(it.lat_deg, it.lon_deg, 0.0)
        if not math.isfinite(it.z):
            d = self.position_ned_m[2]
        elif it.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            d = self.home_ned_m[2] - it.z
        elif it.frame in (M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
            d = -it.z
        else:
            d = self.area_home.alt_m - it.z
        return (n, e, min(d, 0.0))

    @property
    def landed_state(self) -> int:
        if not self.in_air:
            if self.armed and self.mode is Px4Mode.AUTO_TAKEOFF:
                return M.MAV_LANDED_STATE_TAKEOFF
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.mode is Px4Mode.AUTO_TAKEOFF:
            return M.MAV_LANDED_STATE_TAKEOFF
        if self.mode is Px4Mode.AUTO_LAND or (
            self.mode is Px4Mode.AUTO_RTL and self.rtl_phase == "land"
        ):
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    # --------------------------------------------------------------- checks
    def gps_ok(self) -> bool:
        return self.p("SIM_GPS_BLOCK") < 0.5

    @property
    def battery_fraction(self) -> float:
        return max(0.0, self.battery_wh / self.battery_capacity_wh)

    def prearm_failure(self) -> str | None:
        """Why arming is refused now (None: the pre-arm checks pass)."""
        if not self.gps_ok():
            return "Arming denied: GPS has no fix"
        if self.battery_fraction < self.p("BAT_CRIT_THR"):
            return "Arming denied: battery critically low"
        if self.mode is Px4Mode.OFFBOARD and not self.stream_alive():
            return "Arming denied: no offboard setpoints"
        if self.mode is Px4Mode.AUTO_MISSION and not self.mission.items:
            return "Arming denied: no valid mission"
        return None

    def stream_alive(self) -> bool:
        return self.time_s - self.setpoint_time_s <= self.p("COM_OF_LOSS_T")

    def stream_recent(self) -> bool:
        """The last setpoint is no older than the 2 Hz stream period."""
        return self.time_s - self.setpoint_time_s <= 1.0 / STREAM_MIN_RATE_HZ

    def stream_established(self) -> bool:
        """Setpoints have arrived at > 2 Hz for > 1 s (PX4's rule for engaging OFFBOARD)."""
        return (
            self.setpoint is not None
            and self.time_s - self.setpoint_time_s <= 1.0 / STREAM_MIN_RATE_HZ
            and self.time_s - self.setpoint_stream_start_s >= STREAM_MIN_DURATION_S
        )

    # ------------------------------------------------------- arm / disarm
    def arm(self, force: bool) -> tuple[int, str]:
        if self.armed:
            return M.MAV_RESULT_ACCEPTED, ""
        if not force:
            why = self.prearm_failure()
            if why:
                return M.MAV_RESULT_DENIED, why
        self.armed = True
        self.armed_since_s = self.time_s
        self.has_flown = self.in_air
        self.set_home(self.position_ned_m if not self.in_air else self.home_ned_m)
        self.mission.jumps_done.clear()
        if self.mode is Px4Mode.AUTO_TAKEOFF and not self.in_air:
            self._start_takeoff(self.takeoff_down_m)
        elif not self.in_air:
            self.hold_ned_m = self.position_ned_m
        self.text("Armed", M.MAV_SEVERITY_INFO)
        return M.MAV_RESULT_ACCEPTED, ""

    def disarm(self, force: bool, reason: str = "") -> tuple[int, str]:
        if not self.armed:
            return M.MAV_RESULT_ACCEPTED, ""
        if self.in_air and not force:
            return M.MAV_RESULT_DENIED, "Disarming denied: not landed"
        self.armed = False
        self.failsafe_until_s = None
        self.text("Disarmed" + (f" ({reason})" if reason else ""), M.MAV_SEVERITY_INFO)
        return M.MAV_RESULT_ACCEPTED, ""

    def set_home(self, p: Vec3) -> None:
        self.home_ned_m = (p[0], p[1], min(p[2], 0.0))
        self.events.append(Event("home"))

    # ---------------------------------------------------------------- modes
    def set_mode(self, mode: Px4Mode, user: bool = True) -> tuple[int, str]:
        """Switch mode as PX4's commander would; returns (MAV_RESULT, reason)."""
        if mode.needs_manual_input:
            return M.MAV_RESULT_DENIED, f"{mode.name} needs manual control input (no RC in SITL)"
        if mode is Px4Mode.OFFBOARD and not self.stream_established():
            return (
                M.MAV_RESULT_TEMPORARILY_REJECTED,
                "Switching to Offboard is currently not available: no setpoint stream",
            )
        if mode is Px4Mode.AUTO_MISSION and not self.mission.items:
            return M.MAV_RESULT_TEMPORARILY_REJECTED, "Mission mode not available: no mission"
        if user:
            self.failsafe_until_s = None
        if mode is self.mode:
            return M.MAV_RESULT_ACCEPTED, ""
        self._enter(mode)
        return M.MAV_RESULT_ACCEPTED, ""

    def _enter(self, mode: Px4Mode) -> None:
        prev = self.mode
        self.mode = mode
        self.hold_speed_m_s = None
        if mode in (
            Px4Mode.AUTO_LOITER,
            Px4Mode.POSCTL,
            Px4Mode.ALTCTL,
            Px4Mode.AUTO_READY,
        ):
            self.hold_ned_m = self._braking_point()
        elif mode is Px4Mode.AUTO_TAKEOFF:
            self._start_takeoff(None)
        elif mode is Px4Mode.AUTO_LAND:
            self.land_north_east_m = (self.position_ned_m[0], self.position_ned_m[1])
        elif mode is Px4Mode.AUTO_RTL:
            self.rtl_phase = "climb"
            self.rtl_delay_until_s = None
        elif mode is Px4Mode.AUTO_MISSION:
            run = self.mission
            if run.state == M.MISSION_STATE_COMPLETE:
                run.current = 0
                run.jumps_done.clear()
            run.item_started_s = None
            run.state = M.MISSION_STATE_ACTIVE
        if prev is Px4Mode.AUTO_MISSION and mode is not Px4Mode.AUTO_MISSION:
            if self.mission.state == M.MISSION_STATE_ACTIVE:
                self.mission.state = M.MISSION_STATE_PAUSED
        self.events.append(Event("mode"))

    def _braking_point(self) -> Vec3:
        if not self.in_air:
            return self.position_ned_m
        tau = 0.3  # about the velocity lag: where a braking multirotor comes to rest
        p, v = self.position_ned_m, self.velocity_ned_m_s
        return (p[0] + v[0] * tau, p[1] + v[1] * tau, min(p[2] + v[2] * tau, -IN_AIR_HEIGHT_M))

    def _start_takeoff(self, target_z: float | None) -> None:
        if target_z is None:
            target_z = (
                self.position_ned_m[2] - self.p("MIS_TAKEOFF_ALT")
                if not self.in_air
                else min(self.position_ned_m[2], self.home_ned_m[2] - self.p("MIS_TAKEOFF_ALT"))
            )
        self.takeoff_down_m = target_z
        self.hold_ned_m = (self.position_ned_m[0], self.position_ned_m[1], target_z)

    def takeoff(self, alt_amsl_m: float, lat_deg: float, lon_deg: float) -> tuple[int, str]:
        """NAV_TAKEOFF: finite p7 is an AMSL altitude, NaN means current + MIS_TAKEOFF_ALT."""
        if self.mode is Px4Mode.AUTO_TAKEOFF and self.in_air:
            return M.MAV_RESULT_ACCEPTED, ""  # a retransmit while climbing
        if math.isfinite(alt_amsl_m):
            z = self.area_home.alt_m - alt_amsl_m
            if z > -IN_AIR_HEIGHT_M:
                return M.MAV_RESULT_DENIED, "Takeoff denied: altitude below ground"
        elif self.in_air:
            # PX4: the takeoff altitude is MIS_TAKEOFF_ALT above home; never descend for it
            z = min(self.home_ned_m[2] - self.p("MIS_TAKEOFF_ALT"), self.position_ned_m[2])
        else:
            z = self.position_ned_m[2] - self.p("MIS_TAKEOFF_ALT")
        self.failsafe_until_s = None
        if self.mode is not Px4Mode.AUTO_TAKEOFF:
            self._enter(Px4Mode.AUTO_TAKEOFF)
        self._start_takeoff(z)
        return M.MAV_RESULT_ACCEPTED, ""

    def land(self, lat_deg: float, lon_deg: float) -> tuple[int, str]:
        self.failsafe_until_s = None
        if self.mode is not Px4Mode.AUTO_LAND:
            self._enter(Px4Mode.AUTO_LAND)
        if math.isfinite(lat_deg) and math.isfinite(lon_deg) and (lat_deg, lon_deg) != (0.0, 0.0):
            n, e, _ = self.ned_of(lat_deg, lon_deg, 0.0)
            self.land_north_east_m = (n, e)
        return M.MAV_RESULT_ACCEPTED, ""

    def reposition(self, target_ned_m: Vec3, speed_m_s: float) -> tuple[int, str]:
        if not self.armed or not self.in_air:
            return M.MAV_RESULT_TEMPORARILY_REJECTED, "Reposition rejected: not flying"
        self.failsafe_until_s = None
        if self.mode is not Px4Mode.AUTO_LOITER:
            self._enter(Px4Mode.AUTO_LOITER)
        self.hold_ned_m = (target_ned_m[0], target_ned_m[1], min(target_ned_m[2], -IN_AIR_HEIGHT_M))
        # PX4: a ground speed <= 0 (-1) means the default, the cruise speed MPC_XY_CRUISE
        self.hold_speed_m_s = min(
            speed_m_s if speed_m_s > 0 else self.p("MPC_XY_CRUISE"), self.p("MPC_XY_VEL_MAX")
        )
        return M.MAV_RESULT_ACCEPTED, ""

    def change_speed(self, speed_type: int, speed_m_s: float) -> tuple[int, str]:
        if speed_m_s == -2:
            self.mission.speed_m_s = None
            self.hold_speed_m_s = None
            return M.MAV_RESULT_ACCEPTED, ""
        if speed_type not in (0, 1) or speed_m_s == -1:
            return M.MAV_RESULT_ACCEPTED, ""  # airspeed / climb / descent: nothing to change
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            return M.MAV_RESULT_DENIED, "Change speed denied: speed must be > 0"
        self.mission.speed_m_s = speed_m_s
        if self.hold_speed_m_s is not None:
            self.hold_speed_m_s = speed_m_s
        return M.MAV_RESULT_ACCEPTED, ""

    # -------------------------------------------------------------- mission
    def set_plan(self, items: list[MissionItem]) -> None:
        run = self.mission
        run.items = items
        run.current = 0
        run.item_started_s = None
        run.jumps_done.clear()
        run.state = M.MISSION_STATE_NOT_STARTED if items else M.MISSION_STATE_NO_MISSION
        if not items and self.mode is Px4Mode.AUTO_MISSION:
            self._enter(Px4Mode.AUTO_LOITER)
        elif items and self.mode is Px4Mode.AUTO_MISSION:
            run.state = M.MISSION_STATE_ACTIVE

    def set_current(self, seq: int) -> bool:
        run = self.mission
        if not 0 <= seq < len(run.items):
            return False
        run.current = seq
        run.item_started_s = None
        if run.state == M.MISSION_STATE_COMPLETE:
            run.state = M.MISSION_STATE_NOT_STARTED
        return True

    def _mission_control(self) -> Control:
        run = self.mission
        # Items without motion (DO_*) are done at once; a DO_JUMP loop with no NAV item in it
        # would never end, so give up after visiting every item a couple of times.
        budget = 2 * len(run.items) + 2
        while True:
            budget -= 1
            if budget < 0:
                run.state = M.MISSION_STATE_COMPLETE
                self.text(
                    "Mission loops without a navigation item: holding", M.MAV_SEVERITY_WARNING
                )
                self._enter(Px4Mode.AUTO_LOITER)
                return self._hold_control()
            if run.current >= len(run.items):
                run.current = max(len(run.items) - 1, 0)
                run.state = M.MISSION_STATE_COMPLETE
                self.text("Mission finished, loitering", M.MAV_SEVERITY_INFO)
                self._enter(Px4Mode.AUTO_LOITER)
                return self._hold_control()
            it = run.items[run.current]
            cmd = it.command
            if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
                if it.param2 > 0 and math.isfinite(it.param2):
                    run.speed_m_s = it.param2
                self._item_done()
                continue
            if cmd == M.MAV_CMD_DO_JUMP:
                target, repeat = int(it.param1), int(it.param2)
                done = run.jumps_done.get(it.seq, 0)
                if repeat < 0 or done < repeat:
                    run.jumps_done[it.seq] = done + 1
                    run.current = target
                    run.item_started_s = None
                    self.events.append(Event("current"))
                else:
                    self._item_done()
                continue
            if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                # PX4 (navigator, PR 24946): an action done at once (MISSION_ITEM_REACHED for
                # it); as the last item it ends the mission: MISSION_CURRENT stays on it and
                # says COMPLETE while the vehicle returns in AUTO.RTL. MAVSDK's
                # set_return_to_launch_after_mission plans end so, and is_mission_finished()
                # reads that COMPLETE.
                self.events.append(Event("reached", seq=run.current))
                run.item_started_s = None
                if run.current + 1 < len(run.items):
                    run.current += 1
                    self.events.append(Event("current"))
                else:
                    run.state = M.MISSION_STATE_COMPLETE
                self._enter(Px4Mode.AUTO_RTL)
                return self._rtl_control()
            if cmd not in (
                M.MAV_CMD_NAV_WAYPOINT,
                M.MAV_CMD_NAV_TAKEOFF,
                M.MAV_CMD_NAV_LAND,
                M.MAV_CMD_NAV_LOITER_TIME,
                M.MAV_CMD_NAV_LOITER_UNLIM,
            ):
                self._item_done()  # accepted but without effect here (camera, gimbal, ...)
                continue
            return self._nav_item_control(it)

    def _item_done(self) -> None:
        run = self.mission
        self.events.append(Event("reached", seq=run.current))
        run.current += 1
        run.item_started_s = None
        if run.current < len(run.items):
            self.events.append(Event("current"))

    def _nav_item_control(self, it: MissionItem) -> Control:
        run = self.mission
        target = self.item_position(it)
        cruise = run.speed_m_s if run.speed_m_s is not None else self.p("MPC_XY_CRUISE")
        cmd = it.command
        if cmd == M.MAV_CMD_NAV_LAND:
            if (
                math.hypot(target[0] - self.position_ned_m[0], target[1] - self.position_ned_m[1])
                > self.p("NAV_ACC_RAD")
                and self.in_air
            ):
                return self._goto_control((target[0], target[1], self.position_ned_m[2]), cruise)
            if not self.in_air and self.has_flown:
                if run.item_started_s is None:
                    run.item_started_s = self.time_s
                    self.events.append(Event("reached", seq=run.current))
                    run.state = M.MISSION_STATE_COMPLETE
                return self._idle_control()
            return self._land_control((target[0], target[1]))
        if cmd == M.MAV_CMD_NAV_TAKEOFF or not self.in_air:
            # PX4 climbs vertically first when a mission starts on the ground.
            if not self.armed:
                return self._idle_control()
            z = (
                target[2]
                if cmd == M.MAV_CMD_NAV_TAKEOFF
                else min(target[2], self.position_ned_m[2] - self.p("MIS_TAKEOFF_ALT"))
            )
            if abs(self.position_ned_m[2] - z) < ALT_ACCEPT_M and self.in_air:
                if cmd == M.MAV_CMD_NAV_TAKEOFF:
                    self._item_done()
                return self._goto_control(
                    (self.position_ned_m[0], self.position_ned_m[1], z), cruise
                )
            return self._goto_control(
                (self.position_ned_m[0], self.position_ned_m[1], z),
                cruise,
                up=self.p("MPC_TKO_SPEED"),
            )
        radius = (
            it.param2 if cmd == M.MAV_CMD_NAV_WAYPOINT and it.param2 > 0 else self.p("NAV_ACC_RAD")
        )
        dh = math.hypot(target[0] - self.position_ned_m[0], target[1] - self.position_ned_m[1])
        dz = abs(target[2] - self.position_ned_m[2])
        if run.item_started_s is None and dh <= radius and dz <= max(ALT_ACCEPT_M, 0.0):
            run.item_started_s = self.time_s
        if run.item_started_s is not None:
            if cmd == M.MAV_CMD_NAV_LOITER_UNLIM:
                return self._goto_control(target, cruise)
            wait = it.param1 if cmd in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME) else 0
            wait = wait if math.isfinite(wait) and wait > 0 else 0.0
            if self.time_s - run.item_started_s >= wait:
                self._item_done()  # the next item takes over on the next physics step
                return self._goto_control(target, cruise)
        return self._goto_control(target, cruise)

    # ------------------------------------------------------------- setpoints
    def on_setpoint(self, sp: Setpoint) -> bool:
        """Take a valid setpoint; True if it asks for more than the velocity limits (clamped)."""
        if self.time_s - self.setpoint_time_s > 1.0 / STREAM_MIN_RATE_HZ:
            self.setpoint_stream_start_s = self.time_s
        self.setpoint_time_s = self.time_s
        self.setpoint = sp
        vx, vy, vz = (v if v is not None else 0.0 for v in sp.velocity_ned_m_s)
        return (
            math.hypot(vx, vy) > self.p("MPC_XY_VEL_MAX") + 1e-9
            or vz < -self.p("MPC_Z_VEL_MAX_UP") - 1e-9
            or vz > self.p("MPC_Z_VEL_MAX_DN") + 1e-9
        )

    def _offboard_control(self) -> Control:
        sp = self.setpoint
        if sp is None:
            return self._hold_control()
        mask = [0.0, 0.0, 0.0]
        tgt = list(self.position_ned_m)
        ff = [0.0, 0.0, 0.0]
        for a in range(3):
            if sp.position_ned_m[a] is not None:
                mask[a] = 1.0
                tgt[a] = sp.position_ned_m[a]  # type: ignore[assignment]
            if sp.velocity_ned_m_s[a] is not None:
                ff[a] = sp.velocity_ned_m_s[a]  # type: ignore[assignment]
        if mask[2] and tgt[2] > 0.0:
            tgt[2] = 0.0
        hmax, up, dn = (
            self.p("MPC_XY_VEL_MAX"),
            self.p("MPC_Z_VEL_MAX_UP"),
            self.p("MPC_Z_VEL_MAX_DN"),
        )
        h = math.hypot(ff[0], ff[1])
        self.clamped = h > hmax + 1e-9 or ff[2] < -up - 1e-9 or ff[2] > dn + 1e-9
        if h > hmax:
            ff[0] *= hmax / h
            ff[1] *= hmax / h
        ff[2] = min(max(ff[2], -up), dn)
        return Control(
            mask[0], mask[1], mask[2], tgt[0], tgt[1], tgt[2], ff[0], ff[1], ff[2], hmax, up, dn
        )

    # ------------------------------------------------------------ controls
    def _idle_control(self) -> Control:
        n, e, d = self.position_ned_m
        return Control(0.0, 0.0, 0.0, n, e, d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def _goto_control(
        self, target: Vec3, hspeed: float | None = None, up: float | None = None
    ) -> Control:
        hmax = self.p("MPC_XY_VEL_MAX")
        hcap = min(hspeed, hmax) if hspeed is not None else hmax
        upc = min(up, self.p("MPC_Z_VEL_MAX_UP")) if up is not None else self.p("MPC_Z_VEL_MAX_UP")
        return Control(
            1.0,
            1.0,
            1.0,
            target[0],
            target[1],
            min(target[2], 0.0),
            0.0,
            0.0,
            0.0,
            hcap,
            upc,
            self.p("MPC_Z_VEL_MAX_DN"),
        )

    def safe_hold_control(self) -> Control:
        """Hold where it is (in the air) or idle (on the ground): the fallback after an error."""
        if not self.in_air:
            return self._idle_control()
        return self._goto_control(self.position_ned_m)

    def _hold_control(self) -> Control:
        if not self.in_air:
            return self._idle_control()
        return self._goto_control(
            self.hold_ned_m, self.hold_speed_m_s if self.hold_speed_m_s else None
        )

    def _land_control(self, xy: tuple[float, float]) -> Control:
        h = self.height_m
        down = (
            self.p("MPC_Z_VEL_MAX_DN") if h > self.p("MPC_LAND_ALT2") else self.p("MPC_LAND_SPEED")
        )
        return Control(
            1.0,
            1.0,
            0.0,
            xy[0],
            xy[1],
            0.0,
            0.0,
            0.0,
            down,
            self.p("MPC_XY_CRUISE"),
            self.p("MPC_Z_VEL_MAX_UP"),
            down,
        )

    def _rtl_control(self) -> Control:
        home = self.home_ned_m
        rtl_z = min(home[2] - self.p("RTL_RETURN_ALT"), -IN_AIR_HEIGHT_M)
        cruise = (
            self.mission.speed_m_s
            if self.mission.speed_m_s is not None
            else self.p("MPC_XY_CRUISE")
        )
        if not self.in_air and self.rtl_phase != "land":
            return self._idle_control()
        dh = math.hypot(home[0] - self.position_ned_m[0], home[1] - self.position_ned_m[1])
        if self.rtl_phase == "climb":
            if self.position_ned_m[2] <= rtl_z + ALT_ACCEPT_M or dh < self.p("NAV_ACC_RAD"):
                self.rtl_phase = "return"
                self._return_z = (
                    min(self.position_ned_m[2], rtl_z)
                    if dh >= self.p("NAV_ACC_RAD")
                    else self.position_ned_m[2]
                )
            else:
                return self._goto_control(
                    (self.position_ned_m[0], self.position_ned_m[1], rtl_z), cruise
                )
        if self.rtl_phase == "return":
            z = self._return_z
            if dh <= self.p("NAV_ACC_RAD") and math.hypot(*self.velocity_ned_m_s[:2]) < 1.0:
                self.rtl_phase = "delay"
                delay = self.p("RTL_LAND_DELAY")
                self.rtl_delay_until_s = self.time_s + delay if delay >= 0 else math.inf
            else:
                return self._goto_control((home[0], home[1], z), cruise)
        if self.rtl_phase == "delay":
            if self.rtl_delay_until_s is not None and self.time_s < self.rtl_delay_until_s:
                return self._goto_control((home[0], home[1], self.position_ned_m[2]), cruise)
            self.rtl_phase = "land"
        if not self.in_air:
            return self._idle_control()
        return self._land_control((home[0], home[1]))

    def _takeoff_control(self) -> Control:
        if not self.armed:
            return self._idle_control()
        z = self.takeoff_down_m if self.takeoff_down_m is not None else self.hold_ned_m[2]
        if abs(self.position_ned_m[2] - z) < 0.1 and self.in_air:
            self._enter(Px4Mode.AUTO_LOITER)
            self.hold_ned_m = (self.position_ned_m[0], self.position_ned_m[1], z)
            return self._hold_control()
        return self._goto_control(
            (self.hold_ned_m[0], self.hold_ned_m[1], z), None, up=self.p("MPC_TKO_SPEED")
        )

    # ---------------------------------------------------------- per tick
    def _failsafe(self) -> None:
        if self.mode is Px4Mode.OFFBOARD and not self.stream_alive():
            self.failsafe_reason = "offboard"
            if self.armed and self.in_air:
                delay = self.p("COM_FAIL_ACT_T")
                self.failsafe_until_s = self.time_s + delay
                self.text(
                    f"Failsafe: offboard setpoints lost, hold then action in {delay:g} s",
                    M.MAV_SEVERITY_CRITICAL,
                )
            else:
                self.text("Failsafe: offboard setpoints lost, holding", M.MAV_SEVERITY_WARNING)
            self._enter(Px4Mode.AUTO_LOITER)
            return
        if self.failsafe_until_s is None:
            return
        if self.stream_alive() and self.failsafe_reason == "offboard":
            self.failsafe_until_s = None
            self.text("Offboard setpoints back, resuming offboard", M.MAV_SEVERITY_INFO)
            self._enter(Px4Mode.OFFBOARD)
            return
        if self.time_s >= self.failsafe_until_s:
            self.failsafe_until_s = None
            act = int(self.p("COM_OBL_RC_ACT"))
            if act == 3:
                self.text("Failsafe action: Return", M.MAV_SEVERITY_CRITICAL)
                self._enter(Px4Mode.AUTO_RTL)
            elif act in (4, 6, 7):
                self.text("Failsafe action: Land", M.MAV_SEVERITY_CRITICAL)
                self._enter(Px4Mode.AUTO_LAND)
            else:
                self.text("Failsafe action: Hold", M.MAV_SEVERITY_CRITICAL)

    def observe(
        self,
        time_s: float,
        position_ned_m: Vec3,
        velocity_ned_m_s: Vec3,
        battery_wh: float,
        power_w: float,
        step_s: float,
    ) -> None:
        """Take the vehicle state after a physics step (land detector included)."""
        self.time_s = time_s
        vel, dt = velocity_ned_m_s, step_s
        if dt > 0:
            self.acceleration_ned_m_s2 = (
                (vel[0] - self.velocity_ned_m_s[0]) / dt,
                (vel[1] - self.velocity_ned_m_s[1]) / dt,
                (vel[2] - self.velocity_ned_m_s[2]) / dt,
            )
        self.position_ned_m, self.velocity_ned_m_s = position_ned_m, velocity_ned_m_s
        self.battery_wh, self.power_w = battery_wh, power_w
        height = -position_ned_m[2]
        if not self.in_air and height > IN_AIR_HEIGHT_M:
            self.in_air = True
            self.has_flown = True
        elif (
            self.in_air
            and height < ON_GROUND_HEIGHT_M
            and self.control.feedforward_down_m_s >= 0.0
            and (
                self.control.track_down == 0.0 or self.control.target_down_m >= -ON_GROUND_HEIGHT_M
            )
        ):
            self.in_air = False
            self.landed_since_s = time_s
        self._yaw_dt = dt

    def decide(self) -> Control:
        """Failsafes, auto-disarm and the control target for the next physics step."""
        now = self.time_s
        self._failsafe()
        if self.armed and not self.in_air:
            if self.has_flown:
                t = self.p("COM_DISARM_LAND")
                if t >= 0 and now - self.landed_since_s >= t:
                    self.disarm(False, "landed")
            else:
                t = self.p("COM_DISARM_PRFLT")
                if t >= 0 and now - self.armed_since_s >= t and not self._climb_commanded():
                    self.disarm(False, "no takeoff")
        self.control = self._compute_control()
        self._update_yaw(self._yaw_dt)
        return self.control

    def _climb_commanded(self) -> bool:
        c = self.control
        return c.feedforward_down_m_s < 0.0 or (
            c.track_down == 1.0 and c.target_down_m < self.position_ned_m[2] - 0.05
        )

    def _compute_control(self) -> Control:
        self.clamped = False
        if not self.armed:
            if self.in_air:  # disarmed in the air: motors off, it comes down
                n, e, d = self.position_ned_m
                sink = self.p("MPC_Z_VEL_MAX_DN")
                return Control(0.0, 0.0, 0.0, n, e, d, 0.0, 0.0, sink, 0.0, 0.0, sink)
            return self._idle_control()
        m = self.mode
        if m is Px4Mode.OFFBOARD:
            return self._offboard_control()
        if m is Px4Mode.AUTO_TAKEOFF:
            return self._takeoff_control()
        if m is Px4Mode.AUTO_LAND:
            if not self.in_air:
                return self._idle_control()
            xy = self.land_north_east_m or (self.position_ned_m[0], self.position_ned_m[1])
            return self._land_control(xy)
        if m is Px4Mode.AUTO_RTL:
            return self._rtl_control()
        if m is Px4Mode.AUTO_MISSION:
            return self._mission_control()
        return self._hold_control()

    def _update_yaw(self, dt: float) -> None:
        max_rate = math.radians(self.p("MPC_YAWRAUTO_MAX"))
        want: float | None = None
        rate: float | None = None
        if self.mode is Px4Mode.OFFBOARD and self.setpoint is not None:
            want, rate = self.setpoint.yaw_rad, self.setpoint.yaw_rate_rad_s
        elif self.in_air and self.mode in (
            Px4Mode.AUTO_MISSION,
            Px4Mode.AUTO_RTL,
            Px4Mode.AUTO_LOITER,
        ):
            c = self.control
            dn = c.target_north_m - self.position_ned_m[0]
            de = c.target_east_m - self.position_ned_m[1]
            if c.track_north and math.hypot(dn, de) > 2.0:
                want = math.atan2(de, dn)
        if want is not None and math.isfinite(want):
            err = wrap_pi(want - self.yaw_rad)
            step = max(-max_rate * dt, min(max_rate * dt, err))
            self.yaw_rate_rad_s = step / dt if dt > 0 else 0.0
        elif rate is not None and math.isfinite(rate):
            self.yaw_rate_rad_s = max(-max_rate, min(max_rate, rate))
            step = self.yaw_rate_rad_s * dt
        else:
            self.yaw_rate_rad_s = 0.0
            step = 0.0
        if self.armed and (self.in_air or self.mode is Px4Mode.OFFBOARD):
            self.yaw_rad = wrap_pi(self.yaw_rad + step)
        else:
            self.yaw_rate_rad_s = 0.0
