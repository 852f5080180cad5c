"""What each UAV's own collection took off the mean AoI in a frame: the per-UAV learning
signal of the AoI learners' 'own' reward (MF-HPPO) and 'local' cost (MADQN)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from policies.runtime.features import OWN_FEATURES
from scenarios.schema import Scenario
from sitl.model.world import OUTCOME_NAMES

AOI_BLOCK = 8
"""Index of the AoI block (aoi_s / duration_s) among uasnet-obs/1's per-sensor blocks."""
SUCCESS = OUTCOME_NAMES.index("success")


def sensor_aoi_s(obs: NDArray[np.float32], scenario: Scenario) -> NDArray[np.float64]:
    """(B, I, F) features -> (B, J) the AoI of each sensor as UAV 0's features hold it
    (every UAV's agree)."""
    j = scenario.sensors.count
    start = OWN_FEATURES + AOI_BLOCK * j
    block = obs[:, 0, start : start + j].astype(np.float64)
    return block * float(scenario.time.duration_s)


def own_aoi_credit(
    aoi_before_s: NDArray[np.float64],
    sensor: NDArray[np.int64],
    outcome: NDArray[np.int64],
    n_sensors: int,
) -> NDArray[np.float64]:
    """(B, J) AoI before the frame, (B, I) raw sensor choices (J: nobody) and outcomes ->
    (I, B) the age, divided by J, of the update each UAV delivered; a sensor two UAVs
    collect in the same frame counts for the first."""
    b, n_agents = sensor.shape
    gained = np.zeros((n_agents, b))
    success = outcome == SUCCESS
    for w in range(b):
        seen: set[int] = set()
        for i in range(n_agents):
            j = int(sensor[w, i])
            if success[w, i] and j < n_sensors and j not in seen:
                seen.add(j)
                gained[i, w] = aoi_before_s[w, j] / n_sensors
    return gained
