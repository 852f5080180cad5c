"""More conformance: legacy forms, pause/continue, plan replacement in flight, scaled timeouts."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable

import pytest
from pymavlink import mavutil

from sitl.fleet import Fleet
from tests.harness.sitl import M, Sim, make_scenario, square, upload

pytestmark = [pytest.mark.conformance, pytest.mark.timeout(60)]


def test_legacy_set_mode_message_is_acked(sim: Sim) -> None:
    sim.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (3 << 16))
    ack = sim.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack.result == M.MAV_RESULT_ACCEPTED and sim.ap.mode.name == "POSCTL"
    sim.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (1 << 16))  # MANUAL
    ack = sim.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack.result == M.MAV_RESULT_DENIED and sim.ap.mode.name == "POSCTL"


def test_get_home_position_legacy(sim: Sim) -> None:
    assert sim.command(M.MAV_CMD_GET_HOME_POSITION).result == M.MAV_RESULT_ACCEPTED
    assert sim.wait("HOME_POSITION")


def test_legacy_float_mission_items_accepted(sim: Sim) -> None:
    from sitl.model.geodesy import ned_to_geodetic

    lat, lon, _ = ned_to_geodetic(20, 30, 0, sim.scenario.area.home)
    sim.mav.mission_count_send(1, 1, 1, 0)
    req = sim.wait("MISSION_REQUEST_INT")
    sim.mav.mission_item_send(
        1,
        1,
        req.seq,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        16,
        0,
        1,
        0,
        0,
        0,
        math.nan,
        lat,
        lon,
        15.0,
        0,
    )
    assert sim.wait("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    sim.mav.mission_request_send(1, 1, 0, 0)
    item = sim.wait("MISSION_ITEM")
    assert abs(item.x - lat) < 1e-5 and abs(item.z - 15.0) < 1e-6


def test_pause_continue_and_replace_plan_in_flight(sim: Sim) -> None:
    upload(sim, square(sim, 40.0, 10.0))
    sim.arm()
    assert sim.command(M.MAV_CMD_MISSION_START, 0, 0).result == 0
    sim.until(lambda: sim.ap.mission.current >= 1, 60)
    assert sim.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 0).result == 0
    assert sim.ap.mode.name == "AUTO_LOITER"
    assert sim.ap.mission.state == M.MISSION_STATE_PAUSED
    sim.step(3.0)
    speed = math.hypot(*sim.ap.velocity_ned_m_s[:2])
    assert speed < 0.2  # holding
    assert sim.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 1).result == 0
    assert sim.ap.mode.name == "AUTO_MISSION"
    # a new plan uploaded in flight replaces the old one once fully accepted
    assert upload(sim, square(sim, 10.0, 12.0)).type == 0
    assert len(sim.ap.mission.items) == 4 and sim.ap.mission.current == 0
    sim.until(lambda: sim.ap.mission.state == M.MISSION_STATE_COMPLETE, 90)
    assert abs(sim.ap.height_m - 12.0) < 0.5


def test_repeated_command_during_in_progress_is_temporarily_rejected(sim: Sim) -> None:
    sim.mav.set_position_target_local_ned_send(0, 1, 1, 1, 3527, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    sim.step(0.02)
    sim.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
    sim.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
    first = sim.wait("COMMAND_ACK", lambda m: m.command == 176)
    second = sim.wait("COMMAND_ACK", lambda m: m.command == 176)
    assert first.result == M.MAV_RESULT_IN_PROGRESS
    assert second.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    # no more setpoints: the pending switch fails with a final ACK
    final = sim.wait("COMMAND_ACK", lambda m: m.command == 176, timeout_s=3.0)
    assert final.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert sim.ap.mode.name == "AUTO_LOITER"


@pytest.mark.realtime
def test_offboard_loss_timeout_scales_with_speedup(realtime) -> None:
    """At 10x, a vehicle whose setpoints stop leaves OFFBOARD COM_OF_LOSS_T = 1 s of simulated
    time after the last one (a 1 s wall timeout would be 10 simulated s): the mode and the
    last setpoint's time are sampled in the fleet's thread at every physics step, so the
    check holds at the physics step whatever the scheduler did to the client."""
    speedup = 10.0
    sc = make_scenario()
    dt = 1.0 / sc.time.physics_hz
    samples: list[tuple[float, str, float]] = []

    def sample(fleet: Fleet) -> None:
        ap = fleet.autopilots[0]
        samples.append((fleet.time_s, ap.mode.name, ap.setpoint_time_s))

    rt = realtime(sc, speedup, on_tick=sample)
    ap = rt.fleet.autopilots[0]
    loss_s = ap.p("COM_OF_LOSS_T")
    c = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{rt.api_port}", source_system=255, dialect="common"
    )
    try:
        assert c.recv_match(type="HEARTBEAT", blocking=True, timeout=5)

        def sp() -> None:
            c.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 3576, 0, 0, -3, 0, 0, 0, 0, 0, 0, 0, 0
            )

        def stream(wall_s: float, until: Callable[[], bool] = lambda: False) -> None:
            t_end = time.monotonic() + wall_s
            while time.monotonic() < t_end and not until():
                sp()
                time.sleep(0.01)  # the stream's own pace: 100 Hz wall, 10 Hz simulated

        stream(0.3)  # 3 simulated seconds of setpoints before asking for OFFBOARD
        t_ask = time.monotonic() + 10.0
        while not (ap.mode.name == "OFFBOARD" and ap.armed):
            assert time.monotonic() < t_ask, "never armed in OFFBOARD"
            c.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
            c.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            stream(0.5, lambda: ap.mode.name == "OFFBOARD" and ap.armed)
        stream(0.5)
        t_wait = time.monotonic() + 10.0  # the setpoints stop here
        while samples[-1][1] == "OFFBOARD":  # as sampled after a step, not in mid-step
            assert time.monotonic() < t_wait, "still in OFFBOARD without setpoints"
            c.recv_match(blocking=True, timeout=0.05)
        seen = list(samples)
    finally:
        c.close()
    assert seen[-1][1] == "AUTO_LOITER"
    losses = [
        (t, t - sp_t)
        for (_, was, _), (t, now, sp_t) in itertools.pairwise(seen)
        if was == "OFFBOARD" and now != "OFFBOARD"
    ]
    assert losses, "no OFFBOARD exit was sampled"
    # every exit: one loss timeout of simulated time after the last setpoint, give or take the
    # physics steps: the step that decides runs on the time of the step before, and the first
    # one strictly past the timeout (float sums of steps) may be the next
    for t, gap in losses:
        assert loss_s < gap <= loss_s + 2 * dt + 1e-9, (t, gap)


def test_jump_loop_without_navigation_does_not_hang(sim: Sim) -> None:
    from tests.harness.sitl import do_item

    items = [do_item(0, M.MAV_CMD_DO_CHANGE_SPEED, 1, 5.0), do_item(1, M.MAV_CMD_DO_JUMP, 0, -1)]
    assert upload(sim, items).type == M.MAV_MISSION_ACCEPTED
    sim.fly_to_altitude(5.0)
    assert sim.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    sim.step(0.5)
    assert sim.ap.mode.name == "AUTO_LOITER" and sim.ap.in_air
    assert any("loops" in t for t in sim.texts())


def test_many_waypoints_at_one_spot_one_per_step(sim: Sim) -> None:
    from tests.harness.sitl import wp_item

    o = sim.ap.origin_ned_m
    items = [wp_item(sim, i, o[0], o[1], 5.0) for i in range(1500)]
    assert upload(sim, items).type == M.MAV_MISSION_ACCEPTED
    sim.fly_to_altitude(5.0)
    assert sim.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    sim.until(lambda: sim.ap.mission.state == M.MISSION_STATE_COMPLETE, 60)
    assert sim.ep.status.handler_errors == 0 and sim.ap.in_air


def test_qgc_like_connect_sequence(sim: Sim) -> None:
    """What QGroundControl asks at connect (MAVLINK.md): version, component info, params,
    every mission type."""
    sim.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert sim.wait("AUTOPILOT_VERSION").capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert sim.command(M.MAV_CMD_REQUEST_MESSAGE, 397).result == M.MAV_RESULT_UNSUPPORTED
    sim.clear()
    sim.mav.param_request_list_send(1, 1)
    sim.step(0.2)
    pvs = {m.param_id for m in sim.drain() if m.get_type() == "PARAM_VALUE"}
    assert len(pvs) == len(sim.ep.params)
    for mtype in (0, 1, 2):
        sim.mav.mission_request_list_send(1, 1, mtype)
        assert sim.wait("MISSION_COUNT", lambda m, t=mtype: m.mission_type == t).count == 0
    sim.mav.mission_request_list_send(1, 1, 7)  # no such mission type
    assert sim.wait("MISSION_ACK").type == M.MAV_MISSION_UNSUPPORTED
