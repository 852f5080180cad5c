"""Commands with out-of-range values (issue 9): refused with DENIED and a STATUSTEXT, never
accepted and then misapplied; a semantic fuzz of well-encoded commands with extreme values
leaves the vehicle answering, its telemetry flowing and its state finite and in limits."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from sitl.mavlink.commands import REACH_M
from tests.harness.sitl import M, Sim

pytestmark = [pytest.mark.conformance, pytest.mark.timeout(300)]
DENIED = M.MAV_RESULT_DENIED


@pytest.fixture
def hovering(make_sim) -> Sim:
    sim = make_sim()
    sim.fly_to_altitude(20.0)
    return sim


def denied_with_text(sim: Sim, ack: mav.MAVLink_message, words: str) -> None:
    assert ack.result == DENIED, ack
    sim.step(0.1)
    sim.drain()
    assert any(words in t for t in sim.texts()), sim.texts()[-5:]


@pytest.mark.parametrize(
    ("command", "params", "words"),
    [
        (M.MAV_CMD_DO_REPOSITION, (-1, 1, 0, math.nan, 1e38, math.nan, math.nan),
         "Reposition denied"),
        (M.MAV_CMD_DO_REPOSITION, (-1, 1, 0, math.nan, 41.2, -8.6, 1e38), "altitude"),
        (M.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, 1e38, 1e38, 0), "Land denied"),
        (M.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, 41.178, -8.596, 1e38), "DO_SET_HOME"),
        (M.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, 60.0, 60.0, 0.0), "km from the area"),
        (M.MAV_CMD_SET_MESSAGE_INTERVAL, (33, 1e12), "SET_MESSAGE_INTERVAL"),
    ],
    ids=["reposition-lat", "reposition-alt", "land", "home-alt", "home-far", "interval"],
)  # fmt: skip
def test_out_of_range_commands_are_denied_and_change_nothing(
    hovering: Sim, command: int, params: tuple[float, ...], words: str
) -> None:
    sim = hovering
    before = (sim.ap.mode, sim.ap.hold_ned_m, sim.ap.home_ned_m)
    denied_with_text(sim, sim.command(command, *params), words)
    sim.step(2.0)
    assert (sim.ap.mode, sim.ap.hold_ned_m, sim.ap.home_ned_m) == before
    sim.clear()
    gpi = sim.wait("GLOBAL_POSITION_INT", timeout_s=0.5)
    assert abs(gpi.relative_alt / 1000 - 20.0) < 1.0
    assert sim.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == 0
    assert sim.wait("HOME_POSITION", timeout_s=0.5)


def test_reposition_at_the_default_speed_flies_at_the_cruise_speed(hovering: Sim) -> None:
    """DO_REPOSITION with ground speed -1: PX4 flies at MPC_XY_CRUISE (5 m/s), not at
    MPC_XY_VEL_MAX."""
    from sitl.model.geodesy import ned_to_geodetic

    sim = hovering
    n, e = sim.ap.position_ned_m[0] + 150.0, sim.ap.position_ned_m[1]
    lat, lon, _ = ned_to_geodetic(n, e, 0.0, sim.scenario.area.home)
    ack = sim.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, math.nan)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    speeds = []
    for _ in range(200):
        sim.step(0.05)
        speeds.append(math.hypot(*sim.ap.velocity_ned_m_s[:2]))
    cruise = sim.ap.p("MPC_XY_CRUISE")
    assert max(speeds) == pytest.approx(cruise, abs=0.3)


EXTREME = st.sampled_from(
    [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1.0, 1e38, -1e38, 3.4e38, 1e-45, 2**31,
     -(2**31), 65535.0, 1e12, 41.178, -8.596, 90.0, -180.0, 4.0, 6.0]
)  # fmt: skip
COMMANDS = st.sampled_from([192, 21, 179, 511, 512, 178, 22, 176, 300, 224, 193, 520, 519])
INT32 = st.sampled_from([0, 1, -1, 0x7FFFFFFF, -(2**31), 411780000, -85960000, 900000000])


@pytest.fixture(scope="module")
def fuzzed() -> Iterator[Sim]:
    sim = Sim(strict=True)  # a handler that raises fails the test
    try:
        sim.fly_to_altitude(20.0)
        yield sim
    finally:
        sim.close()


def assert_sane(sim: Sim) -> None:
    ap = sim.ap
    pos, vel = np.asarray(ap.position_ned_m), np.asarray(ap.velocity_ned_m_s)
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
    assert np.all(np.abs(pos[:2]) <= REACH_M + 100.0)
    assert math.hypot(vel[0], vel[1]) <= ap.p("MPC_XY_VEL_MAX") + 0.5
    assert np.all(np.isfinite(ap.home_ned_m)) and np.all(np.isfinite(ap.hold_ned_m))


@pytest.mark.property
@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    command=COMMANDS,
    params=st.lists(EXTREME, min_size=7, max_size=7),
    as_int=st.booleans(),
    xy=st.tuples(INT32, INT32),
    frame=st.sampled_from([0, 3, 6, 5, 1, 11]),
)
def test_extreme_values_never_break_the_vehicle(
    fuzzed: Sim, command: int, params: list[float], as_int: bool, xy: tuple[int, int], frame: int
) -> None:
    sim = fuzzed
    if command == M.MAV_CMD_SET_MESSAGE_INTERVAL and params[0] in (0.0, 33.0, -0.0):
        params[0] = 245.0  # switching off the telemetry checked below is a legitimate request
    if as_int:
        sim.mav.command_int_send(1, 1, frame, command, 0, 0, *params[:4], *xy, params[6])
    else:
        sim.mav.command_long_send(1, 1, command, 0, *params)
    sim.step(0.2)
    got = sim.drain()
    assert any(m.get_type() == "COMMAND_ACK" and m.command == command for m in got)
    assert any(m.get_type() == "GLOBAL_POSITION_INT" for m in got), "telemetry stopped"
    assert sim.ep.status.handler_errors == 0
    assert_sane(sim)
    if not (sim.ap.armed and sim.ap.in_air):  # a legitimate land or disarm: fly again
        sim.until(lambda: not sim.ap.in_air, 120)
        sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        sim.fly_to_altitude(20.0)
