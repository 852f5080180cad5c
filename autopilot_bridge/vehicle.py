"""One vehicle as the companion sees it: the link, commands, missions, parameters, telemetry.

with Vehicle.connect("udpin://0.0.0.0:14540") as v:
    v.arm(); v.takeoff()
    session = v.offboard()
    session.set_velocity(2.0, 0.0, 0.0); session.start()
    ...
    session.hold()
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Unpack

from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.commands import CommandClient, CommandOutcome
from autopilot_bridge.connection import Connection, ConnectionOptions
from autopilot_bridge.errors import CommandError, CommandTimeout
from autopilot_bridge.missions import MissionClient, MissionTimeouts
from autopilot_bridge.offboard import OffboardOptions, OffboardSession
from autopilot_bridge.params import read_param
from autopilot_bridge.setpoints import PositionBounds, VelocityLimits, read_velocity_limits
from autopilot_bridge.telemetry import TelemetryTracker, VehicleState
from mavproto.px4_modes import Px4Mode

ARM_FORCE_MAGIC = 21196


class Vehicle:
    def __init__(
        self,
        conn: Connection,
        telemetry: TelemetryTracker | None = None,
        commands: CommandClient | None = None,
        mission_timeouts: MissionTimeouts | None = None,
    ) -> None:
        self.conn = conn
        self.telemetry = telemetry or TelemetryTracker(conn.target_system)
        conn.add_listener(self.telemetry)
        self.commands = commands or CommandClient(conn)
        self.missions = MissionClient(conn, mission_timeouts)
        self._limits: VelocityLimits | None = None

    @classmethod
    def connect(
        cls,
        url: str,
        timeout_s: float = 10.0,
        *,
        request_home: bool = True,
        **connection_options: Unpack[ConnectionOptions],
    ) -> Vehicle:
        """Open the link, wait for the autopilot's heartbeat (VehicleNotFound after timeout_s)."""
        conn = Connection(url, **connection_options)
        try:
            vehicle = cls(conn)  # listening from the first message on
            conn.wait_for_vehicle(timeout_s)
            vehicle.telemetry.target_system = conn.target_system
            if request_home:
                try:  # GPS -> local needs home; a vehicle that refuses sends it on arming
                    vehicle.request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION)
                except (CommandError, CommandTimeout):
                    pass
        except BaseException:
            conn.close()
            raise
        return vehicle

    @property
    def state(self) -> VehicleState:
        return self.telemetry.state

    # ------------------------------------------------------------ commands
    def command(self, command: int, *params: float) -> CommandOutcome:
        return self.commands.long(command, *params)

    def request_message(self, msgid: int) -> CommandOutcome:
        return self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, msgid)

    def set_message_interval(self, msgid: int, rate_hz: float) -> CommandOutcome:
        us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, us)

    def arm(self, force: bool = False) -> CommandOutcome:
        return self.command(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, ARM_FORCE_MAGIC if force else 0
        )

    def disarm(self, force: bool = False) -> CommandOutcome:
        return self.command(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, ARM_FORCE_MAGIC if force else 0
        )

    def set_mode(self, mode: Px4Mode) -> CommandOutcome:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.state.armed else 0
        )
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, base, mode.main, mode.sub)

    def hold(self) -> CommandOutcome:
        return self.set_mode(Px4Mode.AUTO_LOITER)

    def takeoff(self, altitude_m: float | None = None) -> CommandOutcome:
        """NAV_TAKEOFF to altitude_m above home (None: the vehicle's MIS_TAKEOFF_ALT)."""
        amsl = math.nan
        if altitude_m is not None:
            home = self.state.home
            if home is None:
                raise CommandError(
                    "takeoff to an altitude needs HOME_POSITION, not yet received",
                    mavlink.MAV_CMD_NAV_TAKEOFF,
                    -1,
                )
            amsl = home.alt_amsl_m + altitude_m
        nan = math.nan
        return self.command(mavlink.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, amsl)

    def land(self) -> CommandOutcome:
        nan = math.nan
        return self.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, nan, nan, nan, nan)

    def return_to_launch(self) -> CommandOutcome:
        return self.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)

    # ---------------------------------------------------------- parameters
    def read_param(self, name: str) -> float:
        return read_param(self.conn, name)

    def velocity_limits(self, refresh: bool = False) -> VelocityLimits:
        if self._limits is None or refresh:
            self._limits = read_velocity_limits(self.conn)
        return self._limits

    # ------------------------------------------------------------- offboard
    def offboard(
        self,
        rate_hz: float = 20.0,
        bounds: PositionBounds | None = None,
        **options: Unpack[OffboardOptions],
    ) -> OffboardSession:
        return OffboardSession(
            self.conn,
            self.commands,
            self.velocity_limits(),
            rate_hz=rate_hz,
            bounds=bounds,
            **options,
        )

    # -------------------------------------------------------------- waiting
    def wait_until(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        return self.conn.spin_until(condition, timeout_s)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Vehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
