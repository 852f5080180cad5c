"""Unit tests of the pure parts: mode encoding, params, setpoint parsing, signing, scheduler."""

from __future__ import annotations

import hashlib
import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from mavproto.px4_modes import Px4Mode, mode_from_heartbeat, mode_from_request
from mavproto.signing import SignatureVerifier, check_key, timestamp_now
from sitl.clock import LockstepClock, ScaledClock
from sitl.mavlink.mission import MissionItem, validate_plan
from sitl.mavlink.params import (
    INT32,
    REAL32,
    ParamStore,
    decode_bytewise,
    encode_bytewise,
    param_specs,
)
from sitl.mavlink.setpoints import SetpointError, parse_local
from sitl.mavlink.telemetry import StreamScheduler
from tests.harness.sitl import make_scenario

pytestmark = pytest.mark.timeout(30)


def test_px4_custom_mode_numbers() -> None:
    assert Px4Mode.AUTO_LOITER.custom_mode == (4 << 16) | (3 << 24)
    assert Px4Mode.OFFBOARD.custom_mode == 6 << 16
    for m in Px4Mode:
        assert mode_from_heartbeat(m.custom_mode) is m
    assert mode_from_request(4, 0) is Px4Mode.AUTO_MISSION
    assert mode_from_request(3, 7) is Px4Mode.POSCTL  # sub only matters for AUTO
    assert mode_from_request(42, 0) is None
    assert not Px4Mode.OFFBOARD.base_mode_flags & mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED


@given(st.integers(min_value=-(2**31), max_value=2**31 - 1))
def test_bytewise_int32_round_trip(v: int) -> None:
    raw = encode_bytewise(v, INT32)
    packed = struct.pack("<f", raw)  # what goes on the wire
    assert decode_bytewise(struct.unpack("<f", packed)[0], INT32) == v or math.isnan(raw)


def test_param_store_types_limits_read_only() -> None:
    store = ParamStore(param_specs(make_scenario(), 3, 0.3))
    assert store["MAV_SYS_ID"] == 3
    assert store.set("MIS_TAKEOFF_ALT", 12.5, REAL32) == (True, "")
    assert store["MIS_TAKEOFF_ALT"] == 12.5
    assert not store.set("MAV_SYS_ID", 9, REAL32)[0]
    assert not store.set("COM_OBL_RC_ACT", 3.5, REAL32)[0]
    assert store.set("COM_OBL_RC_ACT", encode_bytewise(4, INT32), INT32)[0]
    assert store["COM_OBL_RC_ACT"] == 4
    assert not store.set("NOPE", 1, REAL32)[0]
    assert not store.set("COM_OF_LOSS_T", math.inf, REAL32)[0]
    names = store.names()
    assert len(set(names)) == len(names) and all(len(n) <= 16 for n in names)


def _sp(frame: int, mask: int, **f: float) -> mav.MAVLink_set_position_target_local_ned_message:
    v = {k: 0.0 for k in ("x", "y", "z", "vx", "vy", "vz", "yaw", "yaw_rate")}
    v.update(f)
    return mav.MAVLink_set_position_target_local_ned_message(
        0,
        1,
        1,
        frame,
        mask,
        v["x"],
        v["y"],
        v["z"],
        v["vx"],
        v["vy"],
        v["vz"],
        0,
        0,
        0,
        v["yaw"],
        v["yaw_rate"],
    )


def test_parse_local_masks_and_frames() -> None:
    origin, cur = (100.0, 200.0, 0.0), (110.0, 190.0, -10.0)
    sp = parse_local(_sp(1, 3576, x=1, y=2, z=-3), origin, cur, 0.0)
    assert sp.position_ned_m == (101.0, 202.0, -3.0) and sp.velocity_ned_m_s == (None, None, None)
    sp = parse_local(_sp(1, 3527, vx=1, vy=2, vz=3), origin, cur, 0.0)
    assert sp.position_ned_m == (None, None, None) and sp.velocity_ned_m_s == (1.0, 2.0, 3.0)
    sp = parse_local(_sp(7, 3576, x=1, y=0, z=0), origin, cur, 0.0)
    assert sp.position_ned_m == (111.0, 190.0, -10.0)
    sp = parse_local(_sp(9, 3576, x=1, y=0, z=0), origin, cur, math.pi / 2)
    assert sp.position_ned_m[0] == pytest.approx(110.0) and sp.position_ned_m[1] == pytest.approx(
        191.0
    )
    sp = parse_local(_sp(8, 3527, vx=2), origin, cur, math.pi / 2)
    assert sp.velocity_ned_m_s[0] == pytest.approx(0.0, abs=1e-12) and sp.velocity_ned_m_s[
        1
    ] == pytest.approx(2.0)
    # velocity on x/y, position on z (per-axis mixing)
    sp = parse_local(
        _sp(1, (1 | 2) | 32 | 64 | 128 | 256 | 1024 | 2048, vx=1, vy=1, z=-5), origin, cur, 0.0
    )
    assert sp.position_ned_m == (None, None, -5.0) and sp.velocity_ned_m_s == (1.0, 1.0, None)
    with pytest.raises(SetpointError):
        parse_local(_sp(1, 3527, vx=math.nan), origin, cur, 0.0)
    with pytest.raises(SetpointError):
        parse_local(_sp(21, 3527, vx=1), origin, cur, 0.0)
    with pytest.raises(SetpointError):
        parse_local(_sp(1, 0xFFF), origin, cur, 0.0)


def test_signature_verifier_replay_and_key() -> None:
    key = bytes(range(32))
    wall = 1.8e9
    tx = mav.MAVLink(None, 255, 190)
    tx.signing.secret_key = key
    tx.signing.sign_outgoing = True
    tx.signing.timestamp = timestamp_now(lambda: wall)
    v = SignatureVerifier(key, lambda: wall)
    f1 = bytes(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(tx))
    f2 = bytes(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(tx))
    assert v.check(f1, 0) == (True, "")
    assert v.check(f1, 0)[0] is False  # replay
    assert v.check(f2, 0)[0] is True
    other = SignatureVerifier(hashlib.sha256(b"x").digest(), lambda: wall)
    assert other.check(f2, 0) == (False, "bad signature")
    late = SignatureVerifier(key, lambda: wall + 120)
    assert late.check(f2, 0)[1] == "timestamp more than 60 s old"
    unsigned = bytes(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav.MAVLink(None, 1)))
    assert v.check(unsigned, 0) == (False, "unsigned")
    assert v.check(unsigned, 109)[0] is True  # RADIO_STATUS may come unsigned
    with pytest.raises(ValueError):
        check_key("00" * 31)


def test_stream_scheduler_rates_phase_and_changes() -> None:
    s = StreamScheduler({0: 1.0, 33: 10.0}, 0.0, phase=0.5)
    sent: dict[int, int] = {0: 0, 33: 0}
    t = 0.0
    for _ in range(1000):
        for m in s.due(t):
            sent[m] += 1
        t += 0.01
    assert sent[0] == 10 and abs(sent[33] - 100) <= 1
    s.set_interval(33, -1, t)
    assert 33 not in s.periods_s and s.interval_us(33) == -1
    s.set_interval(33, 0, t)
    assert s.interval_us(33) == 100_000
    s.set_interval(245, 500_000, t)
    assert s.interval_us(245) == 500_000


def test_mission_plan_validation() -> None:
    def item(seq: int, cmd: int, frame: int = 6, x: int = 411780000, p1: float = 0) -> MissionItem:
        return MissionItem(seq, frame, cmd, 0, 1, p1, 0, 0, math.nan, x, -85960000, 10.0)

    assert validate_plan([item(0, 16), item(1, 20, 2)]) == mav.MAV_MISSION_ACCEPTED
    assert validate_plan([item(0, 16, frame=1)]) == mav.MAV_MISSION_UNSUPPORTED_FRAME
    assert validate_plan([item(0, 16, x=0x7FFFFFFF)]) == mav.MAV_MISSION_INVALID_PARAM5_X
    assert validate_plan([item(0, 177, 2, p1=5)]) == mav.MAV_MISSION_INVALID_PARAM1
    assert validate_plan([item(0, 19, p1=-1)]) == mav.MAV_MISSION_INVALID_PARAM1
    assert validate_plan([item(0, 4242)]) == mav.MAV_MISSION_UNSUPPORTED


def test_clocks() -> None:
    lc = LockstepClock()
    assert lc.now() == 0.0 and lc.advance(0.5) == 0.5 and lc.wall_delay_until(9) == 0.0
    with pytest.raises(ValueError):
        lc.advance(-1)
    fake = [100.0]
    sc = ScaledClock(10.0, source=lambda: fake[0], start_s=3.0)
    assert sc.now() == 3.0
    fake[0] = 100.5
    assert sc.now() == pytest.approx(8.0)
    assert sc.wall_delay_until(10.0) == pytest.approx(0.2)
    with pytest.raises(ValueError):
        ScaledClock(0.0)
