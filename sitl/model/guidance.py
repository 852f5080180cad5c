"""Guidance laws shared by the world model and the companion runner: waypoint-loop
following and the area geofence. Pure functions over arrays with any leading shape, so the
World applies them to (B, I) fleets at every sub-step and a companion computer to its one
vehicle at its control rate: the same law on both sides."""

from __future__ import annotations

import numpy as np

from sitl.model.arrays import FloatArray, IntArray
from sitl.model.vehicle import VehicleLimits


def follow_waypoints(
    loop_ne_m: FloatArray,
    wp_index: IntArray,
    pos_ne_m: FloatArray,
    speed_m_s: FloatArray,
    accept_m: FloatArray,
) -> tuple[IntArray, FloatArray]:
    """One step of waypoint-loop following: (new waypoint index, horizontal command).

    loop_ne_m: (..., N, 2) the closed loop of each vehicle; wp_index (...), pos_ne_m
    (..., 2), speed_m_s (...), accept_m (...) the acceptance distance. A waypoint counts as
    reached within accept_m or once the vehicle has passed it along the leg from the
    previous waypoint (a turn wider than the loop would otherwise make it orbit); the
    command points at the (new) current waypoint at the cruise speed.
    """
    n_wp = loop_ne_m.shape[-2]
    idx = np.asarray(wp_index, dtype=np.int64)
    pos = np.asarray(pos_ne_m, dtype=np.float64)
    speed = np.asarray(speed_m_s, dtype=np.float64)

    def at(k: IntArray) -> FloatArray:
        return np.take_along_axis(loop_ne_m, k[..., None, None], axis=-2)[..., 0, :]

    target, prev = at(idx), at((idx - 1) % n_wp)
    d = target - pos
    dist = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    leg = target - prev
    along = np.sum((pos - prev) * leg, axis=-1)
    passed = along >= np.sum(leg * leg, axis=-1)
    reached = (dist < accept_m) | passed
    idx = np.where(reached, (idx + 1) % n_wp, idx)
    d = at(idx) - pos
    dist = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    return idx, d * (speed / np.maximum(dist, 1e-9))[..., None]


def geofence(
    cmd_ne_m_s: FloatArray, pos_ne_m: FloatArray, size_m: FloatArray, lim: VehicleLimits
) -> FloatArray:
    """Limit the horizontal command toward each edge of the area [0, size] so the vehicle
    stops before it: at distance d the outward speed is at most min(sqrt(a_max d), Kp d)
    (braking at half the acceleration limit, which leaves room for the velocity lag;
    Kp d < 0 outside brings it back)."""
    pos = np.asarray(pos_ne_m, dtype=np.float64)
    caps = []
    for d in (pos, np.asarray(size_m, dtype=np.float64) - pos):
        brake = np.sqrt(lim.a_max_m_s2 * np.maximum(d, 0.0))
        caps.append(np.minimum(brake, lim.kp_pos_per_s * d))
    return np.minimum(np.maximum(cmd_ne_m_s, -caps[0]), caps[1])
