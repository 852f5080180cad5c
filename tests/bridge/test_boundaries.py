"""The bridge's dependency rules (DESIGN.md): it imports `policies.runtime` and nothing else
of ours — never `sitl` or the rest of `policies` directly, never torch — and has no
environment-variable switches."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(60)
ROOT = Path(__file__).resolve().parents[2]
SOURCES = sorted((ROOT / "autopilot_bridge").glob("*.py"))
MODULES = [p.stem for p in SOURCES if p.stem != "__init__"]
OURS = ("sitl", "policies", "scenarios", "autopilot_bridge")


def imported_modules(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.name)
def test_bridge_imports_only_policies_runtime_of_ours(path: Path) -> None:
    for name in imported_modules(path):
        top = name.split(".")[0]
        if top not in OURS or top == "autopilot_bridge":
            continue
        assert name == "policies.runtime" or name.startswith("policies.runtime."), (
            f"{path.name} imports {name}: the companion side may use policies.runtime only"
        )


def test_importing_the_bridge_pulls_in_no_torch_or_learners() -> None:
    code = (
        "import sys\n"
        + "".join(f"import autopilot_bridge.{m}\n" for m in MODULES)
        + "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'matplotlib')"
        " or (m.startswith('policies.') and not m.startswith(('policies.runtime',"
        " 'policies.heuristics'))))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=50,
        check=True,
    )
    assert out.stdout.strip() == ""


def test_no_environment_switches() -> None:
    for p in SOURCES:
        text = p.read_text()
        assert "os.environ" not in text and "getenv" not in text, p.name
