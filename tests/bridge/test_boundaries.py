"""The bridge's dependency rules: no torch, no sitl, no policies; no globals that change."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(60)
ROOT = Path(__file__).resolve().parents[2]
MODULES = [p.stem for p in (ROOT / "autopilot_bridge").glob("*.py") if p.stem != "__init__"]


def test_importing_the_bridge_pulls_in_no_torch_sitl_or_policies() -> None:
    code = (
        "import sys\n"
        + "".join(f"import autopilot_bridge.{m}\n" for m in MODULES)
        + "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('torch', 'sitl', 'policies'))\n"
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
    for p in (ROOT / "autopilot_bridge").glob("*.py"):
        text = p.read_text()
        assert "os.environ" not in text and "getenv" not in text, p.name
