"""The observation encoding of exported policies: an Observation as one float32 vector per UAV.

Version "uasnet-obs/1", F = 10 + 11 J features (J sensors), every one scaled to about
[-1, 1] with the scenario's own constants, so that one encoding serves every scenario:

own state (10)
    north_m / area north, east_m / area east, height / fleet.altitude_m,
    velocity north and east / v_max, time_s / duration_s,
    mean-field velocity north and east / v_max (zero in the packet-loss problem),
    (waypoint - position) north and east / area size (zero without a trajectory)
per sensor j, as J-long blocks in this order (11 J)
    in_range (0/1); channel_gain_db and mean_gain_db as (dB + 100) / 20, clipped to
    [-5, 5] (0 where out of range); sensor - own position, north and east / area size;
    report_queue / queue_len; report_battery / battery_levels; report_age_s / duration_s
    clipped to [0, 1] (1: never reported); aoi_s / duration_s clipped to [0, 2];
    mean_field_sensor_share; time since any UAV's last visit in the last report
    (min over p of report_visit_delta_s) / duration_s, clipped to [0, 1] (1: never)

A learner encodes training observations with `encode` and records FEATURES_VERSION and
`feature_size` in the exported file; `OnnxPolicy` refuses a file whose encoding differs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from scenarios.schema import Scenario
from sitl.model.interface import Observation

FEATURES_VERSION = "uasnet-obs/1"
OWN_FEATURES = 10
PER_SENSOR_FEATURES = 11
GAIN_OFFSET_DB = 100.0
GAIN_SCALE_DB = 20.0


def feature_size(n_sensors: int) -> int:
    return OWN_FEATURES + PER_SENSOR_FEATURES * n_sensors


def _unit(x: NDArray[np.float64], hi: float = 1.0) -> NDArray[np.float64]:
    """Clip to [0, hi]; non-finite (never) -> hi."""
    return np.where(np.isfinite(x), np.clip(x, 0.0, hi), hi)


def encode(obs: Observation, scenario: Scenario) -> NDArray[np.float32]:
    """(..., F) float32 features of `obs` (any leading batch shape)."""
    size_n, size_e = (float(v) for v in scenario.area.size_m)
    size = np.array([size_n, size_e])
    v_max = float(scenario.fleet.limits.v_max_m_s)
    duration = float(scenario.time.duration_s)
    s = scenario.sensors
    pos = np.asarray(obs.position_ned_m, dtype=np.float64)
    ne = pos[..., :2]
    wp = np.asarray(obs.waypoint_ne_m, dtype=np.float64)
    to_wp = np.where(np.isfinite(wp), (wp - ne) / size, 0.0)
    own = [
        ne / size,
        (-pos[..., 2] / max(scenario.fleet.altitude_m, 1e-9))[..., None],
        np.asarray(obs.velocity_ned_m_s, dtype=np.float64)[..., :2] / v_max,
        (np.asarray(obs.time_s, dtype=np.float64) / duration)[..., None],
        np.asarray(obs.mean_field_velocity_ne_m_s, dtype=np.float64) / v_max,
        to_wp,
    ]
    in_range = np.asarray(obs.in_range, dtype=bool)

    def gain(db: NDArray[np.float64]) -> NDArray[np.float64]:
        scaled = np.clip((np.asarray(db, dtype=np.float64) + GAIN_OFFSET_DB) / GAIN_SCALE_DB, -5, 5)
        return np.where(in_range & np.isfinite(db), scaled, 0.0)

    rel = (np.asarray(obs.sensor_ne_m, dtype=np.float64) - ne[..., None, :]) / size
    with np.errstate(invalid="ignore"):
        visit = np.min(np.asarray(obs.report_visit_delta_s, dtype=np.float64), axis=-1)
    per_sensor = [
        in_range.astype(np.float64),
        gain(obs.channel_gain_db),
        gain(obs.mean_gain_db),
        rel[..., 0],
        rel[..., 1],
        np.asarray(obs.report_queue, dtype=np.float64) / s.queue_len,
        np.asarray(obs.report_battery, dtype=np.float64) / s.battery_levels,
        _unit(np.asarray(obs.report_age_s, dtype=np.float64) / duration),
        _unit(np.asarray(obs.aoi_s, dtype=np.float64) / duration, 2.0),
        np.asarray(obs.mean_field_sensor_share, dtype=np.float64),
        _unit(visit / duration),
    ]
    return np.concatenate([*own, *per_sensor], axis=-1).astype(np.float32)
