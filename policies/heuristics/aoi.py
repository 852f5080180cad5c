"""Heuristics for the AoI problem (thesis ch. 4): RSTD and two strong greedy ones.

Each works from the Observation only and broadcasts over its leading batch dims.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from scenarios.schema import Problem, Scenario
from sitl.model.arrays import FloatArray
from sitl.model.channel import ChannelModel
from sitl.model.interface import Action, Observation
from sitl.model.seeds import PolicyRng


class RandomScheduleTrajectory:
    """RSTD (thesis ch. 4): random schedule and random trajectory.

    Every frame a uniformly random sensor of the field is scheduled; each UAV flies to a
    uniformly random point of the area at a uniformly random cruise speed in
    [v_min_cruise, v_max], and draws a new point and speed when it gets there.
    """

    name = "rstd"
    problem = Problem.AOI

    def __init__(self, scenario: Scenario) -> None:
        self.size = np.asarray(scenario.area.size_m, dtype=np.float64)
        lim = scenario.fleet.limits
        self.v_lo, self.v_hi = lim.v_min_cruise_m_s, lim.v_max_m_s
        self.modulation = scenario.aoi_modulation
        self.reset(0)

    def reset(self, seed: int | Sequence[int]) -> None:
        self.rng = PolicyRng(seed)
        self._goal: FloatArray | None = None
        self._speed: FloatArray | None = None

    def act(self, obs: Observation) -> Action:
        shape = obs.batch_shape
        pos = obs.position_ned_m[..., :2]
        new_goal = self.rng.random(obs.uav_index, (2,)) * self.size
        new_speed = self.rng.uniform(self.v_lo, self.v_hi, obs.uav_index)
        if self._goal is None or self._goal.shape[:-1] != shape or self._speed is None:
            goal, speed = new_goal, new_speed
        else:
            arrived = np.linalg.norm(self._goal - pos, axis=-1) < np.maximum(self._speed, 5.0)
            goal = np.where(arrived[..., None], new_goal, self._goal)
            speed = np.where(arrived, new_speed, self._speed)
        self._goal, self._speed = goal, speed
        d = goal - pos
        v = d * (speed / np.maximum(np.linalg.norm(d, axis=-1), 1e-9))[..., None]
        sensor = self.rng.integers(0, obs.n_sensors, obs.uav_index)
        return Action.aoi(sensor, v, self.modulation)


def scheduling_value(ch: ChannelModel, obs: Observation, modulation: int) -> FloatArray:
    """Expected AoI reduction of scheduling each sensor now: AoI_j x P(success_j)."""
    gain = np.where(obs.in_range, 10.0 ** (obs.channel_gain_db / 10.0), 1e-30)
    mean = 10.0 ** (obs.mean_gain_db / 10.0)
    speed = np.sqrt(np.sum(obs.velocity_ned_m_s**2, axis=-1))
    p = ch.success_probability(gain, mean, modulation, speed[..., None])
    return obs.aoi_s * np.where(obs.in_range, p, 0.0)


class MaxAoIHover:
    """Hover where the UAV starts and schedule the sensor with the largest AoI x P(success)."""

    name = "max_aoi_hover"
    problem = Problem.AOI

    def __init__(self, scenario: Scenario) -> None:
        self.channel = ChannelModel(scenario.channel)
        self.modulation = scenario.aoi_modulation

    def reset(self, seed: int | Sequence[int]) -> None:
        pass

    def act(self, obs: Observation) -> Action:
        sensor = np.argmax(scheduling_value(self.channel, obs, self.modulation), axis=-1)
        return Action.aoi(sensor, np.zeros((*obs.batch_shape, 2)), self.modulation)


class MaxAoIPursuit:
    """A strong AoI heuristic: schedule the sensor with the largest AoI x P(success) now,
    and fly toward the sensor with the largest AoI discounted by distance
    (AoI_j exp(-r_j / L), L = link_reach_m, shunning sensors the others picked last frame),
    at the fastest speed the channel-ageing curve allows (Jakes rho >= min_rho), slowing
    down on arrival."""

    name = "max_aoi"
    problem = Problem.AOI

    def __init__(
        self, scenario: Scenario, link_reach_m: float = 1000.0, min_rho: float = 0.95
    ) -> None:
        self.channel = ChannelModel(scenario.channel)
        self.modulation = scenario.aoi_modulation
        lim = scenario.fleet.limits
        self.v_lo, self.v_hi = lim.v_min_cruise_m_s, lim.v_max_m_s
        self.reach = link_reach_m
        grid = np.linspace(0.0, self.v_hi, 501)
        ok = grid[self.channel.rho(grid) >= min_rho]
        self.cruise = float(np.clip(ok.max() if ok.size else self.v_lo, self.v_lo, self.v_hi))

    def reset(self, seed: int | Sequence[int]) -> None:
        pass

    def act(self, obs: Observation) -> Action:
        sensor = np.argmax(scheduling_value(self.channel, obs, self.modulation), axis=-1)
        pos = obs.position_ned_m[..., None, :2]
        d = obs.sensor_ne_m - pos
        r = np.linalg.norm(d, axis=-1)
        crowd = 1.0 - np.clip(obs.mean_field_sensor_share, 0.0, 1.0)
        target = np.argmax(obs.aoi_s * np.exp(-r / self.reach) * crowd, axis=-1)
        dt = np.take_along_axis(d, target[..., None, None], axis=-2)[..., 0, :]
        dist = np.linalg.norm(dt, axis=-1)
        speed = np.minimum(self.cruise, dist)  # arrive within a frame instead of overshooting
        v = dt * (speed / np.maximum(dist, 1e-9))[..., None]
        return Action.aoi(sensor, v, self.modulation)
