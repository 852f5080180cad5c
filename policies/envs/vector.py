"""A natively batched Gymnasium VectorEnv: B worlds x I UAVs stepped in one World call
(the pattern of Gymnasium's CartPoleVectorEnv).

Each sub-env is one world with all its UAVs, so the single spaces are the fleet's:

- single_observation_space: Box(-5, 5, (I, F), float32), row i = UAV i's uasnet-obs/1;
- single_action_space: packet loss MultiDiscrete of shape (I, 3) (row i: sensor,
  modulation, speed of UAV i; policies.envs.spaces); AoI Dict(sensor=MultiDiscrete((I,)),
  velocity=Box(-1, 1, (I, 2)));
- reward: -(the frame's cost), one per world: the UAVs share it (a cooperative team);
- every episode lasts scenario.frames frames and ends by its time limit (truncation; the
  time left is in the observation), in every world at once;
- autoreset_mode NEXT_STEP: the step after the last frame starts the next B episodes,
  ignores its actions and returns reward 0;
- infos: "sensor_mask" (B, I, J + 1), "episode_seed" (B,), after a step also "cost" and
  its parts ("fading_loss", "overflow" or "aoi_mean_s"), "outcome" (B, I: each UAV's
  outcome code, sitl.model.world.OUTCOME_NAMES) and "overflow_by_sensor" (B, J), each with
  its "_name" mask.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from policies.envs.core import Frame, WorldCore, resolve_scenario
from policies.envs.spaces import FEATURE_BOUND, aoi_action, packet_loss_action, packet_loss_nvec
from policies.runtime.features import feature_size
from scenarios.schema import Problem, Scenario
from sitl.model.interface import Action


def fleet_observation_space(scenario: Scenario) -> spaces.Box:
    shape = (scenario.fleet.count, feature_size(scenario.sensors.count))
    return spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, shape, dtype=np.float32)


def fleet_action_space(scenario: Scenario) -> spaces.Space:  # type: ignore[type-arg]
    i, j = scenario.fleet.count, scenario.sensors.count
    if scenario.problem is Problem.PACKET_LOSS:
        return spaces.MultiDiscrete(np.tile(packet_loss_nvec(scenario), (i, 1)))
    return spaces.Dict(
        {
            "sensor": spaces.MultiDiscrete(np.full(i, j + 1)),
            "velocity": spaces.Box(-1.0, 1.0, (i, 2), dtype=np.float32),
        }
    )


def fleet_action(scenario: Scenario, actions: Any) -> Action:
    """Batched raw actions (B, I, ...) -> Action (B, I)."""
    if scenario.problem is Problem.PACKET_LOSS:
        return packet_loss_action(scenario, np.asarray(actions))
    return aoi_action(scenario, np.asarray(actions["sensor"]), np.asarray(actions["velocity"]))


class UasnetVectorEnv(VectorEnv):
    metadata: dict[str, Any] = {  # noqa: RUF012 - gymnasium declares it so
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": [],
    }

    def __init__(
        self,
        scenario: str | Path | Scenario = "madrl_sa_paper",
        num_envs: int = 1,
        seed: int = 0,
        substeps: int | None = None,
    ) -> None:
        self.scenario = resolve_scenario(scenario)
        self.core = WorldCore(self.scenario, num_envs, substeps)
        self.core.seed(seed)
        self.num_envs = num_envs
        self.single_observation_space = fleet_observation_space(self.scenario)
        self.single_action_space = fleet_action_space(self.scenario)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.problem = self.scenario.problem
        self._autoreset = False
        self._started = False

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """seed: an int restarts the run's episode sequence from that run seed (episode e
        then matches `uasnet eval --seed S`'s episode e); a list gives each world's episode
        seed; None continues the sequence."""
        super().reset(seed=seed if isinstance(seed, int) else None)
        if isinstance(seed, list):
            if len(seed) != self.num_envs:
                raise ValueError(f"reset got {len(seed)} seeds for {self.num_envs} envs")
            frame = self.core.reset(seed)
        else:
            if seed is not None:
                self.core.seed(seed)
            frame = self.core.reset()
        self._autoreset = False
        self._started = True
        return frame.features, self._infos(frame)

    def step(
        self, actions: Any
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.bool_],
        dict[str, Any],
    ]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        b = self.num_envs
        if self._autoreset:
            frame = self.core.reset()
            self._autoreset = False
            false = np.zeros(b, dtype=bool)
            return frame.features, np.zeros(b), false, false.copy(), self._infos(frame)
        result, cost = self.core.step(fleet_action(self.scenario, actions))
        frame = self.core.frame()
        infos = self._infos(frame)
        extra = {
            "cost": cost,
            **self.core.cost_parts(result),
            "outcome": result.outcome,
            "overflow_by_sensor": result.overflow_by_sensor,
        }
        for name, value in extra.items():
            infos[name] = value
            infos[f"_{name}"] = np.ones(b, dtype=bool)
        done = self.core.done
        self._autoreset = done
        return (
            frame.features,
            -cost,
            np.zeros(b, dtype=bool),
            np.full(b, done, dtype=bool),
            infos,
        )

    def _infos(self, frame: Frame) -> dict[str, Any]:
        b = self.num_envs
        return {
            "sensor_mask": frame.sensor_mask,
            "_sensor_mask": np.ones(b, dtype=bool),
            "episode_seed": np.asarray(self.core.episode_seeds, dtype=np.int64),
            "_episode_seed": np.ones(b, dtype=bool),
        }
