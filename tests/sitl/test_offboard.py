"""Offboard: stream rule, type_mask bit by bit, frames, NaN/Inf, clamping, failsafe on a gap."""

from __future__ import annotations

import math

import pytest

from tests.harness.sitl import M, Sim

pytestmark = [pytest.mark.conformance, pytest.mark.timeout(60)]
VEL = 0b0000_1101_1100_0111  # 3527: velocity only (yaw and yaw rate ignored)
POS = 0b0000_1101_1111_1000  # 3576: position only
POS_VEL = 0b0000_1101_1100_0000  # position + velocity feed-forward
VEL_YAW = 2503
POS_YAW = 2552


def send_sp(
    sim: Sim,
    mask: int,
    frame: int = M.MAV_FRAME_LOCAL_NED,
    x: float = 0.0,
    y: float = 0.0,
    z: float = 0.0,
    vx: float = 0.0,
    vy: float = 0.0,
    vz: float = 0.0,
    yaw: float = 0.0,
    yaw_rate: float = 0.0,
) -> None:
    sim.mav.set_position_target_local_ned_send(
        0, 1, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0, yaw, yaw_rate
    )


def stream(sim: Sim, seconds: float, rate: float = 20.0, **kw: float) -> None:
    for _ in range(round(seconds * rate)):
        send_sp(sim, **kw)  # type: ignore[arg-type]
        sim.step(1.0 / rate)
        sim.drain()


def enter_offboard(sim: Sim, **kw: float) -> None:
    stream(sim, 1.2, **kw)
    ack = sim.set_mode(6)
    assert ack.result == 0, ack
    assert sim.ap.mode.name == "OFFBOARD"


@pytest.fixture
def flying(sim: Sim) -> Sim:
    sim.fly_to_altitude(10.0)
    return sim


def test_offboard_refused_without_stream(sim: Sim) -> None:
    ack = sim.set_mode(6)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert sim.ap.mode.name != "OFFBOARD"
    assert any("Offboard" in t for t in sim.texts())


def test_offboard_refused_with_slow_stream(sim: Sim) -> None:
    stream(sim, 3.0, rate=1.0, mask=VEL)  # 1 Hz: below PX4's 2 Hz
    assert sim.set_mode(6).result == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_offboard_in_progress_then_accepted_for_young_stream(sim: Sim) -> None:
    send_sp(sim, VEL)
    sim.step(0.05)
    sim.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
    first = sim.wait("COMMAND_ACK", lambda m: m.command == 176, 1.0, step_s=0.01)
    assert first.result == M.MAV_RESULT_IN_PROGRESS
    stream(sim, 1.2, mask=VEL)
    finals = [m for m in sim.msgs if m.get_type() == "COMMAND_ACK" and m.command == 176]
    assert finals[-1].result == M.MAV_RESULT_ACCEPTED
    assert sim.ap.mode.name == "OFFBOARD"


def test_offboard_arm_and_takeoff_purely_in_offboard(sim: Sim) -> None:
    enter_offboard(sim, mask=POS, x=0, y=0, z=-5)
    assert sim.arm().result == 0
    stream(sim, 12.0, mask=POS, x=0, y=0, z=-5)
    assert sim.ap.armed and abs(sim.ap.height_m - 5.0) < 0.3


@pytest.mark.parametrize(
    ("vx", "vy", "vz"), [(3.0, 0.0, 0.0), (0.0, -4.0, 0.0), (2.0, 2.0, -1.0), (0.0, 0.0, 1.0)]
)
def test_velocity_only_reaches_commanded_velocity(
    flying: Sim, vx: float, vy: float, vz: float
) -> None:
    enter_offboard(flying, mask=VEL, vx=vx, vy=vy, vz=vz)
    stream(flying, 3.0, mask=VEL, vx=vx, vy=vy, vz=vz)
    v = flying.ap.velocity_ned_m_s
    assert abs(v[0] - vx) < 0.05 and abs(v[1] - vy) < 0.05 and abs(v[2] - vz) < 0.05
    flying.clear()
    pt = flying.wait("POSITION_TARGET_LOCAL_NED")
    assert pt.type_mask & 0b111 == 0b111  # no position on any axis
    assert abs(pt.vx - vx) < 1e-3 and abs(pt.vy - vy) < 1e-3


def test_position_only_reaches_position(flying: Sim) -> None:
    enter_offboard(flying, mask=POS, x=20, y=-15, z=-12)
    stream(flying, 20.0, mask=POS, x=20, y=-15, z=-12)
    x, y, z = flying.local_pos()
    assert math.dist((x, y, z), (20, -15, -12)) < 0.3
    flying.clear()
    pt = flying.wait("POSITION_TARGET_LOCAL_NED")
    assert pt.type_mask & 0b111 == 0 and abs(pt.x - 20) < 1e-3


def test_position_with_velocity_feed_forward(flying: Sim) -> None:
    # Track a moving target x(t) = x0 + 2 t with the matching feed-forward: no lag error.
    x0 = flying.local_pos()[0]
    enter_offboard(flying, mask=POS_VEL, x=x0, y=0, z=-10, vx=0)
    t0 = flying.fleet.time_s
    for _ in range(200):
        t = flying.fleet.time_s - t0
        send_sp(flying, POS_VEL, x=x0 + 2.0 * t, y=0, z=-10, vx=2.0)
        flying.step(0.05)
    t = flying.fleet.time_s - t0
    x = flying.local_pos()[0]
    assert abs(x - (x0 + 2.0 * t)) < 0.2
    assert abs(flying.ap.velocity_ned_m_s[0] - 2.0) < 0.05


def test_yaw_and_yaw_rate_bits(flying: Sim) -> None:
    enter_offboard(flying, mask=VEL_YAW, yaw=math.radians(90))
    stream(flying, 4.0, mask=VEL_YAW, yaw=math.radians(90))
    assert abs(flying.ap.yaw_rad - math.radians(90)) < 0.02
    flying.clear()
    att = flying.wait("ATTITUDE")
    assert abs(att.yaw - math.radians(90)) < 0.05
    rate_mask = VEL & ~2048 | 1024  # yaw ignored, yaw rate used
    stream(flying, 1.0, mask=rate_mask, yaw_rate=math.radians(-20))
    assert abs(flying.ap.yaw_rad - math.radians(70)) < 0.05
    # both ignored: yaw holds
    stream(flying, 1.0, mask=VEL)
    y = flying.ap.yaw_rad
    stream(flying, 1.0, mask=VEL)
    assert abs(flying.ap.yaw_rad - y) < 1e-9


def test_body_ned_velocity_is_rotated_by_yaw(flying: Sim) -> None:
    enter_offboard(flying, mask=VEL_YAW, yaw=math.radians(90))
    stream(flying, 4.0, mask=VEL_YAW, yaw=math.radians(90))
    stream(flying, 3.0, mask=VEL_YAW, frame=M.MAV_FRAME_BODY_NED, vx=2.0, yaw=math.radians(90))
    v = flying.ap.velocity_ned_m_s
    assert abs(v[0]) < 0.1 and abs(v[1] - 2.0) < 0.1  # forward = east at yaw 90 deg


def test_offset_frames(flying: Sim) -> None:
    start = flying.local_pos()
    enter_offboard(flying, mask=POS, x=start[0], y=start[1], z=-10)
    send_sp(flying, POS, frame=M.MAV_FRAME_LOCAL_OFFSET_NED, x=5, y=0, z=0)
    flying.step(0.02)
    tgt = flying.ap.setpoint.position_ned_m
    for _ in range(200):  # keep the stream alive with the same absolute target
        flying.mav.set_position_target_local_ned_send(
            0,
            1,
            1,
            M.MAV_FRAME_LOCAL_NED,
            POS,
            tgt[0] - flying.ap.origin_ned_m[0],
            tgt[1] - flying.ap.origin_ned_m[1],
            tgt[2],
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        )
        flying.step(0.05)
    x, y, _ = flying.local_pos()
    assert abs(x - (start[0] + 5)) < 0.3 and abs(y - start[1]) < 0.3
    yaw = flying.ap.yaw_rad
    send_sp(flying, POS, frame=M.MAV_FRAME_BODY_OFFSET_NED, x=4, y=0, z=0)
    flying.step(0.02)
    sp = flying.ap.setpoint.position_ned_m
    p = flying.ap.position_ned_m
    assert abs((sp[0] - p[0]) - 4 * math.cos(yaw)) < 0.1
    assert abs((sp[1] - p[1]) - 4 * math.sin(yaw)) < 0.1


def test_global_int_setpoint(flying: Sim) -> None:
    from sitl.model.geodesy import ned_to_geodetic

    enter_offboard(flying, mask=POS, x=flying.local_pos()[0], y=flying.local_pos()[1], z=-10)
    n, e = flying.ap.position_ned_m[0] + 15, flying.ap.position_ned_m[1] + 10
    lat, lon, _ = ned_to_geodetic(n, e, 0, flying.scenario.area.home)
    for _ in range(400):
        flying.mav.set_position_target_global_int_send(
            0,
            1,
            1,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            POS,
            round(lat * 1e7),
            round(lon * 1e7),
            14.0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        )
        flying.step(0.05)
    assert math.hypot(flying.ap.position_ned_m[0] - n, flying.ap.position_ned_m[1] - e) < 0.3
    assert abs(flying.ap.height_m - 14.0) < 0.3


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_setpoints_rejected_not_applied(flying: Sim, bad: float) -> None:
    enter_offboard(flying, mask=VEL, vx=1.0)
    before = flying.ap.setpoint
    rejected = flying.ep.status.rejected_setpoints
    send_sp(flying, VEL, vx=bad)
    send_sp(flying, POS, x=1, y=bad, z=-10)
    flying.step(0.05)
    assert flying.ap.setpoint is before
    assert flying.ep.status.rejected_setpoints == rejected + 2
    assert any(
        "rejected" in t
        for t in flying.texts() + [m.text for m in flying.drain() if m.get_type() == "STATUSTEXT"]
    )
    # NaN in a field the mask ignores is fine
    send_sp(flying, VEL, x=math.nan, y=math.nan, z=math.nan, vx=1.5)
    flying.step(0.05)
    assert flying.ap.setpoint is not before and flying.ap.setpoint.velocity_ned_m_s[0] == 1.5


def test_unsupported_frame_and_accel_only_reported(flying: Sim) -> None:
    n = flying.ep.status.rejected_setpoints
    send_sp(flying, VEL, frame=M.MAV_FRAME_GLOBAL, vx=1)
    send_sp(flying, 0b1101_0011_1111, vx=1)  # acceleration only
    flying.step(0.05)
    assert flying.ep.status.rejected_setpoints == n + 2


def test_over_limit_velocity_clamped_and_reported(flying: Sim) -> None:
    flying.set_param("MPC_XY_VEL_MAX", 8.0)
    enter_offboard(flying, mask=VEL, vx=1000.0)
    stream(flying, 6.0, mask=VEL, vx=1000.0, vz=-50)
    v = flying.ap.velocity_ned_m_s
    assert abs(math.hypot(v[0], v[1]) - 8.0) < 0.05
    assert flying.ep.status.clamped_setpoints > 0
    assert any("clamped" in t for t in flying.texts())
    flying.clear()
    st = flying.wait("SYS_STATUS")
    assert st.errors_count3 > 0  # clamped setpoints


def test_offboard_loss_failsafe_hold_then_return(flying: Sim) -> None:
    flying.set_param("RTL_RETURN_ALT", 10.0)
    enter_offboard(flying, mask=POS, x=10, y=0, z=-10)
    stream(flying, 5.0, mask=POS, x=10, y=0, z=-10)
    t_last = flying.fleet.time_s
    flying.until(lambda: flying.ap.mode.name == "AUTO_LOITER", 2.0, step_s=0.01)
    assert 0.9 <= flying.fleet.time_s - t_last <= 1.1  # COM_OF_LOSS_T
    flying.clear()
    hb = flying.wait("HEARTBEAT")
    assert hb.system_status == M.MAV_STATE_CRITICAL
    flying.until(lambda: flying.ap.mode.name == "AUTO_RTL", 6.0, step_s=0.05)
    assert 4.9 <= flying.fleet.time_s - t_last - 1.0 <= 5.2  # COM_FAIL_ACT_T
    flying.until(lambda: not flying.ap.armed, 60)
    assert (
        math.hypot(*(flying.ap.position_ned_m[i] - flying.ap.home_ned_m[i] for i in range(2))) < 1.0
    )


def test_offboard_resumes_when_stream_returns_during_hold(flying: Sim) -> None:
    enter_offboard(flying, mask=VEL)
    flying.step(1.5)
    assert flying.ap.mode.name == "AUTO_LOITER"
    stream(flying, 0.5, mask=VEL, vx=1.0)
    assert flying.ap.mode.name == "OFFBOARD"


def test_offboard_loss_action_land(flying: Sim) -> None:
    flying.set_param("COM_OBL_RC_ACT", 4, M.MAV_PARAM_TYPE_INT32)
    flying.set_param("COM_FAIL_ACT_T", 0.5)
    enter_offboard(flying, mask=VEL)
    flying.step(2.0)
    assert flying.ap.mode.name == "AUTO_LAND"


def test_timeouts_follow_com_of_loss_t(flying: Sim) -> None:
    flying.set_param("COM_OF_LOSS_T", 3.0)
    enter_offboard(flying, mask=VEL)
    flying.step(2.5)
    assert flying.ap.mode.name == "OFFBOARD"
    flying.step(1.0)
    assert flying.ap.mode.name == "AUTO_LOITER"
