"""MAVSDK (the registry's `mavsdk` 4.x, native ctypes API) flies the SITL vehicle end to end."""

from __future__ import annotations

import asyncio
import math
import time

import pytest

from tests.harness.sitl import RealtimeFleet, make_scenario

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.mission import MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.offboard import PositionNedYaw, VelocityNedYaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402

from sitl.model.geodesy import ned_to_geodetic  # noqa: E402

SPEEDUP = 5.0
"""MAVSDK streams offboard setpoints at 20 Hz of wall time: at 5x that is 4 Hz of simulated
time, twice the 2 Hz PX4 asks for to engage OFFBOARD."""
pytestmark = [pytest.mark.conformance, pytest.mark.realtime, pytest.mark.timeout(150)]


async def until(pred, wall_timeout_s: float, what: str, period_s: float = 0.05) -> None:
    t_end = time.monotonic() + wall_timeout_s
    while True:
        if await pred():
            return
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out waiting for {what}")
        await asyncio.sleep(period_s)


async def sim_sleep(rt: RealtimeFleet, seconds: float) -> None:
    """Wait `seconds` of the fleet's simulated time (however fast the machine serves it)."""
    t_end = rt.fleet.time_s + seconds
    while rt.fleet.time_s < t_end:
        await asyncio.sleep(0.005)


def mission_item(lat: float, lon: float, alt: float, speed: float) -> MissionItem:
    return MissionItem(
        latitude_deg=lat,
        longitude_deg=lon,
        relative_altitude_m=alt,
        speed_m_s=speed,
        is_fly_through=True,
        acceptance_radius_m=1.0,
        vehicle_action=MissionItem.VehicleAction.NONE,
    )


async def fly(rt: RealtimeFleet) -> None:
    ap = rt.fleet.autopilots[0]
    s = 1.0 / SPEEDUP  # wall seconds per simulated second
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{rt.api_port}")
        system = await m.first_autopilot(timeout_s=10)
        assert system is not None
        tel, act = TelemetryAsync(system), ActionAsync(system)
        off, mis = OffboardAsync(system), MissionAsync(system)

        async def healthy() -> bool:
            h = await tel.health()
            return bool(
                h.is_global_position_ok
                and h.is_home_position_ok
                and h.is_armable
                and h.is_local_position_ok
                and h.is_gyrometer_calibration_ok
            )

        await until(healthy, 10, "health")
        await act.set_takeoff_altitude(10.0)
        await act.set_return_to_launch_altitude(15.0)
        home = await tel.home()
        await act.arm()
        await act.takeoff()

        async def at_10m() -> bool:
            p = await tel.position()
            return (
                abs(p.relative_altitude_m - 10.0) < 0.5
                and (await tel.flight_mode()) == FlightMode.HOLD
            )

        await until(at_10m, 30 * s + 10, "takeoff to 10 m")
        for _ in range(10):  # holds within 0.5 m
            assert abs((await tel.position()).relative_altitude_m - 10.0) < 0.5
            await sim_sleep(rt, 0.2)
        assert await tel.in_air()

        # offboard velocity, then position (0.3 m acceptance, as PX4's own test)
        await off.set_velocity_ned(VelocityNedYaw(2.0, 1.0, 0.0, 0.0))
        await off.start()
        assert await off.is_active()
        await sim_sleep(rt, 4.0)
        v = (await tel.position_velocity_ned()).velocity
        assert abs(v.north_m_s - 2.0) < 0.2 and abs(v.east_m_s - 1.0) < 0.2
        target = (15.0, -10.0, -12.0)
        await off.set_position_ned(PositionNedYaw(*target, 90.0))

        async def at_target() -> bool:
            p = (await tel.position_velocity_ned()).position
            return math.dist((p.north_m, p.east_m, p.down_m), target) < 0.3

        await until(at_target, 40 * s + 10, "offboard position")
        await off.stop()
        assert ap.mode.name != "OFFBOARD"

        # a 4-waypoint square mission flown to completion
        o = ap.origin_ned_m
        area_home = rt.fleet.scenario.area.home
        corners = [(0, 0), (25, 0), (25, 25), (0, 25)]
        items = []
        for dn, de in corners:
            lat, lon, _ = ned_to_geodetic(o[0] + dn, o[1] + de, 0.0, area_home)
            items.append(mission_item(lat, lon, 10.0, 8.0))
        await mis.upload_mission(MissionPlan(items))
        await mis.start_mission()

        async def finished() -> bool:
            return bool(await mis.is_mission_finished())

        await until(finished, 120 * s + 15, "mission finished")
        prog = await mis.mission_progress()
        assert prog.total == 4

        # return, land within 2 m of home, disarm
        await act.return_to_launch()

        async def disarmed() -> bool:
            return not await tel.armed()

        await until(disarmed, 150 * s + 15, "landed and disarmed")
        p = await tel.position()
        dn = math.radians(p.latitude_deg - home.latitude_deg) * 6_378_137.0
        de = (
            math.radians(p.longitude_deg - home.longitude_deg)
            * 6_378_137.0
            * math.cos(math.radians(home.latitude_deg))
        )
        assert math.hypot(dn, de) < 2.0
        assert not await tel.in_air()


def test_mavsdk_takeoff_offboard_mission_rtl(realtime) -> None:
    rt = realtime(make_scenario(), SPEEDUP)
    asyncio.run(asyncio.wait_for(fly(rt), 140))


MISSION_SPEEDUP = 10.0
"""No offboard stream here: only MAVSDK's wall-clock timeouts (0.5 s commands, 3 s heartbeat)
bound the speed-up."""


async def fly_mission_example(rt: RealtimeFleet) -> None:
    """MAVSDK's mission example: 3 waypoints with a speed, RTL after the mission, arm,
    start; progress must reach 3/3 and is_mission_finished() turn true (as with PX4: the
    appended RTL item is reached and the mission is COMPLETE while the vehicle returns), and
    the vehicle lands at home."""
    ap = rt.fleet.autopilots[0]
    s = 1.0 / MISSION_SPEEDUP
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{rt.api_port}")
        system = await m.first_autopilot(timeout_s=10)
        assert system is not None
        tel, act, mis = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)

        async def healthy() -> bool:
            h = await tel.health()
            return bool(h.is_global_position_ok and h.is_home_position_ok and h.is_armable)

        await until(healthy, 10, "health")
        await act.set_return_to_launch_altitude(15.0)
        home = await tel.home()
        o = ap.origin_ned_m
        area_home = rt.fleet.scenario.area.home
        items = []
        for dn, de in [(20, 0), (20, 20), (0, 20)]:
            lat, lon, _ = ned_to_geodetic(o[0] + dn, o[1] + de, 0.0, area_home)
            items.append(mission_item(lat, lon, 10.0, 8.0))
        await mis.set_return_to_launch_after_mission(True)
        await mis.upload_mission(MissionPlan(items))
        seen: list[tuple[int, int]] = []

        async def watch_progress() -> None:
            async for p in mis.subscribe_mission_progress():
                seen.append((p.current, p.total))

        watcher = asyncio.ensure_future(watch_progress())
        try:
            await act.arm()
            await mis.start_mission()

            async def finished() -> bool:
                return bool(await mis.is_mission_finished())

            await until(finished, 150 * s + 20, "is_mission_finished")
            prog = await mis.mission_progress()
            assert (prog.current, prog.total) == (3, 3)
            assert ap.mode.name == "AUTO_RTL" or not ap.armed  # finished as the return began

            async def disarmed() -> bool:
                return not await tel.armed()

            await until(disarmed, 150 * s + 20, "landed and disarmed")
            assert await mis.is_mission_finished()
            assert (await mis.mission_progress()).current == 3
        finally:
            watcher.cancel()
        assert seen and seen[-1] == (3, 3), seen
        p = await tel.position()
        dn = math.radians(p.latitude_deg - home.latitude_deg) * 6_378_137.0
        de = (
            math.radians(p.longitude_deg - home.longitude_deg)
            * 6_378_137.0
            * math.cos(math.radians(home.latitude_deg))
        )
        assert math.hypot(dn, de) < 2.0
        assert not await tel.in_air()


def test_mavsdk_mission_example_progress_reaches_total_and_finishes(realtime) -> None:
    rt = realtime(make_scenario(), MISSION_SPEEDUP)
    asyncio.run(asyncio.wait_for(fly_mission_example(rt), 120))
