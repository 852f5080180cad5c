"""Load and validate scenario files with messages a user can act on."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError
from pydantic_core import ErrorDetails

from scenarios.errors import UserError
from scenarios.schema import Scenario

SHIPPED_DIR = Path(__file__).resolve().parent


class ScenarioError(UserError):
    """A scenario file cannot be used; the message names file, field and expectation."""


def _field_path(loc: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts) or "(top level)"


def _describe(err: ErrorDetails) -> str:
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
    except ValidationError as exc:
        lines = [_describe(e) for e in exc.errors()]
        raise ScenarioError(f"{source}: invalid scenario\n  " + "\n  ".join(lines)) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read a YAML scenario with yaml.safe_load and validate it.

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
    if p.is_dir():
        raise ScenarioError(f"{path}: is a folder, expected a YAML scenario file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read ({exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(f"{path}: not valid YAML{where}: {problem}") from None
    return scenario_from_dict(data, source=str(path), source_dir=p.resolve().parent)


def resolve_path(scenario: Scenario, relative: str) -> Path:
    """A path named in a scenario, taken relative to the scenario file's folder."""
    q = Path(relative)
    if q.is_absolute() or scenario.source_dir is None:
        return q
    return Path(scenario.source_dir) / q


def dump_resolved(scenario: Scenario) -> str:
    """The scenario with every default filled in, as YAML."""
    return yaml.safe_dump(scenario.model_dump(mode="json"), sort_keys=False)
