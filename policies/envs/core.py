"""What every env shares: B worlds of one scenario, observed through the uasnet-obs/1
encoding and scored by the per-frame cost of MODEL.md section 7 (reward = -cost).

Episode seeds follow the one rule of `sitl.model.seeds`: episode e of a run seeded S is
child e of SeedSequence(S), so the envs' episode e is `uasnet eval`'s episode e with the
same seed, and a batch of B worlds plays episodes e, e + 1, ..., e + B - 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from policies.envs.spaces import sensor_mask
from policies.runtime.features import encode
from scenarios.loader import load_scenario
from scenarios.schema import Problem, Scenario
from sitl.model.interface import Action, Observation
from sitl.model.world import FrameResult, World

COST_PARTS = {
    Problem.PACKET_LOSS: ("fading_loss", "overflow"),
    Problem.AOI: ("aoi_mean_s",),
}
"""The FrameResult fields whose sum is the problem's per-frame cost."""


def resolve_scenario(scenario: str | Path | Scenario) -> Scenario:
    """A loaded Scenario, a path to a scenario file, or the name of a shipped one."""
    if isinstance(scenario, Scenario):
        return scenario
    return load_scenario(scenario)


def frame_cost(problem: Problem, result: FrameResult) -> NDArray[np.float64]:
    """(B,) the problem's cost of one frame: packets lost (fading + overflow), or the mean AoI
    over the sensors (s)."""
    return np.sum(
        [np.asarray(getattr(result, f), dtype=np.float64) for f in COST_PARTS[problem]], axis=0
    )


def episode_seed(run_seed: int, episode: int) -> int:
    """Child `episode` of SeedSequence(run_seed), as `sitl.model.seeds.episode_seeds`."""
    child = np.random.SeedSequence(int(run_seed), spawn_key=(int(episode),))
    return int(child.generate_state(1, np.uint32)[0])


@dataclass
class Frame:
    """What the envs hand out after a reset or a step."""

    features: NDArray[np.float32]
    """(B, I, F) uasnet-obs/1."""
    observation: Observation
    sensor_mask: NDArray[np.bool_]
    """(B, I, J + 1)."""


class WorldCore:
    """B worlds of one scenario with their episode counter."""

    def __init__(self, scenario: Scenario, num_worlds: int, substeps: int | None = None) -> None:
        if num_worlds < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_worlds}")
        self.scenario = scenario
        self.problem = scenario.problem
        self.num_worlds = num_worlds
        self.world = World(scenario, substeps=substeps)
        self.n_uav = self.world.n_uav
        self.n_sensor = self.world.n_sensor
        self.run_seed = 0
        self.next_episode = 0
        self.episode_seeds: list[int] = []

    def seed(self, run_seed: int) -> None:
        self.run_seed = int(run_seed)
        self.next_episode = 0

    def reset(self, seeds: list[int] | None = None) -> Frame:
        """Start the next B episodes of the run (or episodes with exactly these seeds)."""
        if seeds is None:
            first = self.next_episode
            seeds = [episode_seed(self.run_seed, first + b) for b in range(self.num_worlds)]
            self.next_episode += self.num_worlds
        self.episode_seeds = [int(s) for s in seeds]
        self.world.reset(self.episode_seeds)
        return self.frame()

    def frame(self) -> Frame:
        obs = self.world.observe()
        return Frame(encode(obs, self.scenario), obs, sensor_mask(obs))

    def step(self, action: Action) -> tuple[FrameResult, NDArray[np.float64]]:
        result = self.world.step(action)
        return result, frame_cost(self.problem, result)

    @property
    def done(self) -> bool:
        return self.world.done

    def cost_parts(self, result: FrameResult) -> dict[str, NDArray[np.float64]]:
        return {
            f: np.asarray(getattr(result, f), dtype=np.float64) for f in COST_PARTS[self.problem]
        }
