"""The SITL's link faults (Fleet.set_link_fault, `serve --link-loss`) against the bridge's
protocol clients, in lockstep over loopback UDP (deterministic: the loss draws are seeded
and the bridge runs on the fleet's time)."""

from __future__ import annotations

import pytest

from autopilot_bridge.connection import LinkState
from autopilot_bridge.missions import MissionItem
from sitl.fleet import FleetError
from tests.harness.bridge import LockstepSim

pytestmark = pytest.mark.timeout(60)


def test_commands_and_missions_get_through_a_lossy_link(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fleet.set_link_fault(0, loss=0.25, seed=11)
    assert v.arm().accepted  # retransmitted until an ACK gets through
    assert v.takeoff(6.0).accepted
    home = v.state.home
    assert home is not None
    items = [MissionItem.waypoint(home.lat_deg + 1e-4 * k, home.lon_deg, 8.0) for k in range(6)]
    v.missions.upload(items)  # MISSION_REQUEST_INT / ITEM_INT, retried on timeouts
    assert [(it.x, it.y) for it in v.missions.download()] == [(it.x, it.y) for it in items]
    stats = sim.api_link.stats
    assert stats.dropped_in > 0 and stats.dropped_out > 0


def test_a_blackout_is_seen_as_link_loss_and_recovered(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fly(v, 8.0)
    assert v.conn.link_state() is LinkState.CONNECTED
    sim.fleet.set_link_fault(0, blackout_s=5.0)
    lost_at = None
    t0 = sim.fleet.time_s
    while sim.fleet.time_s - t0 < 10.0:
        v.conn.spin_for(0.1)
        state = v.conn.link_state()
        if state is LinkState.LOST and lost_at is None:
            lost_at = sim.fleet.time_s - t0
        if lost_at is not None and state is LinkState.CONNECTED:
            back_at = sim.fleet.time_s - t0
            break
    else:
        raise AssertionError(f"link lost at {lost_at}, never back")
    # MAVSDK's rule: gone 3 s after the last heartbeat (1 Hz, so 2-3 s into the blackout);
    # back with the first one after it
    assert lost_at is not None and 2.0 <= lost_at <= 3.1
    assert 5.0 <= back_at <= 6.2
    assert sim.ap.mode.name == "AUTO_LOITER" and sim.ap.in_air  # it was holding; no failsafe


def test_bad_fault_arguments_are_refused(sim: LockstepSim) -> None:
    with pytest.raises(ValueError, match=r"probability in \[0, 1\]"):
        sim.fleet.set_link_fault(0, loss=1.5)
    with pytest.raises(FleetError, match="vehicle index 3"):
        sim.fleet.set_link_fault(3, loss=0.1)
