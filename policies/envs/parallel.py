"""A PettingZoo ParallelEnv: one world, agents uav_0 .. uav_{I-1}, over the envs' core.

Per agent: the observation and action spaces of policies.envs.spaces; the reward is the
team's, -(the frame's cost), the same for every agent; every agent's episode ends together
by its time limit (truncation) after scenario.frames frames. infos[agent] holds
"sensor_mask" (J + 1,), the same as "action_mask" in the space's mask format, and, after a
step, "cost" and its parts.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pettingzoo import ParallelEnv

from policies.envs.core import Frame, WorldCore, resolve_scenario
from policies.envs.spaces import action_space, observation_space, space_mask
from policies.envs.vector import fleet_action
from scenarios.schema import Problem, Scenario


class UasnetParallelEnv(ParallelEnv):  # type: ignore[misc,unused-ignore]
    metadata: ClassVar[dict[str, Any]] = {
        "name": "uasnet_v0",
        "render_modes": [],
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Path | Scenario = "madrl_sa_paper",
        seed: int = 0,
        substeps: int | None = None,
    ) -> None:
        self.scenario = resolve_scenario(scenario)
        self.core = WorldCore(self.scenario, 1, substeps)
        self.core.seed(seed)
        self.possible_agents = [f"uav_{i}" for i in range(self.scenario.fleet.count)]
        self.agents: list[str] = []
        self.render_mode = None

    @functools.cache  # noqa: B019 - one space object per agent, as PettingZoo asks
    def observation_space(self, agent: str) -> Any:
        return observation_space(self.scenario)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> Any:
        return action_space(self.scenario)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        if seed is not None:
            self.core.seed(seed)
            for i, agent in enumerate(self.possible_agents):
                self.action_space(agent).seed(seed + i)
        frame = self.core.reset()
        self.agents = list(self.possible_agents)
        return self._observations(frame), self._infos(frame, {})

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[dict[str, Any], dict[str, float], dict[str, bool], dict[str, bool], dict[str, Any]]:
        if not self.agents:
            raise RuntimeError("the episode is over: call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}: every live agent acts")
        if self.scenario.problem is Problem.PACKET_LOSS:
            raw: Any = np.stack([np.asarray(actions[a]) for a in self.agents])[None]
        else:
            raw = {
                "sensor": np.array([[int(actions[a]["sensor"]) for a in self.agents]]),
                "velocity": np.stack([np.asarray(actions[a]["velocity"]) for a in self.agents])[
                    None
                ],
            }
        result, cost = self.core.step(fleet_action(self.scenario, raw))
        frame = self.core.frame()
        parts = {k: float(v[0]) for k, v in self.core.cost_parts(result).items()}
        extra = {"cost": float(cost[0]), **parts}
        done = self.core.done
        agents = self.agents
        observations = self._observations(frame)
        rewards = {a: -float(cost[0]) for a in agents}
        terminations = {a: False for a in agents}
        truncations = {a: done for a in agents}
        infos = self._infos(frame, extra)
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _observations(self, frame: Frame) -> dict[str, Any]:
        return {a: frame.features[0, i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, frame: Frame, extra: dict[str, float]) -> dict[str, Any]:
        return {
            a: {
                "sensor_mask": frame.sensor_mask[0, i],
                "action_mask": space_mask(
                    self.scenario.problem, frame.sensor_mask[0, i], self.scenario
                ),
                **extra,
            }
            for i, a in enumerate(self.possible_agents)
        }

    def render(self) -> None:
        return None

    def close(self) -> None:
        return None

    def state(self) -> np.ndarray:
        """The global state: every UAV's features, (I * F,)."""
        return self.core.frame().features[0].reshape(-1)
