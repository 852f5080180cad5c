"""The lockstep hub (sitl.lockstep) and the companion's LockstepClock, over real loopback UDP.

An in-process fleet driven by a LockstepHub in a thread; companions are raw UDP sockets
speaking the text protocol, or the bridge's LockstepClock."""

from __future__ import annotations

import socket
import threading
from collections.abc import Iterator
from typing import Any

import pytest

from autopilot_bridge.lockstep import LockstepClock, LockstepError
from sitl.fleet import Fleet, FleetConfig
from sitl.fleet_radio import FleetRadioConfig
from sitl.lockstep import LockstepHub, bind_control
from tests.harness.ports import free_udp_block
from tests.harness.sitl import make_scenario

pytestmark = pytest.mark.timeout(60)


class HubRig:
    def __init__(self, count: int = 2, expected: int = 2, radio: bool = False, **hub: Any) -> None:
        taken: set[int] = set()
        cfg = FleetConfig(api_base_port=free_udp_block(count, taken), api_local_base=0,
                          gcs_link=False)  # fmt: skip
        radio_cfg = FleetRadioConfig(base_port=0, start="now") if radio else None
        self.fleet = Fleet(make_scenario(count=count), cfg, radio=radio_cfg)
        self.sock = bind_control("127.0.0.1", 0)
        self.port = self.sock.getsockname()[1]
        self.hub = LockstepHub(self.fleet, self.sock, expected, **hub)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self.hub.serve, args=(self._stop.is_set,),
                                       daemon=True)  # fmt: skip
        self.thread.start()
        self.clients: list[socket.socket] = []

    def client(self) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.connect(("127.0.0.1", self.port))
        s.settimeout(2.0)
        self.clients.append(s)
        return s

    def close(self) -> None:
        self._stop.set()
        self.thread.join(5)
        for s in self.clients:
            s.close()
        self.sock.close()
        self.fleet.close()


@pytest.fixture
def rig() -> Iterator[HubRig]:
    r = HubRig()
    yield r
    r.close()


def ask(s: socket.socket, text: str, timeout_s: float = 2.0) -> str | None:
    s.send(text.encode())
    return reply(s, timeout_s)


def reply(s: socket.socket, timeout_s: float = 2.0) -> str | None:
    s.settimeout(timeout_s)
    try:
        return s.recv(256).decode()
    except TimeoutError:
        return None


def t_of(text: str | None) -> float:
    assert text is not None and text.startswith("time "), text
    return float(text.split()[1])


def test_time_waits_for_every_expected_companion(rig: HubRig) -> None:
    a, b = rig.client(), rig.client()
    assert t_of(ask(a, "hello 0")) == 0.0
    assert ask(a, "wait 1.0", timeout_s=0.3) is None  # companion 1 has not come
    assert rig.fleet.time_s == 0.0
    assert t_of(ask(b, "hello 1")) == 0.0
    b.send(b"wait 1.0")
    woken = [t_of(reply(a)), t_of(reply(b))]
    # woken by the first telemetry (a heartbeat at the first step), not at 1.0
    assert woken[0] == woken[1] == pytest.approx(rig.fleet.physics_step_s)


def sleeper(s: socket.socket, stop: threading.Event) -> threading.Thread:
    """A companion that always waits long and goes back to waiting whenever it is woken."""

    def run() -> None:
        s.send(b"wait 100.0")
        while not stop.is_set():
            got = reply(s, 0.05)
            if got is not None:
                s.send(b"wait 100.0")

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def test_a_wait_ends_at_its_time_or_when_something_arrives(rig: HubRig) -> None:
    a, b = rig.client(), rig.client()
    ask(a, "hello 0")
    ask(b, "hello 1")
    stop = threading.Event()
    th = sleeper(b, stop)
    try:
        t = 0.0
        for _ in range(30):  # a wakes at every message its vehicle sends, or at its time
            t_new = t_of(ask(a, f"wait {t + 0.05!r}"))
            assert t < t_new <= t + 0.05 + 1e-9
            t = t_new
        # "wait U" with U in the past still lasts one physics step
        t_new = t_of(ask(a, f"wait {t - 1.0!r}"))
        assert t_new == pytest.approx(t + rig.fleet.physics_step_s)
    finally:
        stop.set()
        th.join(2)


def test_a_dropped_or_departed_companion_no_longer_holds_time(rig: HubRig) -> None:
    a, b = rig.client(), rig.client()
    ask(a, "hello 0")
    ask(b, "hello 1")
    assert ask(a, "wait 0.5", timeout_s=0.3) is None  # b is awake: time stands
    driver = rig.client()
    assert (ask(driver, "drop 1") or "").startswith("ok ")
    assert t_of(reply(a)) > 0.0
    assert rig.hub.stats.dropped == [(1, "dropped by the mission")]
    b.send(b"bye")  # already dropped: nothing changes
    a.send(b"wait 2.0")
    assert 0.0 < t_of(reply(a)) <= 2.0


def test_a_silent_companion_is_dropped() -> None:
    r = HubRig(silence_s=0.3)
    try:
        a, b = r.client(), r.client()
        ask(a, "hello 0")
        ask(b, "hello 1")  # ... and never waits
        assert t_of(ask(a, "wait 0.2", timeout_s=3.0)) > 0.0
        assert r.hub.stats.dropped[0][0] == 1 and "silent" in r.hub.stats.dropped[0][1]
    finally:
        r.close()


def test_bad_commands_get_clear_errors(rig: HubRig) -> None:
    s = rig.client()
    assert ask(s, "wait 1.0") == "error not a companion: send 'hello K' first"
    assert ask(s, "hello 7") == "error UAV index 7 is not in 0..1"
    assert (ask(s, "hello x") or "").startswith("error hello needs a UAV index")
    assert (ask(s, "step 1") or "").startswith("error time is driven by the companions")
    assert (ask(s, "fly me to the moon") or "").startswith("error unknown command")
    assert ask(s, "time") == "ok 0.0"
    assert ask(s, "fault 1 loss 0.3 API") == "ok 0.0"  # link faults work here too
    assert rig.fleet.endpoints[1].links[0].faults.loss == 0.3
    assert rig.fleet.endpoints[0].links[0].faults.loss == 0.0
    assert ask(s, "fault 1 clear") == "ok 0.0"
    assert rig.fleet.endpoints[1].links[0].faults.loss == 0.0
    assert (ask(s, "fault 1 loss 0.3 RADIO") or "").startswith("error link must be API or GCS")
    ask(s, "hello 0")
    assert (ask(s, "wait soon") or "").startswith("error wait needs a simulated time")


def test_lockstep_clock_runs_on_the_fleets_time() -> None:
    r = HubRig(count=1, expected=1)
    try:
        woke: list[float] = []
        with LockstepClock(("127.0.0.1", r.port), 0) as clock:
            clock.after_wake.append(lambda: woke.append(clock.now()))
            assert clock.now() == 0.0
            while clock.now() < 1.0:
                before = clock.now()
                clock.wait(0.25)
                assert before < clock.now() <= before + 0.25 + 1e-9
            assert r.fleet.time_s == clock.now() and woke[-1] == clock.now()
        r.thread.join(0.2)
        assert r.hub.stats.dropped == [(0, "left")]
    finally:
        r.close()


def test_lockstep_clock_without_a_fleet_fails_clearly() -> None:
    port = free_udp_block(1)
    with pytest.raises(LockstepError, match=f"127.0.0.1:{port} within 0.5 s"):
        LockstepClock(f"127.0.0.1:{port}", 0, join_timeout_s=0.5)
    with pytest.raises(LockstepError, match="expected HOST:PORT"):
        LockstepClock("udpin://0.0.0.0:5000", 0)


def test_a_radio_frame_every_companion_waits_on_is_forced() -> None:
    r = HubRig(radio=True, radio_wait_s=0.3)
    try:
        a, b = r.client(), r.client()
        ask(a, "hello 0")
        ask(b, "hello 1")
        assert r.fleet.held  # frame 0 began at once and waits for two beacons
        b.send(b"wait 5.0")
        assert ask(a, "wait 5.0", timeout_s=0.15) is None  # nobody beacons: time stands ...
        assert reply(a, 3.0) is not None  # ... until the frame is forced
        assert r.hub.stats.forced_frames == 1
        records = r.fleet.radio.records if r.fleet.radio else []
        assert records[0].beaconed == (False, False)
    finally:
        r.close()


def test_lockstep_clock_reports_a_fleet_that_went_away() -> None:

    r = HubRig(count=1, expected=1)
    clock = LockstepClock(("127.0.0.1", r.port), 0)
    try:
        clock.wait(0.1)
        r.close()  # the fleet process ends: its control port closes
        with pytest.raises(LockstepError, match="is gone"):  # not "did not wake us within"
            clock.wait(0.1)  # (the 120 s wake timeout): the closed port is seen at once
    finally:
        clock.close()
