from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_DIR = ROOT / "scenarios"
SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


@pytest.fixture(scope="session")
def uasnet_cmd() -> list[str]:
    """The installed CLI, run through this interpreter (no PATH assumptions)."""
    return [sys.executable, "-m", "uasnet"]
