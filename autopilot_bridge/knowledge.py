"""What one UAV knows of the field, built from its radio's reports into the world's Observation.

Sensor state comes only from that sensor's last data packet to this UAV (battery,
queue, visit records in the control segment: thesis ch. 3), exactly as the world
model's `observe()` keeps it; the channel, path gains and the swarm's shared state
come from this frame's scan. Own position and velocity (telemetry) and the waypoint
being flown come from the caller.
"""

from __future__ import annotations

import numpy as np

from autopilot_bridge.radio import ScanReport, SensorData, Survey
from sitl.model.arrays import FloatArray
from sitl.model.interface import Observation


class Knowledge:
    """Per-sensor memory of one UAV: the last report of each sensor."""

    def __init__(self, survey: Survey) -> None:
        self.survey = survey
        self.n_sensor, self.n_uav = len(survey.sensor_ne_m), survey.n_uav
        self.reset()

    def reset(self) -> None:
        """Start of an episode: forget every report."""
        J, I = self.n_sensor, self.n_uav
        self.report_time_s = np.full(J, -np.inf)
        self.report_queue = np.zeros(J)
        self.report_battery = np.zeros(J)
        self.report_tvr_s = np.full((J, I), -np.inf)

    def on_data(self, data: SensorData, frame_time_s: float | None = None) -> None:
        """A delivery: remember its control segment (the time is the frame's)."""
        j = data.sensor
        if not 0 <= j < self.n_sensor:
            return
        dt = self.survey.dt_frame_s
        self.report_time_s[j] = data.frame * dt if frame_time_s is None else frame_time_s
        self.report_queue[j] = float(data.queue)
        self.report_battery[j] = float(data.battery)
        visits = np.full(self.n_uav, -np.inf)
        v = np.asarray(data.visit_frame[: self.n_uav], dtype=np.int64)
        visits[: len(v)] = np.where(v >= 0, v * dt, -np.inf)
        self.report_tvr_s[j] = visits

    def observation(
        self,
        scan: ScanReport,
        position_ned_m: FloatArray,
        velocity_ned_m_s: FloatArray,
        waypoint_index: int = -1,
        waypoint_ne_m: FloatArray | None = None,
    ) -> Observation:
        """The Observation of this frame (leading shape ()), the type the world builds."""
        t = scan.time_s
        with np.errstate(invalid="ignore"):
            age = t - self.report_time_s
            delta = t - self.report_tvr_s
        return Observation(
            time_s=np.asarray(t, dtype=np.float64),
            uav_index=np.asarray(self.survey.uav_index, dtype=np.int64),
            position_ned_m=np.array(position_ned_m, dtype=np.float64).reshape(3),
            velocity_ned_m_s=np.array(velocity_ned_m_s, dtype=np.float64).reshape(3),
            channel_gain_db=scan.channel_gain_db.copy(),
            mean_gain_db=scan.mean_gain_db.copy(),
            in_range=scan.in_range.copy(),
            sensor_ne_m=self.survey.sensor_ne_m.copy(),
            report_age_s=age,
            report_queue=self.report_queue.copy(),
            report_battery=self.report_battery.copy(),
            report_visit_delta_s=delta,
            aoi_s=scan.aoi_s.copy(),
            mean_field_velocity_ne_m_s=scan.mean_field_velocity_ne_m_s.copy(),
            mean_field_sensor_share=scan.mean_field_sensor_share.copy(),
            waypoint_index=np.asarray(waypoint_index, dtype=np.int64),
            waypoint_ne_m=(
                np.full(2, np.nan)
                if waypoint_ne_m is None
                else np.array(waypoint_ne_m, dtype=np.float64).reshape(2)
            ),
        )
