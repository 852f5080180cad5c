"""Where things are: the repository root and the shipped scenarios."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENARIO_DIR = ROOT / "scenarios"
SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
