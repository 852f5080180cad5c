"""Speed-up: the same mission flown at 10x gives the same track as at 1x (simulated time).

The fleet ticks in real time, so the machine decides when each command arrives, but not what
happens after: once the mission has started the vehicle flies on its own, at whole physics
steps of simulated time. So the tracks are compared as the fleet's ground truth, sampled in the
fleet's thread after every physics step and aligned at lift-off: they may differ by at most one
physics step of alignment, i.e. one step of travel at the fastest speed flown, and the flight
times by one step. The telemetry a client sees (LOCAL_POSITION_NED) is that ground truth at the
simulated time it is stamped with, at either speed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil

from sitl.fleet import Fleet
from sitl.model.geodesy import ned_to_geodetic
from tests.harness.sitl import M, make_scenario

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(120)]
LIFTOFF_M = 0.5


Track = tuple[np.ndarray, np.ndarray]
"""(ground truth (n, 5): t, x, y, z, mission state at every physics step; telemetry (m, 4):
time_boot_ms / 1000, x, y, z of every LOCAL_POSITION_NED the client received)."""


def fly_mission(realtime, speedup: float) -> Track:
    sc = make_scenario()
    truth: list[tuple[float, float, float, float, int]] = []

    def sample(fleet: Fleet) -> None:  # the fleet's thread, after every physics step
        ap = fleet.autopilots[0]
        truth.append((fleet.time_s, *ap.local(ap.position_ned_m), ap.mission.state))

    rt = realtime(sc, speedup, on_tick=sample)
    ap = rt.fleet.autopilots[0]
    c = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{rt.api_port}", source_system=255, dialect="common"
    )
    try:
        assert c.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        o = ap.origin_ned_m
        pts = [(o[0] + 8, o[1]), (o[0] + 8, o[1] + 5)]
        c.mav.mission_count_send(1, 1, len(pts), 0)
        for _ in pts:
            req = c.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=5)
            n, e = pts[req.seq]
            lat, lon, _ = ned_to_geodetic(n, e, 0, sc.area.home)
            c.mav.mission_item_int_send(
                1,
                1,
                req.seq,
                M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                16,
                0,
                1,
                0,
                0.5,
                0,
                math.nan,
                round(lat * 1e7),
                round(lon * 1e7),
                5.0,
                0,
            )
        assert c.recv_match(type="MISSION_ACK", blocking=True, timeout=5).type == 0
        c.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        c.mav.command_long_send(1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
        telemetry = []
        # bounded in simulated seconds, so a loaded machine only slows it down (pytest's
        # timeout bounds a stalled fleet)
        end_s = rt.fleet.time_s + 40.0
        while rt.fleet.time_s < end_s:
            m = c.recv_match(
                type=["LOCAL_POSITION_NED", "MISSION_CURRENT"], blocking=True, timeout=1
            )
            if m is None:
                continue
            if m.get_type() == "MISSION_CURRENT":
                if m.mission_state == M.MISSION_STATE_COMPLETE:
                    break
                continue
            telemetry.append((m.time_boot_ms / 1000.0, m.x, m.y, m.z))
        assert ap.mission.state == M.MISSION_STATE_COMPLETE, "mission did not finish"
        # the fleet's thread samples a step after sending its messages: wait for the samples
        # of the completion and of the step the last message came from
        last_message_s = telemetry[-1][0] if telemetry else 0.0
        while truth[-1][4] != M.MISSION_STATE_COMPLETE or truth[-1][0] < last_message_s:
            c.recv_match(blocking=True, timeout=0.05)
        return np.array(list(truth)), np.array(telemetry)
    finally:
        c.close()


def flight(truth: np.ndarray) -> np.ndarray:
    """The ground truth from lift-off to the step the mission completed, time from lift-off."""
    up = int(np.argmax(truth[:, 3] < -LIFTOFF_M))
    done = int(np.argmax(truth[:, 4] == M.MISSION_STATE_COMPLETE))
    assert 0 < up < done, "no lift-off before the mission completed"
    out = truth[up : done + 1, :4].copy()
    out[:, 0] -= out[0, 0]
    return out


def test_track_at_10x_matches_1x(realtime) -> None:
    (slow, slow_tm), (fast, fast_tm) = fly_mission(realtime, 1.0), fly_mission(realtime, 10.0)
    dt = 1.0 / make_scenario().time.physics_hz

    # what the client saw is the ground truth at the simulated time it is stamped with
    for truth, tm in ((slow, slow_tm), (fast, fast_tm)):
        assert len(tm) > 50
        k = np.clip(np.searchsorted(truth[:, 0], tm[:, 0] - 0.5 * dt), 0, len(truth) - 1)
        assert np.all(np.abs(truth[k, 0] - tm[:, 0]) < 1.5e-3)  # time_boot_ms: whole ms
        np.testing.assert_allclose(tm[:, 1:], truth[k, 1:4], rtol=0, atol=1e-4)  # float32

    a, b = flight(slow), flight(fast)
    # the same flight time, in simulated seconds: whole physics steps, at most one apart
    assert abs(a[-1, 0] - b[-1, 0]) <= dt + 1e-9, (a[-1, 0], b[-1, 0])
    # the same track: at most one physics step of travel at the fastest speed flown apart
    n = min(len(a), len(b))
    step = np.concatenate([np.diff(a[:, 1:], axis=0), np.diff(b[:, 1:], axis=0)])
    tol_h = float(np.max(np.hypot(step[:, 0], step[:, 1]))) + 1e-9
    tol_v = float(np.max(np.abs(step[:, 2]))) + 1e-9
    err_h = float(np.max(np.hypot(*(a[:n, i] - b[:n, i] for i in (1, 2)))))
    err_v = float(np.max(np.abs(a[:n, 3] - b[:n, 3])))
    assert err_h <= tol_h and err_v <= tol_v, f"error {err_h, err_v} m, one step {tol_h, tol_v} m"
    # both really flew the square's corner
    assert np.max(a[:, 1]) > 7.0 and np.max(b[:, 2]) > 4.0
