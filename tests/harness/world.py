"""Shared helpers of the world-model tests: scenario builders and random actions."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from scenarios import Scenario, scenario_from_dict
from sitl.model.interface import NO_SENSOR, Action, Observation


def make_scenario(**overrides: Any) -> Scenario:
    """A small AoI scenario (wind off) with `overrides` merged in section by section."""
    base: dict[str, Any] = {
        "name": "test",
        "problem": "aoi",
        "area": {"size_m": [600.0, 600.0]},
        "time": {"duration_s": 20.0},
        "sensors": {"count": 12, "seed": 1},
        "channel": {},
        "fleet": {"count": 3, "wind_sigma_m_sqrt_s": 0.0},
    }
    data = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return scenario_from_dict(data)


def packet_loss_scenario(**overrides: Any) -> Scenario:
    fleet = {"trajectory": {"kind": "lawnmower", "waypoints": 20}, "start": "trajectory"}
    fleet.update(overrides.pop("fleet", {}))
    return make_scenario(problem="packet_loss", fleet=fleet, **overrides)


def random_action(
    rng: np.random.Generator, scenario: Scenario, obs: Observation, p_idle: float = 0.15
) -> Action:
    """A random Action (B, I): idle, collide on purpose, an in-range sensor, or any sensor."""
    B, I = obs.batch_shape
    J = scenario.sensors.count
    sensor = np.empty((B, I), dtype=np.int64)
    for b in range(B):
        for i in range(I):
            r = rng.random()
            reach = np.flatnonzero(obs.in_range[b, i])
            if r < p_idle:
                sensor[b, i] = NO_SENSOR
            elif r < p_idle + 0.2 and i > 0:
                sensor[b, i] = sensor[b, rng.integers(0, i)]  # maybe a collision
                if sensor[b, i] == NO_SENSOR:
                    sensor[b, i] = rng.integers(0, J)
            elif r < 0.9 and reach.size:
                sensor[b, i] = rng.choice(reach)
            else:
                sensor[b, i] = rng.integers(0, J)
    top = scenario.channel.max_modulation
    modulation = rng.integers(1, top + 1, (B, I))
    speed = np.where(
        rng.random((B, I)) < 0.5,
        rng.choice(scenario.fleet.speed_levels_m_s, (B, I)),
        rng.uniform(0.0, 30.0, (B, I)),
    )
    velocity = rng.uniform(-35.0, 35.0, (B, I, 2))
    velocity[rng.random((B, I)) < 0.1] = 0.0
    return Action(sensor=sensor, modulation=modulation, speed_m_s=speed, velocity_ne_m_s=velocity)
