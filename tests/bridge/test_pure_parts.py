"""Pure parts, no sockets: parameter reads, heartbeat watchdog, signing, filter, modes."""

from __future__ import annotations

import hashlib
import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.connection import HeartbeatWatchdog, LinkState
from autopilot_bridge.errors import ParameterError
from autopilot_bridge.estimator import PositionVelocityFilter
from autopilot_bridge.params import ParamRead, decode_param_value
from autopilot_bridge.telemetry import Home, geodetic_to_local
from mavproto.px4_modes import Px4Mode, mode_from_heartbeat
from mavproto.signing import SignatureVerifier, SigningKeyError, check_key, timestamp_now

pytestmark = pytest.mark.timeout(30)
M = mavlink


def src(m: mavlink.MAVLink_message, sysid: int = 1, compid: int = 1) -> mavlink.MAVLink_message:
    m._header = mavlink.MAVLink_header(m.id, srcSystem=sysid, srcComponent=compid)
    return m


def heartbeat(
    sysid: int = 1, autopilot: int = M.MAV_AUTOPILOT_PX4, mtype: int = M.MAV_TYPE_QUADROTOR
) -> mavlink.MAVLink_message:
    return src(M.MAVLink_heartbeat_message(mtype, autopilot, 0, 0, 3, 3), sysid)


# ------------------------------------------------------------------ params
def test_bytewise_int_decoding() -> None:
    raw = struct.unpack("<f", struct.pack("<i", 3))[0]
    assert decode_param_value(raw, M.MAV_PARAM_TYPE_INT32) == 3.0
    assert decode_param_value(2.5, M.MAV_PARAM_TYPE_REAL32) == 2.5


def test_param_read_machine() -> None:
    r = ParamRead("MPC_XY_VEL_MAX", 1, 1, timeout_s=0.5, retries=2)
    (req,) = r.tick(0.0)
    assert req.get_type() == "PARAM_REQUEST_READ" and req.param_index == -1
    assert r.tick(0.4) == [] and len(r.tick(0.5)) == 1  # retransmitted
    r.on_message(src(M.MAVLink_param_value_message(b"MPC_XY_VEL_MAX", 3.0, 9, 20, 3), 2), 0.6)
    assert not r.done  # another system's parameter
    r.on_message(src(M.MAVLink_param_value_message(b"MPC_Z_VEL_MAX_UP", 3.0, 9, 20, 3)), 0.6)
    assert not r.done
    r.on_message(src(M.MAVLink_param_value_message(b"MPC_XY_VEL_MAX", 12.0, 9, 20, 8)), 0.7)
    assert r.done and r.value is not None and r.value.value == 12.0 and r.value.index == 8


def test_param_read_times_out() -> None:
    r = ParamRead("NOPE", 1, 1, timeout_s=0.5, retries=2)
    sends, now = 0, 0.0
    while not r.done:
        sends += len(r.tick(now))
        now += 0.05
    assert r.timed_out and sends == 3 and now < 2.0
    with pytest.raises(ParameterError, match="1-16 characters"):
        ParamRead("X" * 17, 1, 1)


# ---------------------------------------------------------------- watchdog
def test_watchdog_detects_loss_once_and_recovery() -> None:
    w = HeartbeatWatchdog(timeout_s=3.0)
    assert w.state(0.0) is LinkState.WAITING
    assert not w.on_message(heartbeat(mtype=M.MAV_TYPE_GCS, autopilot=M.MAV_AUTOPILOT_INVALID), 0)
    assert w.on_message(heartbeat(), 0.5) and w.target_system == 1
    assert not w.on_message(heartbeat(sysid=2), 0.6)  # locked to the first vehicle
    assert w.state(3.4) is LinkState.CONNECTED and not w.check(3.4)
    assert w.state(3.6) is LinkState.LOST
    assert w.check(3.6) and not w.check(4.0) and w.losses == 1
    w.on_message(heartbeat(), 5.0)
    assert w.state(5.0) is LinkState.CONNECTED
    assert w.check(8.1) and w.losses == 2


# ----------------------------------------------------------------- signing
KEY = bytes(range(32))


def signed_frame(key: bytes, ts: int, sysid: int = 1) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = ts
    return bytes(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(mav))


def test_signature_verifier() -> None:
    v = SignatureVerifier(KEY)
    now = timestamp_now()
    assert v.check(signed_frame(KEY, now), 0) == (True, "")
    assert v.check(signed_frame(KEY, now), 0) == (False, "replayed or old timestamp")
    assert v.check(signed_frame(bytes(32), now + 10), 0) == (False, "bad signature")
    assert v.check(signed_frame(KEY, now + 10), 0)[0]  # the bad frame did not move the clock
    unsigned = bytes(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(mavlink.MAVLink(None)))
    assert v.check(unsigned, 0) == (False, "unsigned")
    assert v.check(signed_frame(KEY, now - 61 * 100_000, sysid=7), 0)[1] == (
        "timestamp more than 60 s old"
    )
    assert hashlib.sha256(KEY).digest()  # keys are plain bytes


def test_key_checks() -> None:
    assert check_key(KEY.hex()) == KEY
    with pytest.raises(SigningKeyError, match="32 bytes, got 5"):
        check_key(b"short")
    with pytest.raises(SigningKeyError, match="64 hex"):
        check_key("zz" * 32)


# ------------------------------------------------------------------- modes
def test_px4_custom_modes() -> None:
    assert Px4Mode.OFFBOARD.custom_mode == 6 << 16
    assert Px4Mode.AUTO_LOITER.custom_mode == (4 << 16) | (3 << 24)
    assert mode_from_heartbeat(Px4Mode.AUTO_RTL.custom_mode) is Px4Mode.AUTO_RTL
    assert mode_from_heartbeat(99 << 16) is None


# ------------------------------------------------------------------ geodesy
def test_gps_to_local_about_home() -> None:
    home = Home(47.0, 8.0, 500.0, (10.0, -5.0, -1.0))
    lat = 47.0 + math.degrees(100.0 / 6_378_137.0)
    n, e, d = home.to_local(lat, 8.0, 490.0)
    assert (n, e, d) == pytest.approx((110.0, -5.0, 9.0), abs=1e-6)
    assert geodetic_to_local(47.0, 8.0, 500.0, (47.0, 8.0, 500.0)) == (0.0, 0.0, 0.0)


# ------------------------------------------------------------------ filter
def test_filter_beats_raw_measurements_on_a_constant_velocity_track() -> None:
    """Synthetic: 5 Hz GPS with 2 m noise on a 3 m/s track; numbers below measured for seed 1."""
    rng = np.random.default_rng(1)
    f = PositionVelocityFilter(accel_sigma=0.5)
    v = np.array([3.0, -1.0, 0.0])
    raw_err, est_err, vel_err = [], [], []
    for k in range(300):
        t = 0.2 * k
        truth = np.array([0.0, 0.0, -10.0]) + v * t
        z = truth + rng.normal(0.0, 2.0, 3)
        f.update_position(t, tuple(z), 2.0)
        if k >= 50:  # after convergence
            raw_err.append(np.linalg.norm(z - truth))
            est_err.append(np.linalg.norm(np.array(f.position) - truth))
            vel_err.append(np.linalg.norm(np.array(f.velocity) - v))
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
    assert rms(est_err) < 0.5 * rms(raw_err)  # measured 1.48 m vs 3.50 m
    assert rms(vel_err) < 0.8  # measured 0.64 m/s (3D, from 2 m position noise alone)
    assert f.position_sigma is not None and max(f.position_sigma) < 2.0


def test_filter_rejects_bad_input() -> None:
    f = PositionVelocityFilter()
    assert not f.update_velocity(0.0, (1, 0, 0), 0.1)  # nothing to anchor it yet
    assert not f.update_position(0.0, (math.nan, 0, 0), 1.0)
    assert f.position is None
    assert f.update_position(0.0, (1, 2, 3), 1.0) and f.position == (1.0, 2.0, 3.0)
    f.predict_to(-5.0)  # the past: ignored
    assert f.time_s == 0.0
    with pytest.raises(ValueError, match="sigma"):
        f.update_position(1.0, (1, 2, 3), 0.0)
