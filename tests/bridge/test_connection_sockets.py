"""The connection over real loopback sockets and a pty: heartbeat, URLs, signing, link loss."""

from __future__ import annotations

import os
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.clock import ManualClock
from autopilot_bridge.connection import Connection, LinkState
from autopilot_bridge.errors import ConnectionFailed, LinkLost, VehicleNotFound
from tests.harness.bridge import LockstepSim
from tests.harness.ports import free_udp_port

pytestmark = pytest.mark.timeout(60)
M = mavlink
KEY = bytes(range(1, 33))


def read_messages(sock: socket.socket, timeout_s: float = 1.0) -> list[mavlink.MAVLink_message]:
    sock.settimeout(timeout_s)
    parser = mavlink.MAVLink(None)
    try:
        data, _ = sock.recvfrom(4096)
    except TimeoutError:
        return []
    return parser.parse_buffer(data) or []


def test_heartbeat_out_as_onboard_computer_at_1_hz() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        clock = ManualClock()
        conn = Connection(f"udpout://127.0.0.1:{s.getsockname()[1]}", clock=clock)
        try:
            conn.spin_once()
            (hb,) = read_messages(s)
            assert hb.get_type() == "HEARTBEAT" and hb.type == M.MAV_TYPE_ONBOARD_CONTROLLER
            assert hb.autopilot == M.MAV_AUTOPILOT_INVALID
            assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 191)
            clock.advance(0.5)
            conn.spin_once()
            assert read_messages(s, 0.05) == []  # not yet due
            clock.advance(0.5)
            conn.spin_once()
            assert [m.get_type() for m in read_messages(s)] == ["HEARTBEAT"]
        finally:
            conn.close()


def test_udpin_connect_finds_the_vehicle(sim: LockstepSim) -> None:
    v = sim.connect()
    assert (v.conn.target_system, v.conn.target_component) == (1, 1)
    assert v.conn.link_state() is LinkState.CONNECTED
    assert v.state.mode is not None and v.state.mode.name == "AUTO_LOITER"
    assert sim.api_link.stats.received > 0  # our heartbeat and the HOME_POSITION request


def test_udpout_to_the_vehicle_port(sim: LockstepSim) -> None:
    v = sim.connect(sim.vehicle_url)
    assert v.conn.target_system == 1
    assert v.velocity_limits().xy_max_m_s == sim.fleet.limits.v_max_m_s


def test_no_vehicle_is_a_clear_error_not_a_hang() -> None:
    clock = ManualClock()  # its waits move it at once: the timeout is what ends the wait
    conn = Connection(f"udpin://127.0.0.1:{free_udp_port()}", clock=clock)
    try:
        with pytest.raises(
            VehicleNotFound, match=r"no autopilot heartbeat on udpin://127\.0\.0\.1"
        ):
            conn.wait_for_vehicle(0.5)
    finally:
        conn.close()
    assert clock.now() == pytest.approx(0.5, abs=0.1)  # gave up at its timeout


def test_port_in_use_and_missing_serial_device() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        with pytest.raises(ConnectionFailed, match=r"cannot open udpin://127\.0\.0\.1"):
            Connection(f"udpin://127.0.0.1:{s.getsockname()[1]}")
    with pytest.raises(ConnectionFailed, match="/dev/does-not-exist"):
        Connection("serial:///dev/does-not-exist:57600")


def test_serial_link_over_a_pty() -> None:
    master, slave = os.openpty()
    try:
        conn = Connection(f"serial://{os.ttyname(slave)}:57600")
        try:
            vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
            os.write(master, M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(vehicle))
            hb = conn.wait_for_vehicle(2.0)
            assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and conn.target_system == 1
            parsed = mavlink.MAVLink(None).parse_buffer(os.read(master, 4096)) or []
            assert any(m.get_type() == "HEARTBEAT" and m.type == 18 for m in parsed)
        finally:
            conn.close()
    finally:
        os.close(master)
        os.close(slave)


def test_signed_link_works_and_unsigned_commands_are_refused(make_sim) -> None:
    sim = make_sim(key=KEY)
    v = sim.connect(signing_key=KEY)
    assert v.conn.signing and v.arm().accepted
    assert v.conn.stats.rejected_signing == 0
    # a companion without the key earns no telemetry (the vehicle remembers a peer only
    # after an authenticated frame) and its commands are refused
    unsigned = sim.connection(f"udpout://127.0.0.1:{sim.api_link.local[1]}", source_system=2)
    with pytest.raises(VehicleNotFound):
        unsigned.wait_for_vehicle(2.0)
    refused = sim.fleet.endpoints[0].status.rejected_signing
    unsigned.send(mavlink.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    sim.clock.wait(0.2)
    assert sim.ap.armed
    assert sim.fleet.endpoints[0].status.rejected_signing > refused


def test_wrong_key_names_the_signature(make_sim) -> None:
    sim = make_sim(key=KEY)
    with pytest.raises(VehicleNotFound, match="refused for their signature"):
        sim.connect(signing_key=bytes(32), timeout_s=1.0)


def test_link_loss_detected_and_recovered(sim: LockstepSim) -> None:
    v = sim.connect()
    lost: list[float] = []
    v.conn.on_link_lost(lost.append)
    send = sim.api_link.send
    sim.api_link.send = lambda msg: None  # the vehicle's packets stop reaching us
    t0 = sim.fleet.time_s
    assert v.wait_until(lambda: bool(lost), 5.0)
    last_hb = v.conn.watchdog.last_heartbeat_s
    assert last_hb is not None and 3.0 <= lost[0] - last_hb < 3.05  # our 3 s timeout
    assert lost[0] - t0 < 4.1
    assert v.conn.link_state() is LinkState.LOST
    with pytest.raises(LinkLost, match="no heartbeat for more than 3 s"):
        v.conn.ensure_link()
    sim.api_link.send = send
    assert v.wait_until(lambda: v.conn.link_state() is LinkState.CONNECTED, 2.0)
    assert len(lost) == 1
