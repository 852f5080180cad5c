"""The agent interface: what one UAV knows (Observation) and what it decides (Action).

Written once and shared by the in-process envs, the heuristics, the learners and
the companion runner (re-exported by `policies.runtime`). Every array carries
arbitrary leading batch dimensions: the world hands out observations shaped
(B, I, ...), the companion runner builds one shaped (...,) for its own UAV.
Policies must broadcast over the leading dimensions.

Units are in the field names; NED frame; times in seconds of mission time.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from sitl.model.arrays import BoolArray, FloatArray, IntArray

NO_SENSOR = -1
"""Action.sensor value meaning: schedule nobody this frame."""


@dataclass(frozen=True)
class Observation:
    """What UAV i knows at the start of a frame (leading dims `...`, J sensors, I UAVs).

    Sensor state comes only from that sensor's last report to this UAV (the
    control segment of its last data packet, thesis ch. 3), so it is outdated by
    construction; `report_age_s` says by how much (+inf: never reported).
    """

    time_s: FloatArray
    """(...) mission time at the start of this frame."""
    uav_index: IntArray
    """(...) which UAV this is (0-based)."""
    position_ned_m: FloatArray
    """(..., 3) own position in the area's NED frame."""
    velocity_ned_m_s: FloatArray
    """(..., 3) own velocity."""
    channel_gain_db: FloatArray
    """(..., J) channel power gain |h_est|^2 measured this frame from the beacon replies (dB);
    -inf where the sensor is out of range."""
    mean_gain_db: FloatArray
    """(..., J) large-scale gain (path loss only) to each sensor at the current position (dB)."""
    in_range: BoolArray
    """(..., J) sensor within the radio's coverage radius."""
    sensor_ne_m: FloatArray
    """(..., J, 2) sensor positions (north_m, east_m): surveyed, known to every UAV."""
    report_age_s: FloatArray
    """(..., J) time since the sensor last reported to this UAV; +inf if never."""
    report_queue: FloatArray
    """(..., J) queue length (packets) in that report; 0 if never."""
    report_battery: FloatArray
    """(..., J) battery level (units) in that report; 0 if never."""
    report_visit_delta_s: FloatArray
    """(..., J, I) delta[p] = t - TVR_p from that report (Algorithm 1); +inf if p never visited."""
    aoi_s: FloatArray
    """(..., J) age of information of each sensor as the swarm knows it."""
    mean_field_velocity_ne_m_s: FloatArray
    """(..., 2) mean of the other UAVs' last horizontal velocity commands."""
    mean_field_sensor_share: FloatArray
    """(..., J) share of the other UAVs that scheduled each sensor last frame."""
    waypoint_index: IntArray
    """(...) index of the waypoint being flown to (-1: no preconfigured trajectory)."""
    waypoint_ne_m: FloatArray
    """(..., 2) that waypoint (NaN without trajectory)."""

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.time_s.shape

    @property
    def n_sensors(self) -> int:
        return self.in_range.shape[-1]

    def select(self, index: tuple[int, ...] | int) -> Observation:
        """The observation of one element of the leading batch dimensions."""
        return Observation(
            **{f.name: np.asarray(getattr(self, f.name)[index]) for f in fields(self)}
        )


@dataclass(frozen=True)
class Action:
    """What a UAV decides for one frame (leading dims `...`).

    Packet-loss problem (ch. 3): `sensor`, `modulation` and `speed_m_s` (cruise
    speed along the preconfigured trajectory); `velocity_ne_m_s` is not read.
    AoI problem (ch. 4): `sensor` and `velocity_ne_m_s` (horizontal velocity
    command; its norm is the speed); the modulation is the scenario's fixed
    aoi_modulation and `speed_m_s` is not read.
    """

    sensor: IntArray
    """(...) scheduled sensor index, or NO_SENSOR."""
    modulation: IntArray
    """(...) phi in 1..max_modulation (1 BPSK, 2 QPSK, 3 8PSK, >=4 2^phi-QAM)."""
    speed_m_s: FloatArray
    """(...) cruise speed along the trajectory."""
    velocity_ne_m_s: FloatArray
    """(..., 2) horizontal velocity command (north, east)."""

    @staticmethod
    def packet_loss(sensor: object, modulation: object, speed_m_s: object) -> Action:
        s = np.asarray(sensor, dtype=np.int64)
        return Action(
            sensor=s,
            modulation=np.broadcast_to(np.asarray(modulation, dtype=np.int64), s.shape).copy(),
            speed_m_s=np.broadcast_to(np.asarray(speed_m_s, dtype=np.float64), s.shape).copy(),
            velocity_ne_m_s=np.zeros((*s.shape, 2)),
        )

    @staticmethod
    def aoi(sensor: object, velocity_ne_m_s: object, modulation: int) -> Action:
        s = np.asarray(sensor, dtype=np.int64)
        v = np.broadcast_to(np.asarray(velocity_ne_m_s, dtype=np.float64), (*s.shape, 2)).copy()
        return Action(
            sensor=s,
            modulation=np.full(s.shape, modulation, dtype=np.int64),
            speed_m_s=np.hypot(v[..., 0], v[..., 1]),
            velocity_ne_m_s=v,
        )

    def select(self, index: tuple[int, ...] | int) -> Action:
        return Action(**{f.name: np.asarray(getattr(self, f.name)[index]) for f in fields(self)})

    @staticmethod
    def stack(actions: list[Action]) -> Action:
        """Actions of equal shape stacked along a new first batch dimension (e.g. one per UAV
        -> the (I,) action of a fleet)."""
        return Action(
            **{
                f.name: np.stack([np.asarray(getattr(a, f.name)) for a in actions])
                for f in fields(Action)
            }
        )
