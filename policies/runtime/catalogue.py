"""Which policies exist, by name and problem, without loading any of them: what
`uasnet scenario check` needs to refuse a scenario whose policy would not load (the
factories themselves are in policies.runtime.loader, held to this list by a test)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

from scenarios.point_files import resolve_path
from scenarios.schema import Problem, Scenario

HEURISTICS: Mapping[str, Problem] = MappingProxyType(
    {
        "rsa": Problem.PACKET_LOSS,
        "chsa": Problem.PACKET_LOSS,
        "lqca": Problem.PACKET_LOSS,
        "rstd": Problem.AOI,
        "max_aoi": Problem.AOI,
        "max_aoi_hover": Problem.AOI,
    }
)


def is_policy_file(name: str) -> bool:
    """A policy argument that names a file rather than a heuristic."""
    return name.lower().endswith(".onnx") or "/" in name or Path(name).is_file()


def policy_names(problem: Problem | None = None) -> list[str]:
    return [n for n, p in HEURISTICS.items() if problem is None or p is problem]


def policy_problem(scenario: Scenario, name: str, where: str) -> str | None:
    """Why the scenario's policy `name` (at field `where`) cannot fly it, or None if it can
    (a heuristic of the scenario's problem, or a policy file that exists; the file's
    contents are checked when it loads)."""
    if is_policy_file(name):
        path = resolve_path(scenario, name)
        if not path.is_file() and not Path(name).is_file():
            return f"{where}: policy file {name} not found"
        return None
    key = name.strip().lower()
    if key not in HEURISTICS:
        return (
            f"{where}: unknown policy {name!r}: expected one of {', '.join(sorted(HEURISTICS))} "
            "or a policy file (.onnx)"
        )
    if HEURISTICS[key] is not scenario.problem:
        fits = ", ".join(policy_names(scenario.problem))
        return (
            f"{where}: policy {name!r} solves the {HEURISTICS[key].value} problem, the scenario "
            f"poses {scenario.problem.value}: use one of {fits}"
        )
    return None


def scenario_policy_problems(scenario: Scenario) -> list[str]:
    """Every reason the scenario's policies (policy.default, policy.per_uav) cannot fly it."""
    named = [("policy.default", scenario.policy.default)] + [
        (f"policy.per_uav[{k}]", v) for k, v in sorted(scenario.policy.per_uav.items())
    ]
    return [why for where, name in named if (why := policy_problem(scenario, name, where))]
