"""Building the radio's messages from the world's state (chunked per-sensor arrays)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from types import ModuleType
from typing import Any

import numpy as np

from mavproto.radio_dialect import MAX_TVR_UAVS, SENSOR_NONE, array_length
from sitl.model.arrays import FloatArray
from sitl.model.interface import Observation

Message = Any


def chunks(n: int, size: int) -> Iterator[tuple[int, int, int, int]]:
    """(chunk_index, chunk_count, first, count) covering range(n); one empty chunk if n == 0."""
    count = max(1, math.ceil(n / size))
    for c in range(count):
        first = c * size
        yield c, count, first, max(0, min(size, n - first))


def _padded(values: Any, size: int, fill: float | int = 0) -> list:
    out = list(values)
    return out + [fill] * (size - len(out))


class MessageBuilder:
    """The radio's outgoing messages, for one dialect module."""

    def __init__(self, dialect: ModuleType) -> None:
        self.d = dialect
        self.report_size = array_length(dialect, "UASNET_CHANNEL_REPORT", "gain_db")
        self.path_size = array_length(dialect, "UASNET_PATH_GAIN", "mean_gain_db")
        self.swarm_size = array_length(dialect, "UASNET_SWARM_STATE", "aoi_s")
        self.survey_size = array_length(dialect, "UASNET_SENSOR_SURVEY", "north_m")
        self.max_chunks = 255

    def max_sensors(self) -> int:
        return min(self.report_size, self.path_size, self.swarm_size, self.survey_size) * 255

    def scan_reply(self, frame: int, obs: Observation) -> list[Message]:
        """CHANNEL_REPORT, PATH_GAIN and SWARM_STATE chunks of one UAV (obs of shape ())."""
        d = self.d
        out: list[Message] = []
        answered = np.flatnonzero(obs.in_range)
        gains = obs.channel_gain_db[answered]
        t = float(obs.time_s)
        J = obs.n_sensors
        for c, n, first, k in chunks(len(answered), self.report_size):
            out.append(
                d.MAVLink_uasnet_channel_report_message(
                    frame,
                    t,
                    J,
                    len(answered),
                    c,
                    n,
                    k,
                    _padded(answered[first : first + k].tolist(), self.report_size),
                    _padded(gains[first : first + k].tolist(), self.report_size, 0.0),
                )
            )
        mean = obs.mean_gain_db
        for c, n, first, k in chunks(J, self.path_size):
            out.append(
                d.MAVLink_uasnet_path_gain_message(
                    frame, first, k, c, n, _padded(mean[first : first + k].tolist(), self.path_size)
                )
            )
        aoi, share = obs.aoi_s, obs.mean_field_sensor_share
        vn, ve = (float(v) for v in obs.mean_field_velocity_ne_m_s)
        for c, n, first, k in chunks(J, self.swarm_size):
            out.append(
                d.MAVLink_uasnet_swarm_state_message(
                    frame,
                    first,
                    k,
                    c,
                    n,
                    vn,
                    ve,
                    _padded(aoi[first : first + k].tolist(), self.swarm_size),
                    _padded(share[first : first + k].tolist(), self.swarm_size),
                )
            )
        return out

    def survey(
        self, sensors_ne: FloatArray, n_uav: int, uav_index: int, problem: int, dt_frame_s: float
    ) -> list[Message]:
        d = self.d
        J = len(sensors_ne)
        out = []
        for c, n, first, k in chunks(J, self.survey_size):
            block = sensors_ne[first : first + k]
            out.append(
                d.MAVLink_uasnet_sensor_survey_message(
                    J,
                    n_uav,
                    uav_index,
                    problem,
                    dt_frame_s,
                    first,
                    k,
                    c,
                    n,
                    _padded(block[:, 0].tolist(), self.survey_size),
                    _padded(block[:, 1].tolist(), self.survey_size),
                )
            )
        return out

    def sensor_data(
        self,
        frame: int,
        sensor: int,
        packets: int,
        battery: float,
        queue: float,
        sample_time_s: float,
        tvr_s: FloatArray,
        dt_frame_s: float,
    ) -> Message:
        """SENSOR_DATA with the visit records as frame indices (-1: never)."""
        visits = [round(t / dt_frame_s) if math.isfinite(t) else -1 for t in tvr_s.tolist()]
        return self.d.MAVLink_uasnet_sensor_data_message(
            frame,
            sensor,
            packets,
            int(battery),
            int(queue),
            sample_time_s,
            len(visits),
            _padded(visits, MAX_TVR_UAVS, -1),
        )

    def tx_status(
        self, frame: int, sensor: int, outcome: int, packets: int, beaconed: bool
    ) -> Message:
        return self.d.MAVLink_uasnet_tx_status_message(
            frame, SENSOR_NONE if sensor < 0 else sensor, outcome, packets, int(beaconed)
        )
