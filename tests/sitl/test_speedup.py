"""Speed-up: the same mission flown at 10x gives the same track as at 1x (simulated time)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink import mavutil

from sitl.model.geodesy import ned_to_geodetic
from tests.harness.sitl import M, make_scenario

pytestmark = pytest.mark.timeout(120)


def fly_mission(realtime, speedup: float) -> np.ndarray:
    sc = make_scenario()
    rt = realtime(sc, speedup)
    ap = rt.fleet.autopilots[0]
    c = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{rt.api_port}", source_system=255, dialect="common"
    )
    try:
        assert c.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        o = ap.origin
        pts = [(o[0] + 15, o[1]), (o[0] + 15, o[1] + 10)]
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
        track = []
        t_end = time.monotonic() + 40.0 / speedup + 10
        while time.monotonic() < t_end:
            m = c.recv_match(
                type=["LOCAL_POSITION_NED", "MISSION_CURRENT"], blocking=True, timeout=1
            )
            if m is None:
                continue
            if m.get_type() == "MISSION_CURRENT":
                if m.mission_state == M.MISSION_STATE_COMPLETE:
                    break
                continue
            track.append((m.time_boot_ms / 1000.0, m.x, m.y, m.z))
        assert ap.mission.state == M.MISSION_STATE_COMPLETE, "mission did not finish"
        return np.array(track)
    finally:
        c.close()


def test_track_at_10x_matches_1x(realtime) -> None:
    slow = fly_mission(realtime, 1.0)
    fast = fly_mission(realtime, 10.0)

    def from_liftoff(tr: np.ndarray) -> np.ndarray:
        k = int(np.argmax(tr[:, 3] < -0.5))
        out = tr[k:].copy()
        out[:, 0] -= out[0, 0]
        return out

    a, b = from_liftoff(slow), from_liftoff(fast)
    t = np.arange(0.0, min(a[-1, 0], b[-1, 0]), 0.1)
    err = [
        np.hypot(
            *(np.interp(t, a[:, 0], a[:, i]) - np.interp(t, b[:, 0], b[:, i]) for i in (1, 2))
        ),
        np.abs(np.interp(t, a[:, 0], a[:, 3]) - np.interp(t, b[:, 0], b[:, 3])),
    ]
    worst = (float(np.max(err[0])), float(np.max(err[1])))
    assert worst[0] < 0.5 and worst[1] < 0.5, f"horizontal, vertical error {worst} m"
    assert abs(a[-1, 0] - b[-1, 0]) < 1.0  # the same flight time, in simulated seconds
    # both really flew the square's corner
    assert np.max(a[:, 1]) > 14.0 and np.max(b[:, 2]) > 9.0
