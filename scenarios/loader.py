"""Load and validate scenario files with messages a user can act on.

A scenario file is YAML read by scenarios.yaml_file (a safe loader that also refuses aliases
and deep nesting) up to MAX_SCENARIO_BYTES; every CSV file it names is read and checked too
(scenarios.point_files), so a file that loads runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError
from pydantic_core import ErrorDetails

from scenarios.errors import ScenarioError
from scenarios.point_files import check_point_files
from scenarios.schema import Scenario
from scenarios.yaml_file import read_yaml_file

SHIPPED_DIR = Path(__file__).resolve().parent
MAX_SCENARIO_BYTES = 1024 * 1024


def _field_path(loc: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts) or "(top level)"


def describe_error(err: ErrorDetails) -> str:
    loc = tuple(x for x in err["loc"] if not (isinstance(x, str) and x.startswith("function-")))
    msg = err["msg"].removeprefix("Value error, ")
    typ = err["type"]
    where = _field_path(loc)
    if typ == "extra_forbidden":
        return f"{where}: unknown field (check the spelling; see docs/model.md for the fields)"
    if typ == "missing":
        return f"{where}: required field is missing"
    got = err.get("input")
    shown = "" if isinstance(got, dict) else f", got {got!r}"
    return f"{where}: {msg}{shown}"


def scenario_from_dict(
    data: Any, source: str = "<scenario>", source_dir: Path | None = None
) -> Scenario:
    """Validate a mapping as a scenario; raise ScenarioError naming each bad field."""
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{source}: expected a mapping of scenario fields at the top level, "
            f"got {type(data).__name__}"
        )
    data = dict(data)
    if source_dir is not None:
        data["source_dir"] = str(source_dir)
    try:
        return Scenario.model_validate(data)
    except RecursionError:
        raise ScenarioError(f"{source}: invalid scenario: nested too deeply") from None
    except ValidationError as exc:
        lines = [describe_error(e) for e in exc.errors()]
        raise ScenarioError(f"{source}: invalid scenario\n  " + "\n  ".join(lines)) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read a YAML scenario (scenarios.yaml_file) and validate it.

    A bare name such as ``demo`` or ``demo.yaml`` that does not exist as a path
    is looked up among the shipped scenarios.
    """
    p = Path(path)
    if not p.exists():
        shipped = SHIPPED_DIR / (p.name if p.suffix else p.name + ".yaml")
        if p.parent == Path(".") and shipped.exists():
            p = shipped
        else:
            raise ScenarioError(f"{path}: scenario file not found")
    data = read_yaml_file(
        p,
        "scenario file",
        MAX_SCENARIO_BYTES,
        ScenarioError,
        "; a scenario file is a few hundred bytes (sensor and waypoint lists go in a CSV file "
        "it names)",
    )
    scenario = scenario_from_dict(data, source=str(path), source_dir=p.resolve().parent)
    check_point_files(scenario)
    return scenario


def dump_resolved(scenario: Scenario) -> str:
    """The scenario with every default filled in, as YAML."""
    return yaml.safe_dump(scenario.model_dump(mode="json"), sort_keys=False)
