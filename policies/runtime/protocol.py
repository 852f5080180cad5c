"""The policy interface every driver calls (eval, envs, the companion runner)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

from scenarios.errors import UserError
from scenarios.schema import Problem, Scenario
from sitl.model.interface import Action, Observation


class PolicyError(UserError):
    """A policy cannot be used for this scenario (unknown name, wrong problem, bad file)."""


class Policy(Protocol):
    """Maps Observations (any leading batch shape) to Actions of the same leading shape."""

    name: str
    problem: Problem

    def reset(self, seed: int | Sequence[int]) -> None:
        """Start of an episode: clear memory, reseed any randomness. With a sequence, one seed
        per element of the first batch dimension (one per world), so that each episode's
        decisions depend on its own seed only."""

    def act(self, obs: Observation) -> Action:
        """One decision per UAV in `obs`."""


PolicyFactory = Callable[[Scenario], Policy]
