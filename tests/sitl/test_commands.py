"""Command-handling conformance: every supported command's ACK and effect, refusals, idempotency."""

from __future__ import annotations

import math

import pytest

from tests.harness.sitl import M, Sim

pytestmark = [pytest.mark.conformance, pytest.mark.timeout(60)]
ACCEPTED, TEMP, DENIED, UNSUPPORTED = 0, 1, 2, 3


def test_arm_disarm_and_heartbeat_flags(sim: Sim) -> None:
    assert sim.arm().result == ACCEPTED
    hb = sim.wait("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.system_status == M.MAV_STATE_ACTIVE
    assert sim.arm().result == ACCEPTED  # retransmit: idempotent
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == ACCEPTED
    assert not sim.ap.armed
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == ACCEPTED


def test_arming_refused_when_checks_fail_unless_forced(sim: Sim) -> None:
    pv = sim.set_param("SIM_GPS_BLOCK", 1, M.MAV_PARAM_TYPE_INT32)
    assert pv.param_type == M.MAV_PARAM_TYPE_INT32
    st = sim.wait("SYS_STATUS")
    assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert sim.arm().result == DENIED
    assert any("GPS" in t for t in sim.texts())
    assert sim.arm(force=True).result == ACCEPTED
    assert sim.ap.armed


def test_arm_bad_param_denied(sim: Sim) -> None:
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.5).result == DENIED
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, math.nan).result == DENIED


def test_preflight_auto_disarm(sim: Sim) -> None:
    assert sim.arm().result == ACCEPTED
    sim.step(9.0)
    assert sim.ap.armed
    sim.step(1.5)
    assert not sim.ap.armed


def test_takeoff_nan_uses_mis_takeoff_alt_then_loiter(sim: Sim) -> None:
    sim.set_param("MIS_TAKEOFF_ALT", 7.0)
    assert sim.arm().result == ACCEPTED
    assert sim.takeoff().result == ACCEPTED
    ess = sim.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_TAKEOFF)
    assert ess
    sim.until(lambda: sim.ap.mode.name == "AUTO_LOITER", 20)
    assert abs(sim.ap.height_m - 7.0) < 0.3
    assert sim.takeoff().result in (ACCEPTED, DENIED)
    sim.step(3.0)
    assert abs(sim.ap.height_m - 7.0) < 0.3
    gp = sim.wait("GLOBAL_POSITION_INT")
    assert abs(gp.relative_alt / 1000 - 7.0) < 0.3


def test_takeoff_finite_altitude_is_amsl(sim: Sim) -> None:
    sim.arm()
    assert sim.takeoff(12.0).result == ACCEPTED
    sim.until(lambda: sim.ap.mode.name == "AUTO_LOITER", 30)
    assert abs(sim.ap.height_m - 12.0) < 0.3


def test_takeoff_below_ground_denied(sim: Sim) -> None:
    sim.arm()
    amsl = sim.scenario.area.home.alt_m - 5
    ack = sim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, amsl)
    assert ack.result == DENIED


def test_land_disarms_on_touchdown(sim: Sim) -> None:
    sim.fly_to_altitude(6.0)
    assert (
        sim.command(M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result
        == ACCEPTED
    )
    assert sim.ap.mode.name == "AUTO_LAND"
    sim.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_LANDING)
    sim.until(lambda: not sim.ap.in_air, 30)
    assert sim.ap.armed  # COM_DISARM_LAND = 2 s
    sim.until(lambda: not sim.ap.armed, 3)
    assert abs(sim.ap.position_ned_m[2]) < 1e-9


def test_disarm_in_air_refused_unless_forced(sim: Sim) -> None:
    sim.fly_to_altitude(5.0)
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == DENIED
    assert sim.ap.armed
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196).result == ACCEPTED
    assert not sim.ap.armed


def test_rtl_climbs_returns_and_lands(sim: Sim) -> None:
    sim.set_param("RTL_RETURN_ALT", 15.0)
    sim.fly_to_altitude(5.0)
    home = sim.ap.home_ned_m
    sim.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3)
    sim.stream_position(30, 20, -5, 0.1)
    assert sim.set_mode(6).result in (ACCEPTED, 5)
    sim.stream_position(30, 20, -5, 15)
    assert sim.ap.mode.name == "OFFBOARD"
    assert sim.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == ACCEPTED
    assert sim.ap.mode.name == "AUTO_RTL"
    sim.until(lambda: sim.ap.rtl_phase != "climb", 20)
    assert sim.ap.height_m > 14.0
    sim.until(lambda: not sim.ap.armed, 120)
    assert math.hypot(sim.ap.position_ned_m[0] - home[0], sim.ap.position_ned_m[1] - home[1]) < 1.0


@pytest.mark.parametrize(
    ("main", "sub", "name"),
    [
        (4, 3, "AUTO_LOITER"),
        (3, 0, "POSCTL"),
        (2, 0, "ALTCTL"),
        (4, 6, "AUTO_LAND"),
        (4, 5, "AUTO_RTL"),
        (4, 2, "AUTO_TAKEOFF"),
    ],
)
def test_set_mode_accepted(sim: Sim, main: int, sub: int, name: str) -> None:
    assert sim.set_mode(main, sub).result == ACCEPTED
    assert sim.ap.mode.name == name
    hb = sim.wait("HEARTBEAT", lambda m: m.custom_mode == (main << 16) | (sub << 24))
    assert hb


@pytest.mark.parametrize(
    ("main", "sub", "result"),
    [
        (1, 0, DENIED),
        (7, 0, DENIED),
        (5, 0, DENIED),
        (9, 0, DENIED),
        (4, 42, DENIED),
        (6, 0, TEMP),
        (4, 4, TEMP),
    ],
)
def test_set_mode_refused(sim: Sim, main: int, sub: int, result: int) -> None:
    before = sim.ap.mode
    assert sim.set_mode(main, sub).result == result
    assert sim.ap.mode is before
    assert sim.texts() or result == DENIED


def test_set_mode_flag_variants_keyed_on_main_sub(sim: Sim) -> None:
    for flags in (1, 29, 81, 129, math.nan):
        assert sim.command(M.MAV_CMD_DO_SET_MODE, flags, 3, 0).result == ACCEPTED
        assert sim.ap.mode.name == "POSCTL"
        sim.set_mode(4, 3)


def test_mission_start_without_mission_denied(sim: Sim) -> None:
    assert sim.command(M.MAV_CMD_MISSION_START, 0, 0).result == DENIED


def test_unknown_and_unsupported_commands(sim: Sim) -> None:
    assert sim.command(31337).result == UNSUPPORTED
    assert sim.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1).result == UNSUPPORTED
    assert sim.command(M.MAV_CMD_NAV_LOITER_UNLIM).result == UNSUPPORTED


def test_command_int_unsupported_frame(sim: Sim) -> None:
    ack = sim.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_LOCAL_NED, -1, 1, 0, 0, 0, 0, 10)
    assert ack.result == 9  # MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME


def test_reposition_command_int_global(sim: Sim) -> None:
    from sitl.model.geodesy import ned_to_geodetic

    assert (
        sim.command_int(
            M.MAV_CMD_DO_REPOSITION,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            -1,
            1,
            0,
            math.nan,
            0,
            0,
            10,
        ).result
        == TEMP
    )  # not flying yet
    sim.fly_to_altitude(5.0)
    n, e = sim.ap.position_ned_m[0] + 30.0, sim.ap.position_ned_m[1] - 20.0
    lat, lon, _ = ned_to_geodetic(n, e, 0, sim.scenario.area.home)
    ack = sim.command_int(
        M.MAV_CMD_DO_REPOSITION,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        -1,
        1,
        0,
        math.nan,
        round(lat * 1e7),
        round(lon * 1e7),
        8.0,
    )
    assert ack.result == ACCEPTED
    assert sim.ap.mode.name == "AUTO_LOITER"
    sim.step(25.0)
    assert math.hypot(sim.ap.position_ned_m[0] - n, sim.ap.position_ned_m[1] - e) < 0.3
    assert abs(sim.ap.height_m - 8.0) < 0.3


def test_change_speed_and_set_home(sim: Sim) -> None:
    assert sim.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 7.5, -1).result == ACCEPTED
    assert sim.ap.mission.speed_m_s == 7.5
    assert sim.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, -3, -1).result == DENIED
    from sitl.model.geodesy import ned_to_geodetic

    lat, lon, alt = ned_to_geodetic(50, 60, 0, sim.scenario.area.home)
    assert sim.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, alt).result == ACCEPTED
    hp = sim.wait("HOME_POSITION")
    assert abs(hp.latitude / 1e7 - lat) < 1e-5  # COMMAND_LONG params are float32
    assert abs(sim.ap.home_ned_m[0] - 50) < 0.5 and abs(sim.ap.home_ned_m[1] - 60) < 0.5
    assert sim.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, math.nan, 0, 0).result == DENIED
    assert sim.command(M.MAV_CMD_DO_SET_HOME, 1).result == ACCEPTED
    assert sim.ap.home_ned_m == sim.ap.position_ned_m


def test_commands_for_other_systems_ignored(sim: Sim) -> None:
    sim.mav.command_long_send(7, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    sim.mav.command_long_send(1, 100, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    sim.step(0.5)
    acks = [m for m in sim.drain() if m.get_type() == "COMMAND_ACK"]
    assert acks == [] and not sim.ap.armed
    assert sim.ep.status.foreign == 2


def test_broadcast_target_zero_accepted(sim: Sim) -> None:
    sim.mav.command_long_send(0, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = sim.wait("COMMAND_ACK")
    assert ack.result == ACCEPTED and sim.ap.armed


def test_every_command_is_acked_with_its_id(sim: Sim) -> None:
    for cmd in (400, 22, 21, 20, 300, 176, 511, 512, 520, 192, 178, 179, 224, 193, 12345, 0):
        p = [math.nan] * 7
        sim.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = sim.wait("COMMAND_ACK", lambda m, c=cmd: m.command == c, 1.0, step_s=0.01)
        assert ack.target_system == 255 and ack.target_component == 190
