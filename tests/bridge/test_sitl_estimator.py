"""Telemetry and the Kalman filter against the SITL's ground truth (noisy GPS, real sockets)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot_bridge.estimator import PositionVelocityFilter
from autopilot_bridge.telemetry import TelemetryTracker
from tests.harness.bridge import LockstepSim

pytestmark = pytest.mark.timeout(60)
GPS_SIGMA_M = 2.0  # the SITL's SIM_GPS_NOISE for this test (vertical noise is 1.5x)
LEGS = [
    ((5.0, 0.0, 0.0), 6.0),
    ((0.0, 5.0, 0.0), 6.0),
    ((-4.0, -3.0, 0.0), 6.0),
    ((0.0, 0.0, -1.0), 3.0),
    ((0.0, 0.0, 0.0), 4.0),
    ((3.0, 3.0, 0.5), 5.0),
]


def rms(errors: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(errors))))


def test_vehicle_state_from_telemetry(sim: LockstepSim) -> None:
    v = sim.connect()
    sim.fly(v, 10.0)
    v.conn.spin_for(1.1)
    s = v.state
    assert s.armed and s.mode is not None and s.mode.name == "AUTO_LOITER" and s.in_air
    assert s.local_position is not None and math.dist(s.local_position, sim.truth_local()) < 0.05
    assert s.home is not None and abs(s.home.alt_amsl_m - sim.ap.home_alt_amsl_m) < 0.01
    assert s.relative_alt_m == pytest.approx(10.0, abs=0.3)
    assert s.gps is not None and s.gps.fix_type >= 3 and s.gps.local is not None
    assert s.battery_remaining_pct is not None and 0 < s.battery_remaining_pct <= 100
    assert s.battery_voltage_v is not None and 14.0 < s.battery_voltage_v < 16.9
    # with LOCAL_POSITION_NED fused (the default) the estimate follows the vehicle closely
    assert s.estimated_position is not None
    assert math.dist(s.estimated_position, sim.truth_local()) < 0.5


def fly_and_measure(sim: LockstepSim, gps_velocity: bool) -> dict[str, float]:
    """Fly LEGS in offboard; at every GPS fix compare raw GPS and the estimate with the truth."""
    v = sim.connect()
    gps_only = TelemetryTracker(
        estimator=PositionVelocityFilter(accel_sigma=2.0),
        fuse_local_position=False,
        fuse_gps_velocity=gps_velocity,
    )
    v.conn.add_listener(gps_only)
    raw: list[float] = []
    est: list[float] = []
    raw_h: list[float] = []
    est_h: list[float] = []
    vel: list[float] = []
    recording = {"on": False}

    def record(msg, now):
        g = gps_only.state.gps
        if msg.get_type() != "GPS_RAW_INT" or not recording["on"] or g is None:
            return
        assert g.local is not None and gps_only.state.estimated_position is not None
        truth = np.array(sim.truth_local())
        r = np.array(g.local) - truth
        e = np.array(gps_only.state.estimated_position) - truth
        raw.append(float(np.linalg.norm(r)))
        est.append(float(np.linalg.norm(e)))
        raw_h.append(float(np.hypot(r[0], r[1])))
        est_h.append(float(np.hypot(e[0], e[1])))
        vel.append(
            float(
                np.linalg.norm(
                    np.array(gps_only.state.estimated_velocity) - np.array(sim.ap.velocity_ned_m_s)
                )
            )
        )

    v.conn.add_listener(record)
    sim.fly(v, 15.0)
    session = v.offboard()
    session.set_velocity(0.0, 0.0, 0.0)
    session.start()
    v.conn.spin_for(3.0)  # let the filter settle on the hover
    recording["on"] = True
    for velocity, seconds in LEGS:
        session.set_velocity(*velocity)
        v.conn.spin_for(seconds)
    session.hold()
    assert len(raw) > 130  # 5 Hz GPS over 30 s
    out = {
        "raw": rms(raw),
        "est": rms(est),
        "raw_h": rms(raw_h),
        "est_h": rms(est_h),
        "vel": rms(vel),
    }
    print(
        f"\nKF vs truth over {len(raw)} GPS fixes (GPS velocity {gps_velocity}): raw RMS "
        f"{out['raw']:.2f} m, filtered {out['est']:.2f} m (ratio {out['est'] / out['raw']:.2f}); "
        f"horizontal {out['raw_h']:.2f} -> {out['est_h']:.2f} m; velocity {out['vel']:.2f} m/s"
    )
    return out


def test_kalman_filter_beats_raw_gps_position(make_sim) -> None:
    """GPS_RAW_INT positions only (sigma 2 m horizontal, 3 m vertical, 5 Hz) -> filter.

    Measured on this flight (lockstep, deterministic): raw GPS RMS 4.17 m (3D),
    filtered 2.10 m (ratio 0.50); horizontal 2.92 -> 1.65 m; velocity RMS 2.36 m/s
    (the legs change velocity by up to 9 m/s in a few tenths of a second).
    """
    r = fly_and_measure(make_sim(gps_noise_m=GPS_SIGMA_M), gps_velocity=False)
    assert r["est"] < 0.6 * r["raw"]
    assert r["est_h"] < 0.6 * r["raw_h"]
    assert r["vel"] < 3.0


def test_kalman_filter_with_gps_velocity(make_sim) -> None:
    """GPS positions plus ground speed and course (noisy in the SITL, SIM_GPS_VNOISE = 2/3 m/s
    per axis here; fused with sigma 0.5 m/s).

    Measured: raw 4.17 m -> filtered 1.43 m 3D (ratio 0.34); horizontal 2.92 -> 0.60 m
    (ratio 0.21); velocity RMS 1.29 m/s (mostly the unobserved vertical).
    """
    r = fly_and_measure(make_sim(gps_noise_m=GPS_SIGMA_M), gps_velocity=True)
    assert r["est"] < 0.6 * r["raw"]
    assert r["est_h"] < 0.4 * r["raw_h"]
