"""Read the YAML files users hand us (scenarios, experiment files, learner configs) safely.

A safe loader that also refuses aliases (`*name`: a billion-laughs file would expand without
bound) and nesting deeper than MAX_DEPTH, on a file of bounded size; every failure is a
UserError naming the file and what was wrong with it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from scenarios.errors import UserError

MAX_DEPTH = 32
"""Deepest nesting of mappings and lists a file may have (the scenario schema needs 4)."""


class _BoundedYamlLoader(yaml.SafeLoader):
    """yaml.SafeLoader without aliases and with a nesting limit."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.YAMLError(
                f"at line {event.start_mark.line + 1}: aliases (*{event.anchor}) are not "
                "allowed; write the value out"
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
    loader = _BoundedYamlLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def read_yaml_file(
    path: str | Path,
    what: str,
    max_bytes: int,
    error: type[UserError] = UserError,
    size_hint: str = "",
) -> Any:
    """The document in the `what` file (e.g. "scenario file") at `path`, parsed with parse_yaml.

    Raises `error` (a UserError) naming `path` when the file is missing, a folder, larger than
    `max_bytes` (`size_hint` follows the message), unreadable, not UTF-8 or not valid YAML.
    """
    p = Path(path)
    if p.is_dir():
        raise error(f"{path}: is a folder, expected a YAML {what}")
    if not p.exists():
        raise error(f"{path}: {what} not found")
    try:
        if p.stat().st_size > max_bytes:
            raise error(f"{path}: larger than {max_bytes >> 10} KiB{size_hint}")
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        return parse_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise error(f"{path}: not valid YAML{where}: {problem}") from None
