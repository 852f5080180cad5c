"""The envs' spaces and the raw-action <-> Action mapping, for both problems.

Per UAV (J sensors, M modulations, L speed levels, F = features.feature_size(J)):

- observation: Box(-5, 5, (F,), float32), exactly `policies.runtime.features.encode`
  (uasnet-obs/1), the input the companion's exported policy sees; every feature is scaled to
  about [-1, 1] and the gains are clipped to [-5, 5], so the bounds hold by construction.
- packet loss (thesis ch. 3): MultiDiscrete([J + 1, M, L]) = (sensor, modulation, speed):
  sensor J schedules nobody, modulation m means phi = m + 1, speed l is
  fleet.speed_levels_m_s[l].
- AoI (thesis ch. 4): Dict(sensor=Discrete(J + 1), velocity=Box(-1, 1, (2,))): the velocity
  is (north, east) as a fraction of fleet.limits.v_max_m_s, its norm capped at 1; the
  modulation is the scenario's aoi_modulation.

The sensor mask (info "sensor_mask", bool (J + 1,)) marks the sensors in range, and the last
entry ("nobody") is always allowed. The per-agent envs also give it as "action_mask" in the
action space's own mask format (`space_mask`), so that `action_space.sample(mask=...)` draws
only answerable sensors.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from policies.runtime.features import feature_size
from scenarios.schema import Problem, Scenario
from sitl.model.interface import NO_SENSOR, Action, Observation

FEATURE_BOUND = 5.0


def observation_space(scenario: Scenario) -> spaces.Box:
    f = feature_size(scenario.sensors.count)
    return spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, (f,), dtype=np.float32)


def packet_loss_nvec(scenario: Scenario) -> NDArray[np.int64]:
    return np.array(
        [
            scenario.sensors.count + 1,
            scenario.channel.max_modulation,
            len(scenario.fleet.speed_levels_m_s),
        ],
        dtype=np.int64,
    )


def action_space(scenario: Scenario) -> spaces.Space:  # type: ignore[type-arg]
    j = scenario.sensors.count
    if scenario.problem is Problem.PACKET_LOSS:
        return spaces.MultiDiscrete(packet_loss_nvec(scenario))
    return spaces.Dict(
        {
            "sensor": spaces.Discrete(j + 1),
            "velocity": spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
        }
    )


def sensor_choice(raw_sensor: NDArray[np.int64], n_sensors: int) -> NDArray[np.int64]:
    """Raw sensor index (J: nobody) -> Action.sensor (NO_SENSOR: nobody)."""
    s = np.asarray(raw_sensor, dtype=np.int64)
    if np.any((s < 0) | (s > n_sensors)):
        raise ValueError(f"sensor action must be in [0, {n_sensors}], got {s}")
    return np.where(s == n_sensors, NO_SENSOR, s)


def packet_loss_action(scenario: Scenario, raw: NDArray[np.int64]) -> Action:
    """(..., 3) MultiDiscrete actions -> Action of leading shape (...)."""
    a = np.asarray(raw, dtype=np.int64)
    nvec = packet_loss_nvec(scenario)
    if a.shape[-1:] != (3,):
        raise ValueError(f"packet-loss actions have 3 components, got shape {a.shape}")
    if np.any((a < 0) | (a >= nvec)):
        raise ValueError(f"packet-loss action out of MultiDiscrete({nvec.tolist()}): {a}")
    levels = np.asarray(scenario.fleet.speed_levels_m_s, dtype=np.float64)
    return Action.packet_loss(
        sensor_choice(a[..., 0], scenario.sensors.count), a[..., 1] + 1, levels[a[..., 2]]
    )


def aoi_velocity_m_s(scenario: Scenario, fraction: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., 2) velocity fractions in [-1, 1] -> m/s, the norm capped at v_max."""
    v = np.clip(np.asarray(fraction, dtype=np.float64), -1.0, 1.0)
    if not np.all(np.isfinite(v)):
        raise ValueError("velocity action must be finite")
    norm = np.hypot(v[..., 0], v[..., 1])[..., None]
    v = np.where(norm > 1.0, v / np.maximum(norm, 1e-12), v)
    return v * float(scenario.fleet.limits.v_max_m_s)


def aoi_action(
    scenario: Scenario, sensor: NDArray[np.int64], velocity: NDArray[np.float64]
) -> Action:
    return Action.aoi(
        sensor_choice(sensor, scenario.sensors.count),
        aoi_velocity_m_s(scenario, velocity),
        scenario.aoi_modulation,
    )


def sensor_mask(obs: Observation) -> NDArray[np.bool_]:
    """(..., J + 1) which sensor choices can be answered (in range), "nobody" always."""
    in_range = np.asarray(obs.in_range, dtype=bool)
    nobody = np.ones((*in_range.shape[:-1], 1), dtype=bool)
    return np.concatenate([in_range, nobody], axis=-1)


def raw_from_action(scenario: Scenario, action: Action) -> NDArray[np.int64]:
    """The MultiDiscrete form of a packet-loss Action (a heuristic's choice as an env action;
    speeds must be speed levels)."""
    j = scenario.sensors.count
    levels = np.asarray(scenario.fleet.speed_levels_m_s, dtype=np.float64)
    speed = np.asarray(action.speed_m_s, dtype=np.float64)
    level = np.argmin(np.abs(speed[..., None] - levels), axis=-1)
    if not np.allclose(levels[level], speed):
        raise ValueError(f"speeds {speed} are not all speed levels {levels.tolist()}")
    sensor = np.where(np.asarray(action.sensor) == NO_SENSOR, j, action.sensor)
    return np.stack([sensor, np.asarray(action.modulation) - 1, level], axis=-1).astype(np.int64)


def space_mask(problem: Problem, mask: NDArray[np.bool_], scenario: Scenario) -> Any:
    """One agent's sensor mask (J + 1,) in the format its action space's `sample(mask=)`
    takes: a tuple of int8 arrays (MultiDiscrete) or a dict (Dict)."""
    sensor = np.asarray(mask, dtype=np.int8)
    if problem is Problem.PACKET_LOSS:
        m = scenario.channel.max_modulation
        levels = len(scenario.fleet.speed_levels_m_s)
        return (sensor, np.ones(m, dtype=np.int8), np.ones(levels, dtype=np.int8))
    return {"sensor": sensor, "velocity": None}
