"""Scenario files: the schema and the loader every other package uses."""

from scenarios.loader import ScenarioError, load_scenario, resolve_path, scenario_from_dict
from scenarios.schema import Problem, Scenario

__all__ = [
    "Problem",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "resolve_path",
    "scenario_from_dict",
]
