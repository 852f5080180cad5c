"""Fixtures of the SITL tests (the harness itself: tests.harness.sitl)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from scenarios import Scenario
from sitl.fleet import Fleet
from tests.harness.sitl import RealtimeFleet, Sim


@pytest.fixture
def sim() -> Iterator[Sim]:
    s = Sim()
    try:
        yield s
    finally:
        s.close()


@pytest.fixture
def make_sim() -> Iterator[Callable[..., Sim]]:
    made: list[Sim] = []

    def factory(*args: Any, **kwargs: Any) -> Sim:
        s = Sim(*args, **kwargs)
        made.append(s)
        return s

    yield factory
    for s in made:
        s.close()


@pytest.fixture
def realtime() -> Iterator[Callable[..., RealtimeFleet]]:
    made: list[RealtimeFleet] = []

    def factory(
        scenario: Scenario,
        speedup: float = 1.0,
        on_tick: Callable[[Fleet], None] | None = None,
        **cfg: Any,
    ) -> RealtimeFleet:
        f = RealtimeFleet(scenario, speedup, on_tick, **cfg)
        made.append(f)
        return f

    yield factory
    for f in made:
        f.close()
