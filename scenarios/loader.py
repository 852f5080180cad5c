"""Load and validate scenario files with messages a user can act on.

A scenario file is YAML read with a safe loader that also refuses aliases (`*name`: a
billion-laughs file would expand without bound), files over MAX_SCENARIO_BYTES and nesting
deeper than MAX_DEPTH; every CSV file it names is read and checked too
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

SHIPPED_DIR = Path(__file__).resolve().parent
MAX_SCENARIO_BYTES = 1024 * 1024
MAX_DEPTH = 32
"""Deepest nesting of mappings and lists a scenario file may have (the schema needs 4)."""


class _ScenarioYamlLoader(yaml.SafeLoader):
    """yaml.SafeLoader without aliases and with a nesting limit."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.YAMLError(
                f"at line {event.start_mark.line + 1}: aliases (*{event.anchor}) are not "
                "allowed in scenario files; write the value out"
            )
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                event = self.peek_event()
                raise yaml.YAMLError(
                    f"at line {event.start_mark.line + 1}: nested deeper than {MAX_DEPTH} levels"
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def parse_yaml(text: str) -> Any:
    """The document in `text`, parsed safely (no aliases, bounded depth)."""
    loader = _ScenarioYamlLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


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
        if p.stat().st_size > MAX_SCENARIO_BYTES:
            raise ScenarioError(
                f"{path}: larger than {MAX_SCENARIO_BYTES >> 10} KiB; a scenario file is a few "
                "hundred bytes (sensor and waypoint lists go in a CSV file it names)"
            )
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        data = parse_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(f"{path}: not valid YAML{where}: {problem}") from None
    scenario = scenario_from_dict(data, source=str(path), source_dir=p.resolve().parent)
    check_point_files(scenario)
    return scenario


def dump_resolved(scenario: Scenario) -> str:
    """The scenario with every default filled in, as YAML."""
    return yaml.safe_dump(scenario.model_dump(mode="json"), sort_keys=False)
