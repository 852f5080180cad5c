"""The policy interface and the name -> policy registry."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

from scenarios.schema import Problem, Scenario
from sitl.interface import Action, Observation


class PolicyError(Exception):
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


def _registry() -> dict[str, tuple[Problem, PolicyFactory]]:
    from policies.heuristics import aoi, packet_loss

    return {
        "rsa": (Problem.PACKET_LOSS, packet_loss.RandomSA),
        "chsa": (Problem.PACKET_LOSS, packet_loss.ChannelSA),
        "lqca": (Problem.PACKET_LOSS, packet_loss.LargestQueueChannelAware),
        "rstd": (Problem.AOI, aoi.RandomScheduleTrajectory),
        "max_aoi": (Problem.AOI, aoi.MaxAoIPursuit),
        "max_aoi_hover": (Problem.AOI, aoi.MaxAoIHover),
    }


def policy_names(problem: Problem | None = None) -> list[str]:
    return [n for n, (p, _) in _registry().items() if problem is None or p is problem]


def load_policy(name: str, scenario: Scenario) -> Policy:
    """A policy by heuristic name (exported policy files come with the learners)."""
    reg = _registry()
    key = name.strip().lower()
    if key not in reg:
        raise PolicyError(
            f"unknown policy {name!r}: expected one of {', '.join(sorted(reg))} "
            f"(for {scenario.problem.value}: {', '.join(policy_names(scenario.problem))})"
        )
    problem, factory = reg[key]
    if problem is not scenario.problem:
        raise PolicyError(
            f"policy {name!r} solves the {problem.value} problem but scenario "
            f"{scenario.name!r} poses {scenario.problem.value}: use one of "
            f"{', '.join(policy_names(scenario.problem))}"
        )
    return factory(scenario)
