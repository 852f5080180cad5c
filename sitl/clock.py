"""Simulation clocks: real time x speed-up, or lockstep (time moves only when told to).

Everything in the SITL runs on *simulated* seconds read from one of these clocks,
so every timeout (COM_OF_LOSS_T, COM_DISARM_LAND, ...) scales with the speed-up
by construction. Wall time is only read through an injected source function.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """What the SITL needs from a clock."""

    def now(self) -> float:
        """Simulated seconds since the clock started."""
        ...

    def wall_delay_until(self, sim_t: float) -> float:
        """Wall seconds to wait until simulated time reaches sim_t (0 when it has, or lockstep)."""
        ...


class LockstepClock:
    """Time advances only through `advance` (deterministic tests, `serve --lockstep`)."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = float(start_s)

    def now(self) -> float:
        return self._t

    def advance(self, dt_s: float) -> float:
        if dt_s < 0:
            raise ValueError("a lockstep clock cannot go backwards")
        self._t += dt_s
        return self._t

    def wall_delay_until(self, sim_t: float) -> float:
        return 0.0


class ScaledClock:
    """Real time x speed-up (speedup 10: ten simulated seconds per wall second)."""

    def __init__(
        self,
        speedup: float = 1.0,
        source: Callable[[], float] = time.monotonic,
        start_s: float = 0.0,
    ) -> None:
        if not speedup > 0:
            raise ValueError(f"speed-up must be > 0, got {speedup}")
        self.speedup = float(speedup)
        self._source = source
        self._t0 = source()
        self._start = float(start_s)

    def now(self) -> float:
        return self._start + (self._source() - self._t0) * self.speedup

    def wall_delay_until(self, sim_t: float) -> float:
        return max(0.0, (sim_t - self.now()) / self.speedup)

    def slip(self, sim_s: float) -> None:
        """Let simulated time fall behind by sim_s for good (a host that could not keep up
        and will not catch up in a burst)."""
        self._start -= sim_s
