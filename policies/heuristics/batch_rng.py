"""Random numbers for policies that act on a batch of worlds: one generator per world,
so that an episode's decisions do not depend on which other episodes share its batch."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

POLICY_STREAM = 0x9E3779B9


class BatchRng:
    """Draws shaped (B, ...) come from B generators, one per leading index; draws of any
    other shape (a single UAV, no batch) come from the first one."""

    def __init__(self, seeds: int | Sequence[int]) -> None:
        seq = [seeds] if isinstance(seeds, int | np.integer) else list(seeds)
        # a stream of its own: the world's generators use SeedSequence(seed) itself
        self.gens = [
            np.random.default_rng(np.random.SeedSequence([int(s), POLICY_STREAM])) for s in seq
        ]

    def _draw(self, shape: tuple[int, ...], fn: str, *args: float) -> NDArray[Any]:
        if len(self.gens) > 1 and shape and shape[0] == len(self.gens):
            return np.stack([getattr(g, fn)(*args, size=shape[1:]) for g in self.gens])
        return getattr(self.gens[0], fn)(*args, size=shape)

    def random(self, shape: tuple[int, ...]) -> NDArray[np.float64]:
        return self._draw(shape, "random")

    def uniform(self, low: float, high: float, shape: tuple[int, ...]) -> NDArray[np.float64]:
        return self._draw(shape, "uniform", low, high)

    def integers(self, low: int, high: int, shape: tuple[int, ...]) -> NDArray[np.int64]:
        return self._draw(shape, "integers", low, high)
