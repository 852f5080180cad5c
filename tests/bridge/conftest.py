"""Fixtures of the bridge tests (the harness itself: tests.harness.bridge)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from tests.harness.bridge import LockstepSim, RealtimeSim


@pytest.fixture
def make_sim() -> Iterator[Callable[..., LockstepSim]]:
    made: list[LockstepSim] = []

    def factory(**kw: Any) -> LockstepSim:
        s = LockstepSim(**kw)
        made.append(s)
        return s

    yield factory
    for s in made:
        s.close()


@pytest.fixture
def sim(make_sim: Callable[..., LockstepSim]) -> LockstepSim:
    return make_sim()


@pytest.fixture
def realtime_sim() -> Iterator[RealtimeSim]:
    s = RealtimeSim()
    try:
        yield s
    finally:
        s.close()
