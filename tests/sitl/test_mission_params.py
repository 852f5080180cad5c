"""Mission protocol (upload/download/clear/set current, flown by the vehicle) and parameters."""

from __future__ import annotations

import itertools
import math

import pytest

from tests.harness.sitl import M, Sim, do_item, square, upload, wp_item

pytestmark = [pytest.mark.conformance, pytest.mark.timeout(90)]


def download(sim: Sim, mission_type: int = 0) -> list:
    sim.mav.mission_request_list_send(1, 1, mission_type)
    count = sim.wait("MISSION_COUNT", lambda m: m.mission_type == mission_type).count
    got = []
    for seq in range(count):
        sim.mav.mission_request_int_send(1, 1, seq, mission_type)
        got.append(sim.wait("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s))
    sim.mav.mission_ack_send(1, 1, 0, mission_type)
    return got


def test_every_mission_type_answers_count_zero(sim: Sim) -> None:
    for mtype in (0, 1, 2):
        sim.mav.mission_request_list_send(1, 1, mtype)
        c = sim.wait("MISSION_COUNT", lambda m, t=mtype: m.mission_type == t)
        assert c.count == 0


def test_upload_download_round_trip(sim: Sim) -> None:
    items = square(sim)
    items.insert(2, do_item(2, M.MAV_CMD_DO_CHANGE_SPEED, 1, 8.0))
    items = [(*it[:2], i, *it[3:]) for i, it in enumerate(items)]
    ack = upload(sim, items)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    got = download(sim)
    assert len(got) == len(items)
    for it, g in zip(items, got, strict=True):
        assert (g.seq, g.frame, g.command, g.x, g.y) == (it[2], it[3], it[4], it[11], it[12])
        assert abs(g.z - it[13]) < 1e-6
    mc = sim.wait("MISSION_CURRENT")
    assert mc.total == len(items) and mc.mission_state == M.MISSION_STATE_NOT_STARTED


def test_fence_and_rally_plans_stored(sim: Sim) -> None:
    items = [wp_item(sim, 0, 10, 10, 0, command=M.MAV_CMD_NAV_RALLY_POINT, mission_type=2)]
    assert upload(sim, items, 2).type == M.MAV_MISSION_ACCEPTED
    assert len(download(sim, 2)) == 1
    assert download(sim, 0) == []


def test_bad_plans_refused_old_plan_kept(sim: Sim) -> None:
    good = square(sim)
    assert upload(sim, good).type == 0
    bad_cmd = [wp_item(sim, 0, 5, 5, 10, command=31000)]
    assert upload(sim, bad_cmd).type == M.MAV_MISSION_UNSUPPORTED
    bad_frame = [wp_item(sim, 0, 5, 5, 10, frame=M.MAV_FRAME_BODY_FRD)]
    assert upload(sim, bad_frame).type == M.MAV_MISSION_UNSUPPORTED_FRAME
    bad_jump = [*good[:3], do_item(3, M.MAV_CMD_DO_JUMP, 99, 1)]
    assert upload(sim, bad_jump).type == M.MAV_MISSION_INVALID_PARAM1
    assert len(download(sim)) == 4


def test_clear_all(sim: Sim) -> None:
    upload(sim, square(sim))
    sim.mav.mission_clear_all_send(1, 1, 0)
    assert sim.wait("MISSION_ACK").type == 0
    assert download(sim) == []


def test_set_current(sim: Sim) -> None:
    upload(sim, square(sim))
    sim.mav.mission_set_current_send(1, 1, 2)
    mc = sim.wait("MISSION_CURRENT", lambda m: m.seq == 2)
    assert mc.total == 4
    assert sim.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 1).result == 0
    assert sim.wait("MISSION_CURRENT", lambda m: m.seq == 1)
    assert sim.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 9).result == 2


def test_upload_timeout_retries_then_cancels(sim: Sim) -> None:
    """PX4's timing: the missing item is asked for again every 0.25 s, and the upload is
    given up after 5 s without a word from the partner."""
    from sitl.mavlink.mission import PROTOCOL_TIMEOUT_S, RETRY_S

    t0 = sim.fleet.time_s
    sim.mav.mission_count_send(1, 1, 3, 0)
    times = []
    while True:
        m = sim.wait(("MISSION_REQUEST_INT", "MISSION_ACK"), timeout_s=3.0, step_s=0.01)
        if m.get_type() == "MISSION_ACK":
            break
        assert m.seq == 0
        times.append(sim.fleet.time_s)
    assert m.type == M.MAV_MISSION_OPERATION_CANCELLED
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert all(RETRY_S - 0.011 <= g <= RETRY_S + 0.021 for g in gaps), gaps  # 10 ms steps
    assert abs(sim.fleet.time_s - t0 - PROTOCOL_TIMEOUT_S) < 0.05


def test_fly_mission_with_speed_loiter_jump_and_rtl(sim: Sim) -> None:
    sim.set_param("RTL_RETURN_ALT", 10.0)
    n0, e0 = sim.ap.origin_ned_m[0], sim.ap.origin_ned_m[1]
    items = [
        wp_item(sim, 0, n0, e0, 10.0, command=M.MAV_CMD_NAV_TAKEOFF),
        do_item(1, M.MAV_CMD_DO_CHANGE_SPEED, 1, 8.0),
        wp_item(sim, 2, n0 + 40, e0, 10.0),
        wp_item(sim, 3, n0 + 40, e0 + 30, 10.0, command=M.MAV_CMD_NAV_LOITER_TIME, p1=3.0),
        do_item(4, M.MAV_CMD_DO_JUMP, 2, 1),
        do_item(5, M.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    ]
    assert upload(sim, items).type == 0
    assert sim.arm().result == 0
    assert sim.command(M.MAV_CMD_MISSION_START, 0, 0).result == 0
    assert sim.ap.mode.name == "AUTO_MISSION"
    sim.wait("MISSION_ITEM_REACHED", lambda m: m.seq == 0, timeout_s=20)
    sim.until(lambda: sim.ap.mission.speed_m_s == 8.0, 5)
    sim.until(lambda: math.hypot(*sim.ap.velocity_ned_m_s[:2]) > 7.5, 20)
    sim.until(lambda: sim.ap.mode.name == "AUTO_RTL", 120)
    # the last MISSION_ITEM_REACHED is repeated with the streamed MISSION_CURRENT (PX4): one
    # reach per run of equal seqs
    msgs = [m.seq for m in sim.msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    reached = [s for k, s in enumerate(msgs) if k == 0 or msgs[k - 1] != s]
    assert reached.count(3) == 2  # DO_JUMP repeated the loop once
    assert reached[-1] == 5  # the RTL item, done at once (PX4)
    # the RTL as the last item ends the mission: MISSION_CURRENT stays on it, COMPLETE, while
    # the vehicle returns
    sim.clear()
    mc = sim.wait("MISSION_CURRENT", timeout_s=2)
    assert (mc.seq, mc.total, mc.mission_state) == (5, 6, M.MISSION_STATE_COMPLETE)
    assert sim.wait("MISSION_ITEM_REACHED", timeout_s=2).seq == 5  # repeated
    sim.until(lambda: not sim.ap.armed, 120)
    assert sim.ap.mission.state == M.MISSION_STATE_COMPLETE
    assert math.hypot(sim.ap.position_ned_m[0] - n0, sim.ap.position_ned_m[1] - e0) < 1.0


def test_mission_from_ground_without_takeoff_item_and_completion(sim: Sim) -> None:
    items = square(sim, 20.0, 8.0)
    upload(sim, items)
    sim.arm()
    assert sim.set_mode(4, 4).result == 0
    sim.until(lambda: sim.ap.mission.state == M.MISSION_STATE_COMPLETE, 120)
    assert sim.ap.mode.name == "AUTO_LOITER"
    sim.clear()
    mc = sim.wait("MISSION_CURRENT")
    assert mc.mission_state == M.MISSION_STATE_COMPLETE and mc.seq == 3
    assert abs(sim.ap.height_m - 8.0) < 0.5


# ------------------------------------------------------------------ params
def test_param_list_count_and_index(sim: Sim) -> None:
    sim.mav.param_request_list_send(1, 1)
    sim.step(0.1)
    pvs = [m for m in sim.drain() if m.get_type() == "PARAM_VALUE"]
    n = pvs[0].param_count
    assert len(pvs) == n and sorted(p.param_index for p in pvs) == list(range(n))
    names = {p.param_id for p in pvs}
    for name in (
        "COM_OF_LOSS_T",
        "COM_OBL_RC_ACT",
        "MIS_TAKEOFF_ALT",
        "MPC_XY_VEL_MAX",
        "RTL_RETURN_ALT",
    ):
        assert name in names


def test_param_read_by_name_and_index(sim: Sim) -> None:
    sim.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
    pv = sim.wait("PARAM_VALUE")
    assert pv.param_id == "MIS_TAKEOFF_ALT" and pv.param_type == M.MAV_PARAM_TYPE_REAL32
    assert abs(pv.param_value - 2.5) < 1e-6
    sim.mav.param_request_read_send(1, 1, b"", pv.param_index)
    assert sim.wait("PARAM_VALUE").param_id == "MIS_TAKEOFF_ALT"


def test_param_int32_bytewise_encoding(sim: Sim) -> None:
    import struct

    sim.mav.param_request_read_send(1, 1, b"COM_OBL_RC_ACT", -1)
    pv = sim.wait("PARAM_VALUE")
    assert pv.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 3
    raw = struct.unpack("<f", struct.pack("<i", 4))[0]
    sim.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", raw, M.MAV_PARAM_TYPE_INT32)
    echo = sim.wait("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
    assert echo.param_type == M.MAV_PARAM_TYPE_INT32 and echo.param_value == raw
    assert sim.ap.p("COM_OBL_RC_ACT") == 4


def test_param_set_echo_and_effect(sim: Sim) -> None:
    echo = sim.set_param("MPC_XY_CRUISE", 7.25)
    assert echo.param_type == M.MAV_PARAM_TYPE_REAL32 and abs(echo.param_value - 7.25) < 1e-6
    assert sim.ap.p("MPC_XY_CRUISE") == pytest.approx(7.25)


def test_param_set_refused_values_echo_old(sim: Sim) -> None:
    for value in (math.nan, -5.0):
        echo = sim.set_param("COM_OF_LOSS_T", value)
        assert echo.param_value == pytest.approx(1.0)
    echo = sim.set_param("MAV_SYS_ID", 9.0)
    assert echo.param_value != 9.0
    assert any("refused" in t for t in sim.texts())


def test_unknown_param_read_reports(sim: Sim) -> None:
    sim.mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    t = sim.wait("STATUSTEXT")
    assert "NO_SUCH_PARAM" in t.text


def test_mavlink_ftp_is_nakked(sim: Sim) -> None:
    payload = bytearray(251)
    payload[0:2] = (5).to_bytes(2, "little")
    payload[3] = 4  # OpenFileRO
    payload[4] = len(b"@PARAM/param.pck")
    payload[12 : 12 + 16] = b"@PARAM/param.pck"
    sim.mav.file_transfer_protocol_send(0, 1, 1, list(payload))
    r = sim.wait("FILE_TRANSFER_PROTOCOL")
    data = bytes(r.payload)
    assert data[3] == 129 and data[5] == 4 and int.from_bytes(data[0:2], "little") == 6


def test_a_lost_final_ack_is_recovered(sim: Sim) -> None:
    """The final MISSION_ACK goes out again FINAL_ACK_REPEATS times (MAVSDK waits for it
    without sending its last item again), and once more whenever the last item is repeated
    (as PX4 does)."""
    from sitl.mavlink.mission import FINAL_ACK_GAP_S, FINAL_ACK_REPEATS

    n0, e0 = sim.ap.origin_ned_m[0], sim.ap.origin_ned_m[1]
    items = [wp_item(sim, k, n0 + 10 * k, e0, 10.0) for k in range(3)]
    first = upload(sim, items)
    assert first.type == M.MAV_MISSION_ACCEPTED
    sim.step(FINAL_ACK_REPEATS * FINAL_ACK_GAP_S + 0.5)
    repeats = [m for m in sim.drain() if m.get_type() == "MISSION_ACK"]
    assert [m.type for m in repeats] == [M.MAV_MISSION_ACCEPTED] * FINAL_ACK_REPEATS
    sim.mav.mission_item_int_send(*items[-1])  # the client did not hear any of them
    ack = sim.wait("MISSION_ACK", timeout_s=0.2, step_s=0.01)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert len(download(sim)) == 3


def test_final_ack_repeats_stop_when_the_client_moves_on(sim: Sim) -> None:
    """A repeat of the last upload's ACK during the client's next transfer would be taken for
    its answer (MAVSDK fails its next upload with a protocol error): any other mission
    message from the client ends the repeats."""
    n0, e0 = sim.ap.origin_ned_m[0], sim.ap.origin_ned_m[1]
    items = [wp_item(sim, k, n0 + 10 * k, e0, 10.0) for k in range(3)]
    assert upload(sim, items).type == M.MAV_MISSION_ACCEPTED
    sim.mav.mission_request_list_send(1, 1, 0)  # a download at once
    sim.step(1.0)
    got = [m.get_type() for m in sim.drain()]
    assert "MISSION_COUNT" in got and "MISSION_ACK" not in got
    assert upload(sim, items).type == M.MAV_MISSION_ACCEPTED
    sim.mav.mission_clear_all_send(1, 1, 0)
    sim.step(1.0)
    acks = [m for m in sim.drain() if m.get_type() == "MISSION_ACK"]
    assert len(acks) == 1  # the clear's own


def test_the_missing_item_is_asked_for_again_sooner_once_the_round_trip_is_known(
    sim: Sim,
) -> None:
    """Before the partner has answered, a missing item is asked for again after PX4's 0.25 s;
    once its round trip is known (it answered the first items within a physics step), after
    the smoothed round trip and a margin, no sooner than RETRY_MIN_S (simulated time)."""
    from sitl.mavlink.mission import RETRY_MIN_S, RETRY_S

    n0, e0 = sim.ap.origin_ned_m[0], sim.ap.origin_ned_m[1]
    items = [wp_item(sim, k, n0 + 10 * k, e0, 10.0) for k in range(6)]
    sim.mav.mission_count_send(1, 1, len(items), 0)
    for seq in range(3):
        req = sim.wait("MISSION_REQUEST_INT", timeout_s=0.5, step_s=0.01)
        assert req.seq == seq
        sim.mav.mission_item_int_send(*items[seq])
    times = []
    while len(times) < 4:  # item 3 does not come: the requests for it
        req = sim.wait("MISSION_REQUEST_INT", timeout_s=0.5, step_s=0.01)
        assert req.seq == 3
        times.append(sim.fleet.time_s)
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert all(RETRY_MIN_S <= g < RETRY_S - 0.1 for g in gaps), gaps
    for seq in range(3, len(items)):
        sim.mav.mission_item_int_send(*items[seq])
        m = sim.wait(("MISSION_REQUEST_INT", "MISSION_ACK"), timeout_s=0.5, step_s=0.01)
        assert m.get_type() == ("MISSION_ACK" if seq == len(items) - 1 else "MISSION_REQUEST_INT")
    assert m.type == M.MAV_MISSION_ACCEPTED


def test_a_repeated_count_before_any_item_asks_for_item_0_again(sim: Sim) -> None:
    sim.mav.mission_count_send(1, 1, 2, 0)
    assert sim.wait("MISSION_REQUEST_INT", timeout_s=0.2, step_s=0.01).seq == 0
    sim.mav.mission_count_send(1, 1, 2, 0)  # our request was lost, says the client
    assert sim.wait("MISSION_REQUEST_INT", timeout_s=0.05, step_s=0.01).seq == 0
