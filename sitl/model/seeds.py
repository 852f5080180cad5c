"""The one rule for random streams, used by both drivers (in-process evaluation and the
companion computers of a SITL mission).

- Episode e of a run with seed S is seeded by `episode_seeds(S, n)[e]`: child e of
  `SeedSequence(S)`. The world of that episode draws from `SeedSequence(episode_seed)`
  (sitl.model.world).
- A policy's random numbers for UAV k in that episode come from its own stream,
  `policy_stream(episode_seed, k)`: child k of `SeedSequence([episode_seed, POLICY_STREAM])`
  (a sequence of its own, apart from the world's). So `uasnet eval`, batched over worlds and
  UAVs, and the companion computer of UAV k in a mission with the same seed draw exactly
  the same numbers for UAV k, and an episode's decisions do not depend on which other
  episodes share its batch.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sitl.model.arrays import FloatArray, IntArray

POLICY_STREAM = 0x9E3779B9
"""Second entropy word of every policy stream, so policy and world streams never coincide."""


def episode_seeds(run_seed: int, episodes: int) -> list[int]:
    """Independent per-episode seeds derived from one run seed."""
    children = np.random.SeedSequence(run_seed).spawn(episodes)
    return [int(c.generate_state(1, np.uint32)[0]) for c in children]


def policy_stream(episode_seed: int, uav: int) -> np.random.SeedSequence:
    """The seed of UAV `uav`'s policy stream in the episode seeded `episode_seed`: what
    `SeedSequence([episode_seed, POLICY_STREAM]).spawn(uav + 1)[uav]` gives."""
    return np.random.SeedSequence([int(episode_seed), POLICY_STREAM], spawn_key=(int(uav),))


class PolicyRng:
    """A policy's random numbers, one stream per (world, UAV).

    Seeded with one episode seed per world (the policy's `reset` seeds). Every draw names the
    UAV of each element by an array of UAV indices of the observation's leading shape (its
    `uav_index`): element (b, ...) of a (B, ...) batch draws from world b's stream of that
    UAV when the rng has B seeds; with one seed every element is of that one world (a
    companion computer: leading shape (), its own UAV). Each element draws `suffix`-shaped.
    """

    def __init__(self, seeds: int | Sequence[int]) -> None:
        self.seeds = (
            [int(seeds)] if isinstance(seeds, int | np.integer) else [int(s) for s in seeds]
        )
        if not self.seeds:
            raise ValueError("PolicyRng needs at least one seed")
        self._streams: dict[tuple[int, int], np.random.Generator] = {}

    def stream(self, world: int, uav: int) -> np.random.Generator:
        key = (world, uav)
        gen = self._streams.get(key)
        if gen is None:
            gen = np.random.default_rng(policy_stream(self.seeds[world], uav))
            self._streams[key] = gen
        return gen

    def _draw(self, uav_index: Any, suffix: tuple[int, ...], fn: str, *args: float) -> Any:
        uavs = np.asarray(uav_index, dtype=np.int64)
        batched = len(self.seeds) > 1
        if batched and (uavs.ndim == 0 or uavs.shape[0] != len(self.seeds)):
            raise ValueError(
                f"a draw for leading shape {uavs.shape} from an rng seeded for "
                f"{len(self.seeds)} worlds: the first dimension must be the worlds"
            )
        out = [
            getattr(self.stream(idx[0] if batched else 0, int(uavs[idx])), fn)(*args, size=suffix)
            for idx in np.ndindex(uavs.shape)
        ]
        return np.asarray(out).reshape(uavs.shape + suffix)

    def random(self, uav_index: Any, suffix: tuple[int, ...] = ()) -> FloatArray:
        """Uniform in [0, 1), shaped uav_index.shape + suffix."""
        return np.asarray(self._draw(uav_index, suffix, "random"), dtype=np.float64)

    def uniform(
        self, low: float, high: float, uav_index: Any, suffix: tuple[int, ...] = ()
    ) -> FloatArray:
        return np.asarray(self._draw(uav_index, suffix, "uniform", low, high), dtype=np.float64)

    def integers(
        self, low: int, high: int, uav_index: Any, suffix: tuple[int, ...] = ()
    ) -> IntArray:
        """Integers in [low, high)."""
        return np.asarray(self._draw(uav_index, suffix, "integers", low, high), dtype=np.int64)
