"""What any sender on the network can do to a vehicle's links (issue 9): a partial or
garbage datagram costs only itself, garbage earns no telemetry, what cannot be read is
counted, and a signed frame is accepted once per vehicle, whichever link it comes in on.
All in lockstep: the datagrams are on the socket before the fleet's next physics step."""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import common as mav

from mavproto.framing import split_frames
from sitl.mavlink.link import PEER_TIMEOUT_S
from tests.harness.sitl import M, Sim

pytestmark = [pytest.mark.conformance, pytest.mark.timeout(60)]
KEY = bytes(range(32))
STEP_S = 0.01  # one physics step at the default 100 Hz


def api_address(sim: Sim) -> tuple[str, int]:
    return sim.ep.links[0].local


def arm_long() -> mav.MAVLink_message:
    return mav.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )


def acked_in_one_step(sim: Sim) -> bool:
    sim.step(STEP_S)
    return any(m.get_type() == "COMMAND_ACK" for m in sim.drain())


@pytest.mark.parametrize(
    "garbage",
    [b"\xfd\xff", b"\xfd", b"\xfe\xff\x00", b"\x00" * 300, b"\xfd\x09" + b"\x00" * 5,
     bytes(range(256))],
    ids=["v2-header-255", "magic-only", "v1-header", "zeros", "short-v2", "ramp"],
)  # fmt: skip
def test_one_malformed_datagram_does_not_delay_the_next_command(make_sim, garbage: bytes) -> None:
    sim = make_sim()
    sim.clear()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
        intruder.sendto(garbage, api_address(sim))
    sim.mav.send(arm_long())  # from the client, right after
    assert acked_in_one_step(sim), "the command after one bad datagram was not answered"
    assert sim.ap.armed


def test_a_repeated_tiny_datagram_blocks_nothing(make_sim) -> None:
    sim = make_sim()
    sim.clear()
    acked = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
        for _ in range(16):
            intruder.sendto(b"\xfd\xff", api_address(sim))
            sim.mav.send(mav.MAVLink_command_long_message(
                1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0))  # fmt: skip
            acked += acked_in_one_step(sim)
    assert acked == 16


def test_a_flood_of_garbage_drains_and_the_next_command_is_answered(make_sim) -> None:
    sim = make_sim()
    sim.clear()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
        for i in range(20_000):
            intruder.sendto(bytes([0xFD, i % 256]) + b"\x55" * (i % 40), api_address(sim))
    # the socket holds what the kernel buffered of the flood; the vehicle reads up to
    # MAX_DATAGRAMS_PER_POLL a step, so the client's retries get through within the steps
    # that take, 0.5 s of simulated time at most
    answered_at = None
    for step in range(50):
        sim.mav.send(arm_long())
        if acked_in_one_step(sim):
            answered_at = step
            break
    assert answered_at is not None, "no ACK within 0.5 s of simulated time after the flood"
    assert sim.ep.status.bad_frames >= 1


def test_what_cannot_be_read_is_counted_in_sys_status(make_sim) -> None:
    sim = make_sim()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
        for _ in range(25):
            intruder.sendto(b"\xfd\xff\x00", api_address(sim))
        frame = bytearray(arm_long().pack(mav.MAVLink(None, 255, 190)))
        frame[-1] ^= 0xFF  # a whole frame with a bad checksum
        intruder.sendto(bytes(frame), api_address(sim))
    sim.step(0.05)
    assert sim.ep.status.bad_frames == 26
    sim.clear()
    st = sim.wait("SYS_STATUS")
    assert st.errors_count4 == 26 and st.errors_comm >= 26


def test_garbage_earns_no_telemetry_and_silent_peers_expire(make_sim) -> None:
    sim = make_sim()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
        peer.bind(("127.0.0.1", 0))
        peer.setblocking(False)

        def received() -> int:
            n = 0
            while True:
                try:
                    peer.recvfrom(4096)
                except BlockingIOError:
                    return n
                n += 1

        peer.sendto(b"\x00", api_address(sim))
        sim.step(1.0)
        assert received() == 0, "a garbage byte earned telemetry"
        assert peer.getsockname() not in sim.ep.links[0].peers
        hb = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav.MAVLink(None, 250, 190))
        peer.sendto(hb, api_address(sim))
        sim.step(1.0)
        assert received() > 10  # a real client: telemetry flows to it
        sim.step(PEER_TIMEOUT_S + 1.0)  # it goes silent ...
        received()
        sim.step(1.0)
        assert received() == 0  # ... and is forgotten


def test_a_signed_frame_is_accepted_once_across_the_vehicles_links(make_sim) -> None:
    sim = make_sim(key=KEY, client_key=KEY)
    api, gcs = sim.ep.links[0], sim.ep.links[1]
    frame = arm_long().pack(sim.mav)
    sim.conn.write(frame)
    assert acked_in_one_step(sim) and sim.ap.armed
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert not sim.ap.armed
    rejected = sim.ep.status.rejected_signing
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as replayer:
        replayer.sendto(frame, gcs.local)  # the very same bytes, on the other link
    sim.step(0.2)
    assert not sim.ap.armed
    assert sim.ep.status.rejected_signing == rejected + 1
    assert api.verifier is gcs.verifier


def test_split_frames_takes_whole_frames_only() -> None:
    tx = mav.MAVLink(None, 1, 1)
    a = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(tx)
    b = arm_long().pack(tx)
    assert split_frames(a + b) == [bytearray(a), bytearray(b)]
    assert split_frames(a + b[:-1]) is None
    assert split_frames(a + b"\x00") is None
    assert split_frames(b"") is None
