"""Identity, telemetry, message intervals and REQUEST_MESSAGE (pymavlink, loopback UDP)."""

from __future__ import annotations

import math

import pytest

from tests.harness.sitl import M, Sim, make_scenario

pytestmark = [pytest.mark.conformance, pytest.mark.timeout(60)]


def test_heartbeat_identity_px4(sim: Sim) -> None:
    hb = sim.wait("HEARTBEAT")
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER
    assert hb._header.mlen is not None and sim.conn.mavlink20()


def test_default_telemetry_set_and_rates(sim: Sim) -> None:
    sim.clear()
    sim.step(2.0)
    sim.drain()
    counts: dict[str, int] = {}
    for m in sim.msgs:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    for name, hz in [
        ("HEARTBEAT", 1),
        ("SYS_STATUS", 1),
        ("BATTERY_STATUS", 1),
        ("EXTENDED_SYS_STATE", 1),
        ("GLOBAL_POSITION_INT", 10),
        ("LOCAL_POSITION_NED", 10),
        ("ATTITUDE", 10),
        ("GPS_RAW_INT", 5),
        ("MISSION_CURRENT", 1),
        ("POSITION_TARGET_LOCAL_NED", 10),
    ]:
        assert abs(counts.get(name, 0) - 2 * hz) <= 1, (name, counts.get(name))


def test_sys_status_health_and_battery(sim: Sim) -> None:
    st = sim.wait("SYS_STATUS")
    for bit in (1, 2, 4, 32):
        assert st.onboard_control_sensors_health & bit
    assert st.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert st.battery_remaining == 100 and 16000 <= st.voltage_battery <= 16900
    bs = sim.wait("BATTERY_STATUS")
    assert bs.voltages[0] > 16000 and bs.voltages[1] == 65535
    es = sim.wait("EXTENDED_SYS_STATE")
    assert es.landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_position_matches_geodesy_and_start(sim: Sim) -> None:
    from sitl.model.geodesy import ned_to_geodetic

    gp = sim.wait("GLOBAL_POSITION_INT")
    lat, lon, _alt = ned_to_geodetic(
        sim.ap.position_ned_m[0], sim.ap.position_ned_m[1], 0.0, sim.scenario.area.home
    )
    assert abs(gp.lat / 1e7 - lat) < 1e-6 and abs(gp.lon / 1e7 - lon) < 1e-6
    assert gp.relative_alt == 0
    lp = sim.wait("LOCAL_POSITION_NED")
    assert abs(lp.x) < 1e-6 and abs(lp.y) < 1e-6 and abs(lp.z) < 1e-6


def test_gps_noise_is_configurable(make_sim) -> None:
    noisy = make_sim(gps_noise_m=3.0)
    lats = [noisy.wait("GPS_RAW_INT").lat for _ in range(10)]
    assert len(set(lats)) > 3
    quiet = make_sim(gps_noise_m=0.0)
    q = {quiet.wait("GPS_RAW_INT").lat for _ in range(5)}
    assert len(q) == 1
    assert quiet.wait("GPS_RAW_INT").fix_type == M.GPS_FIX_TYPE_3D_FIX


def test_autopilot_version_on_request_message_and_legacy(sim: Sim) -> None:
    ack = sim.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    av = sim.wait("AUTOPILOT_VERSION")
    for cap in (
        M.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
        M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        M.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    ):
        assert av.capabilities & cap
    assert av.flight_sw_version >> 24 == 1
    ack = sim.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    sim.wait("AUTOPILOT_VERSION")


def test_request_message_home_and_unsupported(sim: Sim) -> None:
    assert sim.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == 0
    home = sim.wait("HOME_POSITION")
    assert abs(home.x) < 1e-6 and abs(home.z) < 1e-6
    ack = sim.command(M.MAV_CMD_REQUEST_MESSAGE, 397)  # COMPONENT_INFORMATION
    assert ack.result == M.MAV_RESULT_UNSUPPORTED
    assert sim.command(M.MAV_CMD_REQUEST_MESSAGE, math.nan).result == M.MAV_RESULT_DENIED


def test_set_message_interval_change_off_default(sim: Sim) -> None:
    gpi = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    assert sim.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, gpi, 500_000).result == 0
    sim.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, gpi)
    iv = sim.wait("MESSAGE_INTERVAL", lambda m: m.message_id == gpi)
    assert iv.interval_us == 500_000

    def count(name: str, seconds: float) -> int:
        sim.clear()
        sim.step(seconds)
        sim.drain()
        return sum(1 for m in sim.msgs if m.get_type() == name)

    assert abs(count("GLOBAL_POSITION_INT", 4.0) - 8) <= 1
    assert sim.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, gpi, -1).result == 0
    assert count("GLOBAL_POSITION_INT", 2.0) == 0
    assert sim.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, gpi, 0).result == 0
    assert abs(count("GLOBAL_POSITION_INT", 2.0) - 20) <= 1
    # a message the vehicle cannot produce
    assert sim.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 12345, 100000).result == 2
    # EXTENDED_SYS_STATE at 1 Hz, as MAVSDK's Action plugin asks on connect
    ess = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
    assert sim.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, ess, 1e6).result == 0


def test_battery_drains_with_propulsion_power(sim: Sim) -> None:
    sim.fly_to_altitude(5.0)
    used = sim.ap.battery_capacity_wh - sim.ap.battery_wh
    assert used > 0
    sim.step(10.0)
    used2 = sim.ap.battery_capacity_wh - sim.ap.battery_wh
    from sitl.model.vehicle import propulsion_power_w

    hover = float(propulsion_power_w(0.0, sim.scenario.fleet.propulsion))
    assert abs((used2 - used) - hover * 10.0 / 3600.0) < 0.01
    sim.clear()
    bs = sim.wait("BATTERY_STATUS")
    assert bs.current_battery > 0 and bs.energy_consumed > 0


def test_timesync_answered(sim: Sim) -> None:
    sim.mav.timesync_send(0, 123456789)
    ts = sim.wait("TIMESYNC")
    assert ts.ts1 == 123456789 and ts.tc1 > 0


def test_each_vehicle_of_a_fleet_is_its_own_system() -> None:
    s = Sim(make_scenario(count=3))
    try:
        assert [ap.sysid for ap in s.fleet.autopilots] == [1, 2, 3]
        starts = {ap.origin_ned_m for ap in s.fleet.autopilots}
        assert len(starts) == 3
    finally:
        s.close()
