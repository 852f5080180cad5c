from __future__ import annotations

import sys

import pytest


@pytest.fixture(scope="session")
def uasnet_cmd() -> list[str]:
    """The installed CLI, run through this interpreter (no PATH assumptions)."""
    return [sys.executable, "-m", "uasnet"]
