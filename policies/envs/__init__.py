"""Learning environments over the one world model (numpy only, no torch).

- `make_vector_env(scenario, num_envs, seed)`: a natively batched Gymnasium VectorEnv,
  B worlds x I UAVs per World call (policies.envs.vector);
- `parallel_env(scenario, seed)`: a PettingZoo ParallelEnv, agents uav_0..uav_{I-1}
  (policies.envs.parallel);
- `single_agent_env(scenario, uav, seed)`: a Gymnasium Env for one UAV, the others flying
  the scenario's policy (policies.envs.single);
- Gymnasium ids `uasnet/PacketLoss-v0` (default scenario madrl_sa_paper) and `uasnet/AoI-v0`
  (mfhppo_paper): `gymnasium.make(id, scenario=..., uav=...)` gives the single-agent env,
  `gymnasium.make_vec(id, num_envs=B, vectorization_mode="vector_entry_point", ...)` the
  batched one.

`scenario` is a loaded Scenario, a path, or the name of a shipped scenario. Observations are
exactly `policies.runtime.features.encode` (uasnet-obs/1); rewards are the negative per-frame
cost (MODEL.md section 7); spaces are documented in policies.envs.spaces.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from policies.envs.core import WorldCore, episode_seed, frame_cost, resolve_scenario
from policies.envs.parallel import UasnetParallelEnv
from policies.envs.single import SingleUavEnv
from policies.envs.vector import UasnetVectorEnv
from scenarios.schema import Scenario

ENV_IDS = {"uasnet/PacketLoss-v0": "madrl_sa_paper", "uasnet/AoI-v0": "mfhppo_paper"}

__all__ = [
    "ENV_IDS",
    "SingleUavEnv",
    "UasnetParallelEnv",
    "UasnetVectorEnv",
    "WorldCore",
    "episode_seed",
    "frame_cost",
    "make_vector_env",
    "parallel_env",
    "register_envs",
    "resolve_scenario",
    "single_agent_env",
]


def make_vector_env(
    scenario: str | Path | Scenario, num_envs: int = 1, seed: int = 0
) -> UasnetVectorEnv:
    return UasnetVectorEnv(scenario, num_envs=num_envs, seed=seed)


def parallel_env(scenario: str | Path | Scenario, seed: int = 0) -> UasnetParallelEnv:
    return UasnetParallelEnv(scenario, seed=seed)


def single_agent_env(
    scenario: str | Path | Scenario, uav: int = 0, seed: int = 0, others: str | None = None
) -> SingleUavEnv:
    return SingleUavEnv(scenario, uav=uav, seed=seed, others=others)


def register_envs() -> None:
    """Register the Gymnasium ids (done on import; idempotent)."""
    for env_id, default in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="policies.envs.single:SingleUavEnv",
            vector_entry_point="policies.envs.vector:UasnetVectorEnv",
            kwargs={"scenario": default},
            disable_env_checker=True,
        )


register_envs()
