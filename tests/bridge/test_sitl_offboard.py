"""The offboard session against the SITL vehicle: stream, switch, follow, watchdog, stop."""

from __future__ import annotations

import itertools
import math
import time

import pytest

from autopilot_bridge.clock import ScaledClock
from autopilot_bridge.errors import LinkLost, OffboardError, SetpointError
from autopilot_bridge.offboard import OffboardState, SetpointStream
from autopilot_bridge.vehicle import Vehicle
from mavproto.px4_modes import Px4Mode
from tests.harness.bridge import LockstepSim, RealtimeSim

pytestmark = pytest.mark.timeout(60)


def test_start_needs_a_setpoint_and_rate_is_checked(sim: LockstepSim) -> None:
    v = sim.connect()
    with pytest.raises(OffboardError, match="set a setpoint"):
        v.offboard().start()
    with pytest.raises(OffboardError, match=">= 10 Hz"):
        v.offboard(rate_hz=5.0)
    with pytest.raises(SetpointError, match="non-finite"):
        v.offboard().set_velocity(math.nan, 0, 0)


def test_velocity_session_flies_the_velocity_then_holds(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fly(v, 10.0)
    s = v.offboard()
    s.set_velocity(3.0, -2.0, 0.0)
    t0 = sim.fleet.time_s
    s.start()
    assert s.state is OffboardState.ACTIVE and sim.ap.mode.name == "OFFBOARD"
    v.conn.spin_for(4.0)
    vel = sim.ap.velocity_ned_m_s
    assert abs(vel[0] - 3.0) < 0.05 and abs(vel[1] + 2.0) < 0.05
    rate = s.stream.sent / (sim.fleet.time_s - t0)
    assert rate >= 19.0 and s.stream.max_gap_s <= 0.1  # 20 Hz stream, >= 10 Hz always
    s.hold()
    assert s.state is OffboardState.STOPPED and sim.ap.mode.name == "AUTO_LOITER"
    sent = s.stream.sent
    v.conn.spin_for(3.0)
    assert s.stream.sent == sent  # stream stopped
    assert math.hypot(*sim.ap.velocity_ned_m_s[:2]) < 0.1  # holding
    assert v.state.mode is Px4Mode.AUTO_LOITER
    s.close()
    v.conn.spin_for(0.5)
    assert s.state is OffboardState.STOPPED


def test_position_session_reaches_the_waypoint(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fly(v, 10.0)
    s = v.offboard()
    s.set_position(20.0, -15.0, -12.0, yaw_rad=math.radians(45))
    s.start()
    assert v.wait_until(lambda: math.dist(sim.truth_local(), (20.0, -15.0, -12.0)) < 0.3, 40)
    s.hold()


def test_excessive_velocity_is_clamped_before_sending(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fly(v, 10.0)
    s = v.offboard()
    sp = s.set_velocity(-1000.0, 0.0, 50.0)  # PX4 #27611-style input
    assert sp.clamped and sp.velocity_ned_m_s == (-25.0, 0.0, 1.5)
    s.set_velocity(-30.0, 0.0, 0.0)
    s.start()
    v.conn.spin_for(8.0)
    assert sim.ap.velocity_ned_m_s[0] == pytest.approx(-25.0, abs=0.1)
    assert sim.fleet.endpoints[0].status.clamped_setpoints == 0  # vehicle never saw > limit
    s.hold()


def test_return_and_land(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fly(v, 5.0)
    s = v.offboard()
    s.set_velocity(4.0, 0.0, 0.0)
    s.start()
    v.conn.spin_for(3.0)
    s.return_and_land()
    assert s.state is OffboardState.STOPPED and sim.ap.mode.name == "AUTO_RTL"
    assert v.wait_until(lambda: not v.state.armed, 120)
    assert math.hypot(*sim.truth_local()[:2]) < 1.0 and sim.ap.height_m < 0.05


def test_link_loss_mid_offboard_watchdog_and_recovery(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fly(v, 10.0)
    events: list[tuple[OffboardState, str]] = []
    s = v.offboard(on_event=lambda st, why: events.append((st, why)))
    s.set_velocity(2.0, 0.0, 0.0)
    s.start()
    v.conn.spin_for(1.0)
    link = sim.api_link
    send, receive = link.send, link.receive
    link.send = lambda msg: None  # both directions dropped
    link.receive = lambda now: (receive(now), [])[1]
    assert v.wait_until(lambda: s.state is OffboardState.LINK_LOST, 5.0)
    assert "no heartbeat from the vehicle for 3 s" in s.reason
    with pytest.raises(LinkLost, match="no heartbeat"):
        s.check()
    assert sim.ap.mode.name == "AUTO_LOITER"  # the vehicle's own failsafe: hold
    link.send, link.receive = send, receive
    # the stream never stopped on our side, so the vehicle resumes OFFBOARD (within COM_FAIL_ACT_T)
    assert v.wait_until(lambda: s.state is OffboardState.ACTIVE, 3.0)
    states = [e[0] for e in events]
    assert OffboardState.LINK_LOST in states and states[-1] is OffboardState.ACTIVE
    assert sim.ap.mode.name == "OFFBOARD"
    s.hold()


def test_vehicle_leaving_offboard_is_reported(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fly(v, 10.0)
    s = v.offboard()
    s.set_velocity(1.0, 0.0, 0.0)
    s.start()
    v.conn.spin_for(0.5)
    sim.ap.set_mode(type(sim.ap.mode).AUTO_RTL)  # e.g. the pilot or a failsafe takes over
    assert v.wait_until(lambda: s.state is OffboardState.FAILSAFE, 2.0)
    with pytest.raises(OffboardError, match="left OFFBOARD for AUTO_RTL"):
        s.check()


def test_stream_cadence_pure() -> None:
    stream = SetpointStream(1, 1, rate_hz=10.0)
    assert stream.tick(0.0) == []  # nothing to send yet
    from autopilot_bridge.setpoints import VelocityLimits, velocity_setpoint

    stream.set(velocity_setpoint(1, 0, 0, limits=VelocityLimits(5, 1, 1)))
    times = []
    t = 0.0
    while t < 2.0:
        if stream.tick(t):
            times.append(t)
        t = round(t + 0.01, 6)
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert len(times) == 20 and max(gaps) <= 0.1 + 0.01 + 1e-9  # period + one tick


@pytest.mark.realtime
def test_background_stream_keeps_offboard_while_caller_sleeps() -> None:
    """Real time x5: a thread keeps the >= 10 Hz stream up while the caller does not spin."""
    rt = RealtimeSim(speedup=5.0)
    v: Vehicle | None = None
    try:
        v = Vehicle.connect(rt.url, 5.0, clock=ScaledClock(5.0))
        v.arm()
        v.takeoff(3.0)
        assert v.wait_until(lambda: v.state.in_air and v.state.mode is Px4Mode.AUTO_LOITER, 20)
        s = v.offboard()
        s.set_velocity(0.0, 2.0, 0.0)
        s.start()
        s.start_background()
        sent0, t0 = s.stream.sent, v.conn.clock.now()
        time.sleep(1.0)  # 5 clock seconds without the caller spinning
        rate = (s.stream.sent - sent0) / (v.conn.clock.now() - t0)
        assert rate >= 10.0, rate
        assert rt.fleet.autopilots[0].mode.name == "OFFBOARD"
        assert s.check() is OffboardState.ACTIVE
        s.hold()
        assert rt.fleet.autopilots[0].mode.name == "AUTO_LOITER"
    finally:
        if v is not None:
            v.close()
        rt.close()
