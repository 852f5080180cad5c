"""Policies by name: the heuristics' registry, exported policy files, and the per-UAV mix a
scenario asks for."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields

import numpy as np

from policies.heuristics import aoi, packet_loss
from policies.runtime.catalogue import HEURISTICS, is_policy_file, policy_names
from policies.runtime.onnx_policy import OnnxPolicy
from policies.runtime.protocol import Policy, PolicyError, PolicyFactory
from scenarios.schema import Problem, Scenario
from sitl.model.interface import Action, Observation

FACTORIES: dict[str, PolicyFactory] = {
    "rsa": packet_loss.RandomSA,
    "chsa": packet_loss.ChannelSA,
    "lqca": packet_loss.LargestQueueChannelAware,
    "rstd": aoi.RandomScheduleTrajectory,
    "max_aoi": aoi.MaxAoIPursuit,
    "max_aoi_hover": aoi.MaxAoIHover,
}
"""The heuristics by name (their problems: policies.runtime.catalogue.HEURISTICS)."""


def _registry() -> dict[str, tuple[Problem, PolicyFactory]]:
    return {name: (HEURISTICS[name], factory) for name, factory in FACTORIES.items()}


def load_policy(name: str, scenario: Scenario) -> Policy:
    """A policy by heuristic name, or an exported policy file (policies.runtime.onnx_policy)."""
    if is_policy_file(name):
        return OnnxPolicy(name, scenario)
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


class PerUavPolicy:
    """A different policy per UAV index (scenario field policy.per_uav); each UAV's action
    comes from its own policy, evaluated on the whole batch and selected by uav_index."""

    def __init__(self, default: Policy, overrides: dict[int, Policy]) -> None:
        self.default = default
        self.overrides = overrides
        self.name = (
            "per_uav("
            + ",".join(
                [f"*={default.name}"] + [f"{k}={p.name}" for k, p in sorted(overrides.items())]
            )
            + ")"
        )
        self.problem = default.problem

    def reset(self, seed: int | Sequence[int]) -> None:
        self.default.reset(seed)
        for p in self.overrides.values():
            p.reset(seed)

    def act(self, obs: Observation) -> Action:
        base = self.default.act(obs)
        out = {f.name: np.array(getattr(base, f.name), copy=True) for f in fields(Action)}
        for k, pol in self.overrides.items():
            a = pol.act(obs)
            mine = np.asarray(obs.uav_index) == k
            for f in fields(Action):
                v = getattr(a, f.name)
                sel = mine if v.ndim == mine.ndim else mine[..., None]
                out[f.name] = np.where(sel, v, out[f.name])
        return Action(**out)


def scenario_policy(scenario: Scenario, override: str | None = None) -> Policy:
    """The policy a scenario asks for (policy.default and policy.per_uav), or `override`
    for every UAV."""
    if override is not None:
        return load_policy(override, scenario)
    cfg = scenario.policy
    bad = [k for k in cfg.per_uav if not 0 <= k < scenario.fleet.count]
    if bad:
        raise PolicyError(
            f"scenario {scenario.name!r}: policy.per_uav names UAV {bad[0]}, but the fleet "
            f"has UAVs 0..{scenario.fleet.count - 1}"
        )
    default = load_policy(cfg.default, scenario)
    if not cfg.per_uav:
        return default
    return PerUavPolicy(default, {k: load_policy(v, scenario) for k, v in cfg.per_uav.items()})
