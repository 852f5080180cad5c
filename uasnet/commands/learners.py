"""What `uasnet train` and `uasnet export` share: the learners, or one clear error when torch
(the `learn` extra) is not installed."""

from __future__ import annotations

from types import ModuleType

from scenarios.errors import UserError


def runs_module() -> ModuleType:
    try:
        from policies.learners import runs
    except ImportError as exc:
        raise UserError(
            f"the learners need torch and onnx ({exc.name} is missing): "
            "pip install -c constraints.txt -e '.[learn]'"
        ) from None
    return runs
