"""Setpoint translation: masks from bit meanings, finiteness, clamping, frames."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.errors import SetpointError
from autopilot_bridge.setpoints import (
    POSITION_MASK,
    POSITION_YAW_MASK,
    VELOCITY_MASK,
    VELOCITY_YAW_MASK,
    LocalSetpoint,
    PositionBounds,
    VelocityLimits,
    position_setpoint,
    validate_setpoint,
    velocity_setpoint,
    velocity_toward,
)

pytestmark = pytest.mark.timeout(60)
LIM = VelocityLimits(xy_max_m_s=12.0, up_max_m_s=3.0, down_max_m_s=1.5)


def test_masks_match_px4_and_mavsdk_values() -> None:
    assert VELOCITY_YAW_MASK == 2503 and POSITION_YAW_MASK == 2552
    assert VELOCITY_MASK == 3527 and POSITION_MASK == 3576  # ArduPilot's / yaw ignored


def test_velocity_message_fields() -> None:
    sp = velocity_setpoint(2.0, -1.0, 0.5, yaw_rad=math.radians(90), limits=LIM)
    m = sp.message(1, 1, 1234)
    assert m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert m.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED and m.type_mask == 2503
    assert (m.vx, m.vy, m.vz) == (2.0, -1.0, 0.5)
    assert m.yaw == pytest.approx(math.pi / 2) and m.time_boot_ms == 1234 and not sp.clamped
    # survives packing
    buf = m.pack(mavlink.MAVLink(None, 1, 191))
    assert mavlink.MAVLink(None).decode(bytearray(buf)).type_mask == 2503


def test_position_message_fields() -> None:
    m = position_setpoint(20.0, -15.0, -12.0).message(1, 1)
    assert m.type_mask == 3576 and (m.x, m.y, m.z) == (20.0, -15.0, -12.0)
    assert position_setpoint(0, 0, -5, yaw_rad=0.3).type_mask == 2552


def test_horizontal_clamp_keeps_direction() -> None:
    sp = velocity_setpoint(30.0, 40.0, 0.0, limits=LIM)
    assert sp.clamped and math.hypot(*sp.velocity_ned_m_s[:2]) == pytest.approx(12.0)
    assert sp.velocity_ned_m_s[0] / sp.velocity_ned_m_s[1] == pytest.approx(0.75)


def test_vertical_clamps_use_climb_and_descent_limits() -> None:
    assert velocity_setpoint(0, 0, -10.0, limits=LIM).velocity_ned_m_s[2] == -3.0  # up
    assert velocity_setpoint(0, 0, 10.0, limits=LIM).velocity_ned_m_s[2] == 1.5  # down
    assert velocity_setpoint(-1000.0, 0, 0, limits=LIM).velocity_ned_m_s[0] == -12.0  # PX4 #27611


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_velocity_is_refused(bad: float) -> None:
    with pytest.raises(SetpointError, match=r"velocity east is .*non-finite"):
        velocity_setpoint(1.0, bad, 0.0, limits=LIM)
    with pytest.raises(SetpointError, match="yaw"):
        velocity_setpoint(1.0, 0.0, 0.0, yaw_rad=bad, limits=LIM)
    with pytest.raises(SetpointError, match="position down"):
        position_setpoint(1.0, 0.0, bad)


def test_wrong_frames_are_refused() -> None:
    with pytest.raises(SetpointError, match=r"MAV_FRAME_GLOBAL_INT \(5\) are not supported"):
        velocity_setpoint(1, 0, 0, limits=LIM, frame=mavlink.MAV_FRAME_GLOBAL_INT)
    with pytest.raises(SetpointError, match="BODY_NED"):
        position_setpoint(1, 0, -5, frame=mavlink.MAV_FRAME_BODY_NED)
    body = velocity_setpoint(1, 0, 0, limits=LIM, frame=mavlink.MAV_FRAME_BODY_NED)
    assert body.frame == mavlink.MAV_FRAME_BODY_NED


def test_validate_catches_hand_made_setpoints() -> None:
    with pytest.raises(SetpointError, match="type_mask 0"):
        validate_setpoint(LocalSetpoint(mavlink.MAV_FRAME_LOCAL_NED, 0))
    with pytest.raises(SetpointError, match="cannot be sent in"):
        validate_setpoint(LocalSetpoint(mavlink.MAV_FRAME_GLOBAL, VELOCITY_MASK))
    with pytest.raises(SetpointError, match="non-finite"):
        validate_setpoint(LocalSetpoint(1, VELOCITY_MASK, velocity_ned_m_s=(math.nan, 0, 0)))
    with pytest.raises(SetpointError, match="exceeds"):
        validate_setpoint(LocalSetpoint(1, VELOCITY_MASK, velocity_ned_m_s=(13.0, 0, 0)), LIM)
    # fields the mask ignores may be anything
    validate_setpoint(LocalSetpoint(1, VELOCITY_MASK, position_ned_m=(math.nan,) * 3), LIM)


def test_velocity_toward_at_cruise_speed() -> None:
    sp = velocity_toward((3.0, 4.0, 0.0), 5.0, limits=LIM)
    assert sp.velocity_ned_m_s == pytest.approx((3.0, 4.0, 0.0))
    assert velocity_toward((0, 0, 0), 5.0, limits=LIM).velocity_ned_m_s == (0.0, 0.0, 0.0)
    assert math.hypot(*velocity_toward((1, 1, 0), 50.0, limits=LIM).velocity_ned_m_s[:2]) == (
        pytest.approx(12.0)
    )
    with pytest.raises(SetpointError, match="cruise speed"):
        velocity_toward((1, 0, 0), -1.0, limits=LIM)


def test_position_bounds_clamp() -> None:
    b = PositionBounds(north_m=(0, 100), east_m=(-50, 50), altitude_m=(5, 40))
    sp = position_setpoint(150.0, -80.0, -100.0, bounds=b)
    assert sp.position_ned_m == (100.0, -50.0, -40.0) and sp.clamped
    assert position_setpoint(10, 10, -1, bounds=b).position_ned_m[2] == -5.0


def test_bad_limits_are_refused() -> None:
    with pytest.raises(SetpointError, match="xy_max_m_s"):
        VelocityLimits(math.nan, 1, 1)
    with pytest.raises(SetpointError, match="down_max_m_s"):
        VelocityLimits(1, 1, 0)


anything = st.floats(allow_nan=True, allow_infinity=True, width=64)
limit = st.floats(0.1, 50.0)


@pytest.mark.property
@settings(max_examples=400, deadline=None)
@given(n=anything, e=anything, d=anything, yaw=st.none() | anything, xy=limit, up=limit, dn=limit)
def test_property_velocity_never_nan_and_within_limits(
    n: float, e: float, d: float, yaw: float | None, xy: float, up: float, dn: float
) -> None:
    lim = VelocityLimits(xy, up, dn)
    try:
        sp = velocity_setpoint(n, e, d, yaw, limits=lim)
    except SetpointError:
        assert not all(math.isfinite(v) for v in (n, e, d, 0.0 if yaw is None else yaw))
        return
    m = sp.message(1, 1)
    used = [m.vx, m.vy, m.vz] + (
        [] if m.type_mask & mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE else [m.yaw]
    )
    assert all(math.isfinite(v) for v in used)
    assert math.hypot(m.vx, m.vy) <= xy * (1 + 1e-9)
    assert -up - 1e-9 <= m.vz <= dn + 1e-9
    assert m.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
    validate_setpoint(sp, lim)
