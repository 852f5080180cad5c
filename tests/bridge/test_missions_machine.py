"""Mission upload/download/clear state machines against a scripted vehicle, with lost messages."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from autopilot_bridge.missions import (
    MissionClear,
    MissionDownload,
    MissionItem,
    MissionTimeouts,
    MissionUpload,
    TransferStatus,
)

pytestmark = pytest.mark.timeout(60)
M = mavlink


def from_vehicle(m: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    m._header = mavlink.MAVLink_header(m.id, srcSystem=1, srcComponent=1)
    return m


class ScriptedVehicle:
    """The vehicle side of the mission protocol, just enough, for one mission type."""

    def __init__(self, items: list[MissionItem] | None = None, nack: int | None = None) -> None:
        self.items = list(items or [])
        self.incoming: list[MissionItem] = []
        self.count = 0
        self.nack = nack
        self.received: list[str] = []

    def handle(self, m: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        t = m.get_type()
        self.received.append(t)
        out: list[mavlink.MAVLink_message] = []
        if t == "MISSION_COUNT":
            self.count, self.incoming = m.count, []
            if m.count == 0:
                self.items = []
                out.append(M.MAVLink_mission_ack_message(255, 191, M.MAV_MISSION_ACCEPTED, 0))
            else:
                out.append(M.MAVLink_mission_request_int_message(255, 191, 0, 0))
        elif t == "MISSION_ITEM_INT":
            if m.seq == len(self.incoming):
                self.incoming.append(MissionItem.from_message(m))
            if len(self.incoming) < self.count:
                out.append(M.MAVLink_mission_request_int_message(255, 191, len(self.incoming), 0))
            elif self.nack is not None:
                out.append(M.MAVLink_mission_ack_message(255, 191, self.nack, 0))
            else:
                self.items = list(self.incoming)
                out.append(M.MAVLink_mission_ack_message(255, 191, M.MAV_MISSION_ACCEPTED, 0))
        elif t == "MISSION_REQUEST_LIST":
            out.append(M.MAVLink_mission_count_message(255, 191, len(self.items), 0))
        elif t == "MISSION_REQUEST_INT":
            if 0 <= m.seq < len(self.items):
                out.append(self.items[m.seq].message(255, 191))
        elif t == "MISSION_CLEAR_ALL":
            self.items = []
            out.append(M.MAVLink_mission_ack_message(255, 191, M.MAV_MISSION_ACCEPTED, 0))
        return [from_vehicle(o) for o in out]


def run(
    machine: MissionUpload | MissionDownload | MissionClear,
    vehicle: ScriptedVehicle,
    loss: float = 0.0,
    seed: int = 0,
    step_s: float = 0.01,
    limit_s: float = 600.0,
) -> float:
    """Exchange messages (each lost with probability `loss`) until the machine is done."""
    rng = random.Random(seed)
    now = 0.0
    to_vehicle = machine.tick(now)
    while not machine.done:
        assert now < limit_s, "the transfer did not terminate"
        replies = []
        for m in to_vehicle:
            if rng.random() >= loss:
                replies += vehicle.handle(m)
        to_vehicle = []
        for r in replies:
            if rng.random() >= loss:
                to_vehicle += machine.on_message(r, now)
        now += step_s
        to_vehicle += machine.tick(now)
    for m in to_vehicle:  # the final ACK of a download
        vehicle.handle(m)
    return now


def plan(n: int) -> list[MissionItem]:
    return [MissionItem.waypoint(47.39 + 1e-4 * i, 8.54, 10.0 + i) for i in range(n)]


def test_upload_then_download_round_trip() -> None:
    v = ScriptedVehicle()
    up = MissionUpload(plan(5), 1, 1)
    run(up, v)
    assert up.status is TransferStatus.DONE and up.total_retransmissions == 0
    assert [it.x for it in v.items] == [it.x for it in plan(5)]
    assert [it.seq for it in v.items] == list(range(5))
    down = MissionDownload(1, 1)
    run(down, v)
    assert down.status is TransferStatus.DONE
    assert [(it.x, it.y, it.z) for it in down.items] == [(it.x, it.y, it.z) for it in plan(5)]
    assert v.received[-1] == "MISSION_ACK"


def test_clear_and_empty_download() -> None:
    v = ScriptedVehicle(plan(3))
    c = MissionClear(1, 1)
    run(c, v)
    assert c.status is TransferStatus.DONE and v.items == []
    d = MissionDownload(1, 1)
    run(d, v)
    assert d.status is TransferStatus.DONE and d.items == []


def test_upload_nack_is_reported() -> None:
    up = MissionUpload(plan(2), 1, 1)
    run(up, ScriptedVehicle(nack=M.MAV_MISSION_INVALID_PARAM5_X))
    assert up.status is TransferStatus.FAILED
    assert (
        "MAV_MISSION_INVALID_PARAM5_X" in up.error and up.result == M.MAV_MISSION_INVALID_PARAM5_X
    )


def test_silent_vehicle_fails_after_five_retries_of_1500_ms() -> None:
    class Silent(ScriptedVehicle):
        def handle(self, m: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
            self.received.append(m.get_type())
            return []

    v = Silent()
    up = MissionUpload(plan(2), 1, 1)
    t = run(up, v)
    assert up.status is TransferStatus.FAILED and "after 5 retries" in up.error
    assert v.received == ["MISSION_COUNT"] * 6
    assert t == pytest.approx(6 * 1.5, abs=0.05)


def test_item_retransmission_uses_the_item_timeout() -> None:
    """An item lost on the way: resent after 250 ms, not 1500 ms."""
    dropped = {"done": False}

    class DropFirstItem(ScriptedVehicle):
        def handle(self, m: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
            if m.get_type() == "MISSION_ITEM_INT" and m.seq == 1 and not dropped["done"]:
                dropped["done"] = True
                return []
            return super().handle(m)

    v = DropFirstItem()
    up = MissionUpload(plan(3), 1, 1)
    t = run(up, v)
    assert up.status is TransferStatus.DONE and up.total_retransmissions == 1
    assert 0.25 <= t < 0.4


@pytest.mark.parametrize("loss", [0.1, 0.3])
def test_lossy_link_still_uploads(loss: float) -> None:
    v = ScriptedVehicle()
    up = MissionUpload(plan(8), 1, 1, timeouts=MissionTimeouts(retries=20))
    run(up, v, loss=loss, seed=3)
    assert up.status is TransferStatus.DONE
    assert [it.x for it in v.items] == [it.x for it in plan(8)]


@pytest.mark.property
@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 12), loss=st.floats(0.0, 0.6), seed=st.integers(0, 10_000))
def test_property_upload_terminates_and_never_lies(n: int, loss: float, seed: int) -> None:
    v = ScriptedVehicle()
    up = MissionUpload(plan(n), 1, 1)
    run(up, v, loss=loss, seed=seed)
    assert up.done
    if up.status is TransferStatus.DONE:
        # DONE only when the vehicle really accepted every item
        assert [it.x for it in v.items] == [it.x for it in plan(n)]
