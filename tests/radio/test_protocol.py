"""The exchange itself over loopback UDP: collisions, out-of-range beacons, the real-time beacon
window, ACK bookkeeping, resends, heartbeats, and timeouts that never hang."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common

from autopilot_bridge.clock import ManualClock
from autopilot_bridge.connection import is_autopilot_heartbeat
from autopilot_bridge.radio import RadioClient
from mavproto.radio_dialect import RADIO_COMPID
from sitl.clock import LockstepClock
from sitl.model.interface import NO_SENSOR
from sitl.model.world import COLLIDED, IDLE, OUT_OF_RANGE, SUCCESS
from tests.harness.radio import FakeFleet, clients, scenario, serving, wait_until


class Parked(FakeFleet):
    """Every UAV hovering at a given point."""

    def __init__(self, sc, points) -> None:
        super().__init__(sc)
        self.points = np.asarray(points, dtype=float)

    def state(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        pos = np.zeros((len(self.points), 3))
        pos[:, :2] = self.points
        pos[:, 2] = -self.altitude
        return pos, np.zeros_like(pos)


@pytest.mark.timeout(20)
def test_collision_and_out_of_range() -> None:
    sc = scenario("demo", 10)
    with serving(sc, Parked(sc, [[60, 60], [60, 60], [60, 60]])) as ep:
        cs = clients(ep)
        scans = [c.scan(0) for c in cs]
        assert all(s is not None for s in scans)
        best = int(np.argmax(scans[0].channel_gain_db))
        far = int(np.flatnonzero(~scans[2].in_range)[0])
        assert scans[0].in_range[best] and np.isneginf(scans[2].channel_gain_db[far])
        beacons = [cs[0].beacon(0, best, 1), cs[1].beacon(0, best, 1), cs[2].beacon(0, far, 1)]
        replies = [c.await_reply(0, b) for c, b in zip(cs, beacons, strict=True)]
        assert all(r is not None for r in replies)
        out = [r.status.outcome for r in replies]
        assert out[1] == COLLIDED and out[2] == OUT_OF_RANGE and out[0] not in (COLLIDED, IDLE)
        rec = ep.records[0]
        assert rec.result.outcome[0].tolist() == out
        assert int(rec.result.collisions[0]) == 1
        assert [r.data is not None for r in replies] == [out[0] == SUCCESS, False, False]
        assert all(r.status.beacon_received for r in replies)
        for c in cs:
            c.close()


@pytest.mark.timeout(20)
def test_realtime_window_closes_without_a_silent_companion() -> None:
    """Real-time frames (lockstep=False) on a clock the test moves: a frame without every
    beacon waits exactly until its beacon window closes, then resolves the silent UAV idle;
    a beacon after that is late, and the frames move on with the clock alone."""
    sc = scenario("demo", 20)
    dt = sc.time.dt_frame_s
    clock = LockstepClock()
    with serving(sc, FakeFleet(sc), clock, lockstep=False) as ep:
        window = ep.engine.window_fraction * dt
        cs = clients(ep, timeout_s=1.0)
        scans = [c.scan(0) for c in cs]
        assert all(s is not None and s.frame == 0 for s in scans)
        b0 = cs[0].beacon(0, NO_SENSOR, 1)
        b1 = cs[1].beacon(0, int(np.argmax(scans[1].channel_gain_db)), 2)
        assert wait_until(lambda: ep.stats.beacons == 2)
        clock.advance(window - 1e-6)  # just before the window closes
        cs[0].send(b0)  # a duplicate: once it is counted, the endpoint has seen this time
        assert wait_until(lambda: ep.stats.duplicate_beacons == 1)
        assert ep.records == []  # UAV 2 is silent: the frame waits for its window
        clock.advance(1e-6)
        r0, r1 = cs[0].await_reply(0, b0), cs[1].await_reply(0, b1)
        r2 = cs[2].await_reply(0)  # never beaconed: told once the window closed
        assert r0 is not None and r1 is not None and r2 is not None
        assert r2.status.outcome == IDLE and not r2.status.beacon_received
        assert r0.status.outcome == IDLE and r0.status.beacon_received
        assert [r.frame for r in ep.records] == [0]
        rec = ep.records[0]
        assert rec.beaconed == (True, True, False)
        assert rec.action.sensor[0, 2] == NO_SENSOR
        assert ep.stats.missed_beacons == 1
        # a beacon after the window is late, and the clock moves the frames on by itself
        cs[2].beacon(0, NO_SENSOR, 1)
        assert wait_until(lambda: ep.stats.late_beacons == 1)
        clock.advance(dt - window)
        later = cs[2].scan(1)
        assert later is not None and later.frame == 1
        assert [r.frame for r in ep.records] == [0]  # frame 1 waits for its window again
        for c in cs:
            c.close()


@pytest.mark.timeout(20)
def test_acks_resends_and_duplicates() -> None:
    sc = scenario("demo", 10)
    clock = LockstepClock()
    with serving(sc, Parked(sc, [[300, 300], [100, 500], [500, 100]]), clock) as ep:
        cs = clients(ep)
        delivered = 0
        for k in range(4):
            scans = [c.scan(k) for c in cs]
            bs = []
            for c, s in zip(cs, scans, strict=True):
                bs.append(c.beacon(k, int(np.argmax(s.channel_gain_db)), 1))
                if c is cs[0]:
                    c.send(bs[0])  # a duplicate beacon: idempotent
            replies = [c.await_reply(k, b) for c, b in zip(cs, bs, strict=True)]
            assert all(r is not None for r in replies)
            if replies[0].data is not None:  # UAV 0 ACKs, the others never do
                cs[0].ack(replies[0].data)
            delivered += sum(r.data is not None for r in replies)
            # the reply was lost? the beacon again makes the radio resend the same result
            again = cs[1].await_reply(k, cs[1].beacon(k, 0, 1), timeout_s=1.0)
            assert again is not None and again.status == replies[1].status
            clock.advance(1.0)
        uav0_deliveries = sum(1 for r in ep.records if r.result.outcome[0, 0] == SUCCESS)
        assert wait_until(lambda: ep.stats.acked == uav0_deliveries)  # UAV 0's ACKs are in
        st = ep.stats
        assert st.duplicate_beacons == 4 and st.resends >= 4
        assert st.deliveries == delivered > 0
        ep.engine.flush_acks()
        assert st.acked + st.unacked == st.deliveries
        assert st.unacked == sum(1 for r in ep.records for o in r.result.outcome[0, 1:] if o == 1)
        for c in cs:
            c.close()


@pytest.mark.timeout(20)
def test_heartbeat_is_not_an_autopilot() -> None:
    sc = scenario("demo", 10)
    with serving(sc, FakeFleet(sc), heartbeat_period_s=0.05) as ep:
        host, port = ep.addresses[1]
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.settimeout(0.2)
        s.bind(("127.0.0.1", 0))
        c = RadioClient(f"udpout://{host}:{port}", sysid=2)
        s.sendto(c.d.MAVLink_uasnet_survey_request_message(0).pack(c.tx), (host, port))
        parser = common.MAVLink(None)
        hb = None
        deadline = time.monotonic() + 3.0
        while hb is None and time.monotonic() < deadline:
            try:
                data = s.recv(4096)
            except TimeoutError:
                continue
            if data[7:10] == b"\0\0\0":
                hb = parser.parse_buffer(data)[0]
        assert hb is not None
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (2, RADIO_COMPID)
        assert hb.autopilot == common.MAV_AUTOPILOT_INVALID
        assert hb.type == common.MAV_TYPE_GENERIC
        assert not hb.base_mode & common.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not is_autopilot_heartbeat(hb)  # the bridge's vehicle watchdog ignores it
        s.close()
        c.close()


@pytest.mark.timeout(10)
def test_client_never_hangs_without_a_radio() -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))  # a port nobody answers on
    port = s.getsockname()[1]
    clock = ManualClock()  # waits move it at once: the timeouts are what ends each call
    c = RadioClient(f"udpout://127.0.0.1:{port}", sysid=1, timeout_s=0.3, clock=clock)
    assert c.survey() is None
    assert c.scan(0) is None
    assert c.await_reply(0, c.beacon(0, NO_SENSOR, 1)) is None
    assert clock.now() == pytest.approx(3 * 0.3)  # each call gave up at its timeout
    assert c.stats.timeouts == 3
    c.close()
    s.close()


@pytest.mark.timeout(20)
def test_episode_end() -> None:
    sc = scenario("demo", 2)
    clock = LockstepClock()
    with serving(sc, FakeFleet(sc), clock) as ep:
        cs = clients(ep, timeout_s=0.3)
        for k in range(2):
            bs = [c.beacon(k, NO_SENSOR, 1) for c in cs]
            assert all(c.await_reply(k, b) is not None for c, b in zip(cs, bs, strict=True))
            clock.advance(1.0)
        assert cs[0].scan(2) is None
        assert ep.done and len(ep.records) == 2
        for c in cs:
            c.close()


def test_port_in_use_and_non_loopback_are_clear_errors() -> None:
    from sitl.radio.endpoint import RadioConfig, RadioEndpoint, RadioError

    sc = scenario("demo", 2)
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    with pytest.raises(RadioError, match=f"cannot bind radio 0 to 127.0.0.1:{port}"):
        RadioEndpoint(sc, FakeFleet(sc), LockstepClock(), RadioConfig(base_port=port))
    busy.close()
    with pytest.raises(RadioError, match="loopback only"):
        RadioEndpoint(sc, FakeFleet(sc), LockstepClock(), RadioConfig(bind_address="0.0.0.0"))


@pytest.mark.timeout(10)
def test_client_without_anyone_listening() -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody on the port: ICMP port unreachable comes back
    clock = ManualClock()
    c = RadioClient(f"udpout://127.0.0.1:{port}", sysid=1, timeout_s=0.3, clock=clock)
    assert c.scan(0) is None  # the ICMP errors are no exception, the timeout holds
    assert clock.now() == pytest.approx(0.3)
    c.close()


def test_client_url_errors() -> None:
    from autopilot_bridge.errors import UrlError

    with pytest.raises(UrlError, match="udpout"):
        RadioClient("udpin://0.0.0.0:24600", sysid=1)
    with pytest.raises(UrlError):
        RadioClient("udpout://127.0.0.1:notaport", sysid=1)


@pytest.mark.timeout(20)
def test_a_common_dialect_client_sees_a_peripheral() -> None:
    """pymavlink's mavutil with the common dialect: heartbeats come through, the radio's own
    messages are unknown ids it skips, nothing breaks."""
    from pymavlink import mavutil

    sc = scenario("demo", 10)
    with serving(sc, FakeFleet(sc), heartbeat_period_s=0.05) as ep:
        host, port = ep.addresses[0]
        conn = mavutil.mavlink_connection(f"udpout:{host}:{port}", dialect="common")
        try:
            conn.mav.heartbeat_send(6, 8, 0, 0, 4)  # a GCS says hello: now a peer
            conn.mav.ping_send(1, 0, 0, 0)  # common messages are ignored by the radio
            radio = RadioClient(f"udpout://{host}:{port}", sysid=1)
            scan = radio.d.MAVLink_uasnet_radio_scan_message(0).pack(radio.tx)
            conn.write(scan)  # the radio answers with its own messages: unknown to this client
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
            assert hb is not None and hb.get_srcComponent() == RADIO_COMPID
            assert hb.autopilot == common.MAV_AUTOPILOT_INVALID
            radio.close()
        finally:
            conn.close()
        assert ep.stats.scans == 1
