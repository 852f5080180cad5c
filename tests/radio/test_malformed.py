"""Malformed, unknown and invalid messages are counted and ignored; nothing crashes, and the
exchange goes on as if they had not been sent."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import common

from mavproto.radio_dialect import load_dialect
from sitl.clock import LockstepClock
from sitl.model.interface import NO_SENSOR
from sitl.radio.wire import Wire
from tests.harness.radio import FakeFleet, clients, scenario, serving


def _garbage(d, J: int) -> list[bytes]:
    w = Wire(d, 1, 191)
    good = w.pack(d.MAVLink_uasnet_radio_scan_message(0))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(good)
    unknown[7:10] = (43000).to_bytes(3, "little")
    ping = w.pack(common.MAVLink_ping_message(1, 2, 0, 0))
    hb = w.pack(common.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    return [
        b"",
        b"\x00" * 3,
        b"hello radio",
        bytes(range(256)) * 4,
        good[:7],  # truncated header
        good[:-3],  # truncated body
        bytes(bad_crc),
        bytes(unknown),
        b"\xfe\x09\x00\x01\x01\x00" + b"\x00" * 11,  # a MAVLink 1 frame with a bad CRC
        ping,
        hb,
    ]


def _invalid_beacons(d, J: int, aoi: bool) -> list:
    msgs = [
        d.MAVLink_uasnet_beacon_message(0, J + 5, 1, 0.0, 0.0, 0.0),  # no such sensor
        d.MAVLink_uasnet_beacon_message(0, 65534, 1, 0.0, 0.0, 0.0),
    ]
    if aoi:
        msgs.append(d.MAVLink_uasnet_beacon_message(0, 0, 5, 0.0, math.nan, 0.0))
        msgs.append(d.MAVLink_uasnet_beacon_message(0, 0, 5, 0.0, math.inf, 1.0))
    else:
        msgs.append(d.MAVLink_uasnet_beacon_message(0, 0, 0, 0.0, 0.0, 0.0))  # modulation 0
        msgs.append(d.MAVLink_uasnet_beacon_message(0, 0, 9, 0.0, 0.0, 0.0))
    return msgs


@pytest.mark.timeout(20)
@pytest.mark.parametrize("name", ["demo", "mfhppo_paper"])
def test_malformed_and_invalid_are_ignored(name: str) -> None:
    sc = scenario(name, 5)
    d = load_dialect()
    clock = LockstepClock()
    with serving(sc, FakeFleet(sc), clock) as ep:
        cs = clients(ep)
        J = sc.sensors.count
        attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        attacker.bind(("127.0.0.1", 0))
        w = Wire(d, 1, 191)
        for addr in ep.addresses:
            for data in _garbage(d, J):
                attacker.sendto(data, addr)
            for m in _invalid_beacons(d, J, sc.problem.value == "aoi"):
                attacker.sendto(w.pack(m), addr)
            attacker.sendto(w.pack(d.MAVLink_uasnet_data_ack_message(0, 3, 1)), addr)  # stray
        first = cs[0].beacon(0, NO_SENSOR, 1)  # UAV 0 beacons before the attacker's beacons
        for addr in ep.addresses:
            for m in _invalid_beacons(d, J, sc.problem.value == "aoi"):
                attacker.sendto(w.pack(m), addr)
        for c in cs:  # garbage at the companions too
            for data in _garbage(d, J):
                attacker.sendto(data, c.sock.getsockname())
        scans = [c.scan(0) for c in cs]
        assert all(s is not None and s.frame == 0 for s in scans)
        bs = [first] + [c.beacon(0, NO_SENSOR, 1) for c in cs[1:]]
        replies = [c.await_reply(0, b) for c, b in zip(cs, bs, strict=True)]
        assert all(r is not None and r.status.beacon_received for r in replies)
        st = ep.stats
        assert st.invalid_beacons == 4 * len(cs) + 4 * (len(cs) - 1)
        assert st.duplicate_beacons == 4  # after UAV 0's own beacon: duplicates, and ignored
        assert st.stray_acks == len(cs)
        assert st.frames == 1 and st.missed_beacons == 0
        for ws in ep.wire_stats:
            assert ws.parse_errors >= 5 and ws.unknown_ids >= 1
        assert all(c.stats.ignored > 0 for c in cs)
        # the invalid beacons changed nothing: every UAV's frame is its own 'none'
        assert ep.records[0].action.sensor.tolist() == [[NO_SENSOR] * len(cs)]
        assert np.all(ep.records[0].result.outcome == 0)
        attacker.close()
        for c in cs:
            c.close()
