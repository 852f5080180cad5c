"""Bad input: random bytes, mutated / truncated frames, bad CRC, unknown ids, foreign systems,
floods, and well-formed messages with random field values. The vehicle must ignore what it
must, keep flying and heartbeating, and never crash."""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from tests.harness.sitl import M, Sim

pytestmark = [pytest.mark.conformance, pytest.mark.timeout(120)]
HANDLED = [
    mav.MAVLink_command_long_message,
    mav.MAVLink_command_int_message,
    mav.MAVLink_set_position_target_local_ned_message,
    mav.MAVLink_set_position_target_global_int_message,
    mav.MAVLink_set_mode_message,
    mav.MAVLink_param_request_list_message,
    mav.MAVLink_param_request_read_message,
    mav.MAVLink_param_set_message,
    mav.MAVLink_mission_count_message,
    mav.MAVLink_mission_item_int_message,
    mav.MAVLink_mission_item_message,
    mav.MAVLink_mission_request_list_message,
    mav.MAVLink_mission_request_int_message,
    mav.MAVLink_mission_request_message,
    mav.MAVLink_mission_clear_all_message,
    mav.MAVLink_mission_ack_message,
    mav.MAVLink_mission_set_current_message,
    mav.MAVLink_timesync_message,
    mav.MAVLink_file_transfer_protocol_message,
    mav.MAVLink_heartbeat_message,
]
SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 1e-45]
INTERESTING_CMDS = [400, 22, 21, 20, 300, 176, 511, 510, 512, 520, 192, 178, 179, 224, 193]


def random_value(rng: random.Random, fmt: str) -> object:
    if fmt in "fd":
        return rng.choice(SPECIAL_FLOATS) if rng.random() < 0.3 else rng.uniform(-1e6, 1e6)
    if fmt == "c" or fmt == "s":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 17)))
    bits = {"b": 8, "B": 8, "h": 16, "H": 16, "i": 32, "I": 32, "q": 64, "Q": 64}[fmt]
    signed = fmt.islower()
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    return rng.choice([lo, hi, 0, 1, rng.randint(lo, hi)])


def random_message(rng: random.Random, cls: type) -> mav.MAVLink_message:
    args = []
    for name in cls.fieldnames:
        ftype = cls.fieldtypes[cls.fieldnames.index(name)]
        length = (
            cls.array_lengths[cls.ordered_fieldnames.index(name)]
            if name in cls.ordered_fieldnames
            else 0
        )
        code = {
            "float": "f",
            "double": "d",
            "char": "s",
            "int8_t": "b",
            "uint8_t": "B",
            "int16_t": "h",
            "uint16_t": "H",
            "int32_t": "i",
            "uint32_t": "I",
            "int64_t": "q",
            "uint64_t": "Q",
            "uint8_t_mavlink_version": "B",
        }[ftype]
        if code == "s":
            args.append(random_value(rng, "s")[: max(length, 1)])
        elif length:
            args.append([random_value(rng, code) for _ in range(length)])
        else:
            args.append(random_value(rng, code))
    msg = cls(*args)
    if hasattr(msg, "target_system") and rng.random() < 0.8:
        msg.target_system = 1
    if hasattr(msg, "target_component") and rng.random() < 0.8:
        msg.target_component = 1
    if hasattr(msg, "command") and rng.random() < 0.7:
        msg.command = rng.choice(INTERESTING_CMDS)
    return msg


def pack(sim: Sim, msg: mav.MAVLink_message) -> bytes:
    try:
        return msg.pack(sim.mav)
    except (struct.error, TypeError, ValueError, OverflowError):
        return b""


def assert_alive(sim: Sim, alt: float) -> None:
    sim.clear()
    assert sim.wait("HEARTBEAT", timeout_s=1.5)
    assert sim.ap.in_air and abs(sim.ap.height_m - alt) < 1.0
    ack = sim.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED


@pytest.fixture
def hovering(make_sim) -> Sim:
    sim = make_sim(strict=False)
    sim.fly_to_altitude(10.0)
    sim.set_param("COM_DISARM_PRFLT", -1)
    return sim


def test_random_bytes_truncated_and_bad_crc(hovering: Sim) -> None:
    sim = hovering
    rng = random.Random(1234)
    good = [
        pack(sim, mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)),
        pack(sim, mav.MAVLink_param_request_read_message(1, 1, b"COM_OF_LOSS_T", -1)),
        pack(sim, mav.MAVLink_command_long_message(1, 1, 511, 0, 33, 1e5, 0, 0, 0, 0, 0)),
    ]
    sock = sim.conn.port
    addr = sim.ep.links[0].local
    for i in range(4000):
        kind = i % 5
        if kind == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 300)))
        elif kind == 1:
            f = bytearray(rng.choice(good))
            for _ in range(rng.randrange(1, 4)):
                f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)
            data = bytes(f)
        elif kind == 2:
            f = rng.choice(good)
            data = f[: rng.randrange(1, len(f))]
        elif kind == 3:
            f = bytearray(rng.choice(good))
            f[-1] ^= 0xFF  # bad CRC
            data = bytes(f)
        else:
            # unknown message id with a plausible header
            data = bytes([0xFD, 4, 0, 0, 1, 255, 190, 0x39, 0x30, 0x00, 1, 2, 3, 4, 0, 0])
        sock.sendto(data, addr)
        if i % 200 == 0:
            sim.step(0.02)
    sim.step(0.5)
    assert_alive(sim, 10.0)
    assert sim.ep.links[0].stats.parse_errors > 0


def test_foreign_systems_and_flood(hovering: Sim) -> None:
    sim = hovering
    sock, addr = sim.conn.port, sim.ep.links[0].local
    arm_other = mav.MAVLink_command_long_message(9, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
    frames = [pack(sim, arm_other)] * 3000
    frames += [pack(sim, mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))] * 3000
    for f in frames:
        sock.sendto(f, addr)
    sim.step(2.0)
    assert_alive(sim, 10.0)
    assert sim.ap.armed
    # the kernel drops what overflows the socket buffer; what got in was ignored
    assert sim.ep.status.foreign > 200


def test_well_formed_messages_with_random_fields(hovering: Sim) -> None:
    sim = hovering
    rng = random.Random(99)
    sock, addr = sim.conn.port, sim.ep.links[0].local
    for i in range(3000):
        cls = rng.choice(HANDLED)
        msg = random_message(rng, cls)
        if isinstance(
            msg, mav.MAVLink_command_long_message | mav.MAVLink_command_int_message
        ) and msg.command in (400, 21, 20, 176, 300, 192, 193, 224):
            continue  # those are legitimate ways to end the hover; checked elsewhere
        if isinstance(msg, mav.MAVLink_set_mode_message | mav.MAVLink_param_set_message):
            continue
        data = pack(sim, msg)
        if data:
            sock.sendto(data, addr)
        if i % 50 == 0:
            sim.step(0.02)
    sim.step(1.0)
    if sim.ap.mode.name != "AUTO_LOITER":
        sim.set_mode(4, 3)
    assert sim.ap.armed
    assert sim.ep.status.handler_errors == 0, "a handler raised on well-formed input"
    sim.clear()
    assert sim.wait("HEARTBEAT", timeout_s=1.5)


@pytest.fixture(scope="module")
def shared_sim() -> Iterator[Sim]:
    s = Sim(strict=True)
    try:
        yield s
    finally:
        s.close()


@pytest.mark.property
@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.binary(min_size=0, max_size=400))
def test_property_any_datagram_is_survivable(shared_sim: Sim, data: bytes) -> None:
    sim = shared_sim
    sim.conn.port.sendto(data, sim.ep.links[0].local)
    sim.step(0.02)
    assert sim.ep.status.handler_errors == 0
    sim.drain()
