"""A single-agent Gymnasium env: one UAV (`uav`) learns, the other UAVs fly a fixed policy
(`others`: a policy name or file, default the scenario's policy.default) on the same world.
Spaces per policies.envs.spaces; reward -(the frame's team cost); the episode ends by its
time limit after scenario.frames frames (truncated); info "sensor_mask" (J + 1,) (and as
"action_mask" in the space's mask format) and, after a step, "cost" and its parts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from policies.envs.core import Frame, WorldCore, resolve_scenario
from policies.envs.spaces import (
    action_space,
    aoi_action,
    observation_space,
    packet_loss_action,
    space_mask,
)
from policies.runtime.loader import scenario_policy
from scenarios.schema import Problem, Scenario
from sitl.model.interface import Action


class SingleUavEnv(gym.Env):
    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium declares it so

    def __init__(
        self,
        scenario: str | Path | Scenario = "madrl_sa_paper",
        uav: int = 0,
        seed: int = 0,
        others: str | None = None,
        substeps: int | None = None,
    ) -> None:
        self.scenario = resolve_scenario(scenario)
        count = self.scenario.fleet.count
        if not 0 <= uav < count:
            raise ValueError(f"uav must be in 0..{count - 1} for scenario {self.scenario.name!r}")
        self.uav = uav
        self.core = WorldCore(self.scenario, 1, substeps)
        self.core.seed(seed)
        self.others = scenario_policy(self.scenario, others)
        self.observation_space = observation_space(self.scenario)
        self.action_space = action_space(self.scenario)
        self._frame: Frame | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed(seed)
            self.action_space.seed(seed)
        self._frame = self.core.reset()
        self.others.reset(self.core.episode_seeds)
        return self._frame.features[0, self.uav], self._info({})

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._frame is None or self.core.done:
            raise RuntimeError("call reset() before step() (and after the episode ends)")
        fleet = self.others.act(self._frame.observation)
        if self.scenario.problem is Problem.PACKET_LOSS:
            mine = packet_loss_action(self.scenario, np.asarray(action)[None, None])
        else:
            mine = aoi_action(
                self.scenario,
                np.asarray(action["sensor"])[None, None],
                np.asarray(action["velocity"])[None, None],
            )
        joint = {}
        for name in ("sensor", "modulation", "speed_m_s", "velocity_ne_m_s"):
            value = np.array(getattr(fleet, name), copy=True)
            value[0, self.uav] = getattr(mine, name)[0, 0]
            joint[name] = value
        result, cost = self.core.step(Action(**joint))
        self._frame = self.core.frame()
        info = self._info(
            {
                "cost": float(cost[0]),
                **{k: float(v[0]) for k, v in self.core.cost_parts(result).items()},
            }
        )
        return self._frame.features[0, self.uav], -float(cost[0]), False, self.core.done, info

    def _info(self, extra: dict[str, float]) -> dict[str, Any]:
        assert self._frame is not None
        mask = self._frame.sensor_mask[0, self.uav]
        return {
            "sensor_mask": mask,
            "action_mask": space_mask(self.scenario.problem, mask, self.scenario),
            **extra,
        }
