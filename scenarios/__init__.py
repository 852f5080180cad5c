"""Scenario files: the schema and the loader every other package uses."""

from scenarios.errors import ScenarioError
from scenarios.loader import load_scenario, scenario_from_dict
from scenarios.point_files import resolve_path
from scenarios.schema import Problem, Scenario

__all__ = [
    "Problem",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "resolve_path",
    "scenario_from_dict",
]
