"""Commands, parameters and missions against the SITL vehicle over loopback UDP."""

from __future__ import annotations

import math
import statistics
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.commands import CommandClient, CommandStatus
from autopilot_bridge.errors import CommandError, CommandTimeout, MissionError, ParameterError
from autopilot_bridge.missions import MissionItem
from autopilot_bridge.params import read_param
from mavproto.px4_modes import Px4Mode
from tests.harness.bridge import LockstepSim, RealtimeSim

pytestmark = pytest.mark.timeout(60)
M = mavlink


def test_arm_takeoff_hold_land(sim: LockstepSim) -> None:
    v = sim.connect()
    assert v.arm().accepted and sim.ap.armed
    assert v.takeoff(8.0).accepted
    assert v.wait_until(lambda: v.state.in_air and v.state.mode is Px4Mode.AUTO_LOITER, 30)
    assert abs(sim.ap.height_m - 8.0) < 0.3
    v.conn.spin_for(1.1)  # EXTENDED_SYS_STATE comes at 1 Hz
    assert v.state.armed and v.state.landed_state_name == "IN_AIR"
    assert v.land().accepted
    assert v.wait_until(lambda: not v.state.armed, 40)  # PX4: disarm after touchdown
    assert v.state.landed_state_name == "ON_GROUND"


def test_denied_and_unsupported_commands_raise_clear_errors(sim: LockstepSim) -> None:
    v = sim.connect()
    with pytest.raises(CommandError, match=r"DO_SET_MODE \(176\): MAV_RESULT_DENIED") as exc:
        v.set_mode(Px4Mode.MANUAL)  # no RC in the SITL
    assert exc.value.result == M.MAV_RESULT_DENIED
    with pytest.raises(CommandError, match="does not know this command"):
        v.command(M.MAV_CMD_DO_SET_SERVO, 1, 1500)
    with pytest.raises(CommandError, match="TEMPORARILY_REJECTED"):
        v.set_mode(Px4Mode.OFFBOARD)  # no setpoint stream


def test_command_int_reposition(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fly(v, 10.0)
    home = v.state.home
    assert home is not None
    lat = home.lat_deg + math.degrees(30.0 / 6_378_137.0)
    out = v.commands.int_(
        M.MAV_CMD_DO_REPOSITION,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        -1,
        0,
        0,
        math.nan,
        round(lat * 1e7),
        round(home.lon_deg * 1e7),
        10.0,
    )
    assert out.accepted
    assert v.wait_until(lambda: abs(sim.truth_local()[0] - 30.0) < 0.5, 30)


def test_lost_command_is_retransmitted_with_confirmation(sim: LockstepSim) -> None:
    v = sim.connect()
    ep = sim.fleet.endpoints[0]
    seen: list[int] = []
    handle = ep.handle

    def lossy(msg, link, addr):
        if msg.get_type() == "COMMAND_LONG":
            seen.append(msg.confirmation)
            if len(seen) <= 2:
                return None  # the first two copies are lost
        return handle(msg, link, addr)

    ep.handle = lossy
    out = v.arm()
    assert out.accepted and out.attempts == 3 and seen == [0, 1, 2]


def test_vehicle_that_never_answers_times_out(sim: LockstepSim) -> None:
    v = sim.connect()
    ep = sim.fleet.endpoints[0]
    ep._dispatch["COMMAND_LONG"] = lambda msg: None
    t0 = sim.fleet.time_s
    with pytest.raises(
        CommandTimeout, match=r"COMPONENT_ARM_DISARM \(400\): no answer .* 4 attempts"
    ):
        v.arm()
    assert 1.9 < sim.fleet.time_s - t0 < 2.2  # 4 x 0.5 s


def test_offboard_switch_in_progress_is_followed_to_the_end(sim: LockstepSim) -> None:
    """The SITL answers IN_PROGRESS while the stream is young; we wait for the final ACK."""
    v = sim.connect()
    session = v.offboard(warmup_s=0.1)
    session.set_position(0.0, 0.0, -3.0)
    session.start()
    assert sim.ap.mode.name == "OFFBOARD" and session.mode_rejections == 0
    out = session.switch_outcome
    assert out is not None and out.in_progress_reports == 1 and out.accepted and out.attempts == 1


def test_offboard_switch_outlasts_a_vehicle_that_answers_late(sim: LockstepSim) -> None:
    """A vehicle behind our clock (a loaded SITL at a speed-up) may not answer DO_SET_MODE
    within one command's wait: start() sends it again until its own deadline."""
    v = sim.connect()
    ep = sim.fleet.endpoints[0]
    handle = ep.handle
    dropped: list[int] = []

    def late(msg, link, addr):
        if msg.get_type() == "COMMAND_LONG" and msg.command == M.MAV_CMD_DO_SET_MODE:
            if len(dropped) < 4:  # the whole first transaction: 1 + 3 retransmissions
                dropped.append(msg.confirmation)
                return None
        return handle(msg, link, addr)

    ep.handle = late
    session = v.offboard(warmup_s=0.1)
    session.set_position(0.0, 0.0, -3.0)
    session.start()
    assert dropped == [0, 1, 2, 3] and session.mode_timeouts == 1
    assert sim.ap.mode.name == "OFFBOARD"
    out = session.switch_outcome
    assert out is not None and out.accepted


def test_offboard_start_gives_up_on_a_silent_vehicle_at_its_deadline(sim: LockstepSim) -> None:
    v = sim.connect()
    ep = sim.fleet.endpoints[0]
    handle = ep.handle
    ep.handle = lambda msg, link, addr: (
        None
        if msg.get_type() == "COMMAND_LONG" and msg.command == M.MAV_CMD_DO_SET_MODE
        else handle(msg, link, addr)
    )
    session = v.offboard(warmup_s=0.1, start_timeout_s=3.0)
    session.set_position(0.0, 0.0, -3.0)
    t0 = sim.fleet.time_s
    with pytest.raises(CommandTimeout, match=r"DO_SET_MODE \(176\): no answer .* 4 attempts"):
        session.start()
    # two whole transactions of 4 x 0.5 s: the second starts before the 3 s deadline
    assert session.mode_timeouts == 1 and 4.0 < sim.fleet.time_s - t0 < 4.5
    assert sim.ap.mode.name != "OFFBOARD"


def test_read_parameters_and_limits(sim: LockstepSim) -> None:
    v = sim.connect()
    lim = v.velocity_limits()
    assert (lim.xy_max_m_s, lim.up_max_m_s, lim.down_max_m_s) == (25.0, 3.0, 1.5)
    assert v.read_param("COM_OBL_RC_ACT") == 3.0  # INT32, bytewise
    t0 = sim.fleet.time_s
    with pytest.raises(ParameterError, match="NO_SUCH_PARAM of system 1: no PARAM_VALUE"):
        read_param(v.conn, "NO_SUCH_PARAM")
    assert sim.fleet.time_s - t0 < 3.0


def test_mission_upload_download_clear(sim: LockstepSim) -> None:
    v = sim.connect()
    home = v.state.home
    assert home is not None
    items = [
        MissionItem.waypoint(home.lat_deg + 1e-4 * k, home.lon_deg, 10.0 + k) for k in range(4)
    ]
    v.missions.upload(items)
    assert len(sim.ap.mission.items) == 4
    down = v.missions.download()
    assert [(it.x, it.y, it.z) for it in down] == [(it.x, it.y, it.z) for it in items]
    v.missions.clear()
    assert sim.ap.mission.items == [] and v.missions.download() == []


def test_mission_refused_by_the_vehicle(sim: LockstepSim) -> None:
    v = sim.connect()
    bad = MissionItem(M.MAV_CMD_NAV_WAYPOINT, frame=M.MAV_FRAME_LOCAL_NED, z=10.0)
    with pytest.raises(
        MissionError, match="mission upload: the vehicle answered MAV_MISSION_UNSUPPORTED_FRAME"
    ):
        v.missions.upload([bad])


def test_mission_to_silent_vehicle_fails_in_bounded_time(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fleet.endpoints[0]._dispatch["MISSION_COUNT"] = lambda msg: None
    t0 = sim.fleet.time_s
    with pytest.raises(MissionError, match="no MISSION_REQUEST_INT for item 0 after 5 retries"):
        v.missions.upload([MissionItem.waypoint(47.0, 8.0, 10.0)])
    assert sim.fleet.time_s - t0 == pytest.approx(9.0, abs=0.1)  # 6 x 1500 ms


@pytest.mark.realtime
def test_command_round_trip_in_real_time(realtime_sim: RealtimeSim) -> None:
    """Real sockets, real time: every COMMAND_LONG is answered and accepted. How many needed a
    retransmission depends on the scheduler (a loaded CI machine can stall a thread past the
    client's timeout), so it is printed with the latencies, not asserted; the performance
    target is benchmarks/sitl_command_rtt.py's."""
    v = realtime_sim.connect()
    client = CommandClient(v.conn)
    times: list[float] = []
    attempts: list[int] = []
    for _ in range(40):
        t0 = time.perf_counter()
        out = client.send(
            client.request_long(
                M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS, 1e6
            )
        )
        times.append(time.perf_counter() - t0)
        attempts.append(out.attempts)
        assert out.status is CommandStatus.DONE and out.accepted
    med, worst = statistics.median(times), max(times)
    print(
        f"command round trip: median {med * 1e3:.2f} ms, max {worst * 1e3:.2f} ms, "
        f"{sum(a > 1 for a in attempts)} of {len(attempts)} retransmitted"
    )


def test_command_int_in_an_unsupported_frame(sim: LockstepSim) -> None:
    v = sim.connect()
    with pytest.raises(CommandError, match="COMMAND_UNSUPPORTED_MAV_FRAME: the frame is not"):
        v.commands.int_(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_LOCAL_NED, -1)
