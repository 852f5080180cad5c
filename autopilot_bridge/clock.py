"""The clock every bridge wait runs on: real time by default, or a test's lockstep clock.

A clock tells the time (`now`, seconds, monotonic) and waits (`wait`): up to a
number of seconds, returning early when the given file descriptor becomes
readable. A lockstep clock advances a simulation inside `wait` instead of
sleeping, so the same bridge code runs deterministically against a
simulator that only moves when told to.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable


class Clock(Protocol):
    """What the bridge needs from a clock."""

    def now(self) -> float:
        """Seconds on a monotonic scale."""
        ...

    def wait(self, seconds: float, fileno: int | None = None) -> None:
        """Wait up to `seconds`; may return early once `fileno` is readable."""
        ...


@runtime_checkable
class HookedClock(Clock, Protocol):
    """A clock that runs hooks inside `wait`: `before_wait` ones before it yields,
    `after_wake` ones once woken (autopilot_bridge.lockstep.LockstepClock)."""

    before_wait: list[Callable[[], None]]
    after_wake: list[Callable[[], None]]


class MonotonicClock:
    """Real time: time.monotonic, and select() on the link's descriptor while waiting."""

    def __init__(self, source: Callable[[], float] = time.monotonic) -> None:
        self._source = source

    def now(self) -> float:
        return self._source()

    def wait(self, seconds: float, fileno: int | None = None) -> None:
        if seconds <= 0:
            return
        if fileno is None or fileno < 0:
            time.sleep(seconds)
            return
        try:
            select.select([fileno], [], [], seconds)
        except (OSError, ValueError):  # descriptor closed under us: just sleep
            time.sleep(seconds)


class ManualClock:
    """A clock that moves only when told to (unit tests of timing logic)."""

    def __init__(self, start_s: float = 0.0) -> None:
        self.t = float(start_s)

    def now(self) -> float:
        return self.t

    def wait(self, seconds: float, fileno: int | None = None) -> None:
        if seconds > 0:
            self.t += seconds

    def advance(self, seconds: float) -> float:
        if seconds < 0:
            raise ValueError("a manual clock cannot go backwards")
        self.t += seconds
        return self.t


class ScaledClock:
    """Real time times a speed-up (a SITL run at x10: ten clock seconds per wall second).

    Every bridge timeout is in clock seconds, so they all scale with the speed-up.
    """

    def __init__(self, speedup: float, source: Callable[[], float] = time.monotonic) -> None:
        if not speedup > 0:
            raise ValueError(f"speed-up must be > 0, got {speedup}")
        self.speedup = float(speedup)
        self._real = MonotonicClock(source)
        self._t0 = source()

    def now(self) -> float:
        return (self._real.now() - self._t0) * self.speedup

    def wait(self, seconds: float, fileno: int | None = None) -> None:
        self._real.wait(seconds / self.speedup, fileno)
