"""Heuristics for the packet-loss problem (thesis ch. 3): RSA, CHSA and a strong greedy one.

Each works from the Observation only and broadcasts over its leading batch dims.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from scenarios.schema import InitialFill, Problem, Scenario
from sitl.model.arrays import FloatArray
from sitl.model.channel import ChannelModel, required_power_w
from sitl.model.interface import NO_SENSOR, Action, Observation
from sitl.model.seeds import PolicyRng


def random_in_range(
    rng: PolicyRng, uav_index: NDArray[np.int64], in_range: NDArray[np.bool_]
) -> NDArray[np.int64]:
    """A uniformly random in-range sensor per UAV, NO_SENSOR where none is in range."""
    u = np.where(in_range, rng.random(uav_index, in_range.shape[-1:]), -1.0)
    pick = np.argmax(u, axis=-1)
    return np.where(in_range.any(axis=-1), pick, NO_SENSOR).astype(np.int64)


def highest_feasible_modulation(
    ch: ChannelModel, gain_lin: FloatArray, top: int
) -> NDArray[np.int64]:
    """Highest phi whose required power (from the measured gain) fits under P_max; at least 1."""
    phis = np.arange(1, top + 1)
    c = ch.cfg
    req = required_power_w(gain_lin[..., None], phis, ch.noise_w, ch.margin_lin, c.k1, c.k2, c.ber)
    ok = req <= c.p_max_w
    best = np.where(ok, phis, 0).max(axis=-1)
    return np.maximum(best, 1).astype(np.int64)


class RandomSA:
    """RSA (thesis ch. 3): a random speed level at every waypoint, a random in-range sensor
    and a random modulation every frame, independent of the network state."""

    name = "rsa"
    problem = Problem.PACKET_LOSS

    def __init__(self, scenario: Scenario) -> None:
        self.levels = np.asarray(scenario.fleet.speed_levels_m_s, dtype=np.float64)
        self.top = scenario.channel.max_modulation
        self.reset(0)

    def reset(self, seed: int | Sequence[int]) -> None:
        self.rng = PolicyRng(seed)
        self._wp: NDArray[np.int64] | None = None
        self._speed: FloatArray | None = None

    def act(self, obs: Observation) -> Action:
        shape = obs.batch_shape
        new_speed = self.levels[self.rng.integers(0, len(self.levels), obs.uav_index)]
        if self._wp is None or self._wp.shape != shape or self._speed is None:
            speed = new_speed
        else:
            speed = np.where(obs.waypoint_index != self._wp, new_speed, self._speed)
        self._wp, self._speed = obs.waypoint_index.copy(), speed
        sensor = random_in_range(self.rng, obs.uav_index, obs.in_range)
        modulation = self.rng.integers(1, self.top + 1, obs.uav_index)
        return Action.packet_loss(sensor, modulation, speed)


class ChannelSA:
    """CHSA (thesis ch. 3): minimum cruise speed, schedule the in-range sensor with the
    highest measured channel gain. The thesis leaves the modulation open; CHSA takes the
    highest one the measured channel supports under P_max (greedy in throughput)."""

    name = "chsa"
    problem = Problem.PACKET_LOSS

    def __init__(self, scenario: Scenario) -> None:
        self.speed = float(min(scenario.fleet.speed_levels_m_s))
        self.channel = ChannelModel(scenario.channel)
        self.top = scenario.channel.max_modulation

    def reset(self, seed: int | Sequence[int]) -> None:
        pass

    def act(self, obs: Observation) -> Action:
        gains = np.where(obs.in_range, obs.channel_gain_db, -np.inf)
        best = np.argmax(gains, axis=-1)
        any_in = obs.in_range.any(axis=-1)
        sensor = np.where(any_in, best, NO_SENSOR)
        g_db = np.take_along_axis(gains, best[..., None], axis=-1)[..., 0]
        g = 10.0 ** (np.where(any_in, g_db, -200.0) / 10.0)
        phi = highest_feasible_modulation(self.channel, g, self.top)
        return Action.packet_loss(sensor, phi, self.speed)


class LargestQueueChannelAware:
    """LQCA, a strong non-learning baseline for the packet-loss problem.

    Sensor and modulation: maximise the expected packets delivered, weighted by overflow
    urgency, minus the expected fading loss (one per failed transmission), over every
    in-range sensor and modulation, using each sensor's queue and battery extrapolated
    from its last report (arrivals at lambda_pkt, harvesting at lambda_energy) and the exact
    success
    probability of the aged channel at the current speed (noncentral chi-square).
    Speed, by the channel-ageing curve: the fastest speed level at which the backlog in
    range can still be drained while it stays in range, with the success probability of
    a typical link at that speed taken into account; otherwise the slowest level.
    """

    name = "lqca"
    problem = Problem.PACKET_LOSS

    def __init__(self, scenario: Scenario) -> None:
        self.sc = scenario
        self.channel = ChannelModel(scenario.channel)
        self.top = scenario.channel.max_modulation
        self.levels = np.sort(np.asarray(scenario.fleet.speed_levels_m_s, dtype=np.float64))
        s = scenario.sensors
        prior = {InitialFill.EMPTY: 0.0, InitialFill.FULL: 1.0, InitialFill.UNIFORM: 0.5}
        self.q_prior = prior[s.initial_queue] * s.queue_len
        self.b_prior = prior[s.initial_battery] * s.battery_levels
        radius = scenario.channel.coverage_radius_m
        self.radius = radius if radius is not None else 0.5 * max(scenario.area.size_m)

    def reset(self, seed: int | Sequence[int]) -> None:
        pass

    def estimates(self, obs: Observation) -> tuple[FloatArray, FloatArray]:
        """Queue and battery of every sensor now, extrapolated from its last report."""
        s = self.sc.sensors
        known = np.isfinite(obs.report_age_s)
        age = np.where(known, obs.report_age_s, obs.time_s[..., None])
        q0 = np.where(known, obs.report_queue, self.q_prior)
        b0 = np.where(known, obs.report_battery, self.b_prior)
        q = np.minimum(s.queue_len, q0 + s.lambda_pkt * age)
        b = np.minimum(s.battery_levels, b0 + s.lambda_energy * age)
        return q, b

    def act(self, obs: Observation) -> Action:
        s = self.sc.sensors
        q, b = self.estimates(obs)
        phis = np.arange(1, self.top + 1, dtype=np.float64)
        gain = 10.0 ** (obs.channel_gain_db / 10.0)
        mean = 10.0 ** (obs.mean_gain_db / 10.0)
        speed = np.sqrt(np.sum(obs.velocity_ned_m_s**2, axis=-1))
        ok_gain = np.where(obs.in_range, gain, 1e-30)[..., None]
        p_s = self.channel.success_probability(
            ok_gain, mean[..., None], phis, speed[..., None, None]
        )
        p_tx = self.channel.transmit_power_w(ok_gain, phis)
        units = self.channel.energy_units(p_tx, s.energy_unit_j)
        n = np.minimum(phis, np.floor(q)[..., None])
        urgency = 1.0 + q[..., None] / s.queue_len
        score = n * p_s * urgency - (1.0 - p_s)  # packets moved vs. the expected f_ij
        feasible = obs.in_range[..., None] & (units <= b[..., None]) & (n > 0)
        score = np.where(feasible, score, -np.inf)
        flat = score.reshape(*score.shape[:-2], -1)
        best = np.argmax(flat, axis=-1)
        best_score = np.take_along_axis(flat, best[..., None], axis=-1)[..., 0]
        sensor = np.where(best_score > 0, best // self.top, NO_SENSOR)
        phi = (best % self.top + 1).astype(np.int64)
        return Action.packet_loss(sensor, phi, self._speed(obs, q))

    def _speed(self, obs: Observation, q: FloatArray) -> FloatArray:
        """Fastest level that drains the backlog in range within the dwell time there."""
        backlog = np.where(obs.in_range, q, 0.0).sum(axis=-1)
        rho = self.channel.rho(self.levels)
        typical = np.clip(rho, 0.0, 1.0)  # success of a median link decays with ageing
        dwell = 2.0 * self.radius / self.levels
        capacity = dwell * self.top * typical  # packets one UAV can take while passing
        fits = capacity[None, :] >= backlog.reshape(-1, 1)
        idx = np.where(fits.any(axis=1), len(self.levels) - 1 - np.argmax(fits[:, ::-1], axis=1), 0)
        return self.levels[idx].reshape(backlog.shape)
