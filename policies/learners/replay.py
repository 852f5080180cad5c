"""The replay memory: a ring of world-frames, each row holding B worlds x A agents.

Costs are per agent (the team's cost, or each UAV's own share of it: the learner says).
Every agent samples its own minibatch (as if it had its own memory, thesis Algorithm 1), of
(row, world) pairs; transition t's next state is row t + 1 of the same world, or none when
row t ended the episode. n-step returns sum the costs of rows t .. t + m - 1, m = n or the
episode's end if sooner, and bootstrap from row t + m when the episode goes on.
Observations are stored as float16 (the features are bounded by 5; the rounding is below
0.003) to fit paper-scale memories, and sampled as float16: the learner widens them to
float32 in torch (exact, as numpy's widening is, and 20 x faster than numpy's at paper
scale); what the agents act on stays float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass
class Batch:
    obs: NDArray[np.float16]
    """(A, N, F)"""
    action: NDArray[np.int64]
    """(A, N, K) the raw actions"""
    returns: NDArray[np.float32]
    """(A, N) n-step discounted cost"""
    next_obs: NDArray[np.float16]
    next_mask: NDArray[np.bool_]
    """(A, N, J + 1) the sensor mask at the bootstrap state"""
    discount: NDArray[np.float32]
    """(A, N) gamma^m where the return bootstraps, 0 where the episode ended"""


class FrameReplay:
    def __init__(
        self,
        capacity_rows: int,
        num_worlds: int,
        n_agents: int,
        n_features: int,
        action_width: int,
        mask_width: int,
    ) -> None:
        if capacity_rows < 2:
            raise ValueError("the replay memory needs room for at least 2 frames")
        self.capacity = capacity_rows
        shape = (capacity_rows, num_worlds, n_agents)
        self.obs = np.zeros((*shape, n_features), dtype=np.float16)
        self.action = np.zeros((*shape, action_width), dtype=np.int64)
        self.mask = np.zeros((*shape, mask_width), dtype=bool)
        self.cost = np.zeros(shape, dtype=np.float32)
        self.done = np.zeros(capacity_rows, dtype=bool)
        self.written = 0

    @property
    def nbytes(self) -> int:
        """Bytes of the rows in use (what a checkpoint of the memory holds)."""
        used = min(self.written, self.capacity) / self.capacity
        arrays = (self.obs, self.action, self.mask, self.cost, self.done)
        return int(sum(a.nbytes for a in arrays) * used)

    def add(
        self,
        obs: NDArray[np.float32],
        action: NDArray[np.int64],
        cost: NDArray[np.float64],
        done: bool,
        mask: NDArray[np.bool_],
    ) -> None:
        r = self.written % self.capacity
        self.obs[r] = obs
        self.action[r] = action
        self.cost[r] = cost
        self.done[r] = done
        self.mask[r] = mask
        self.written += 1

    def sampleable(self, n_step: int) -> int:
        """How many rows have their whole n-step window (and its next state) stored."""
        oldest = max(0, self.written - self.capacity)
        return max(0, self.written - n_step - oldest)

    def sample(self, rng: np.random.Generator, batch: int, n_step: int, gamma: float) -> Batch:
        n_agents, n_worlds = self.obs.shape[2], self.obs.shape[1]
        oldest = max(0, self.written - self.capacity)
        count = self.sampleable(n_step)
        if count < 1:
            raise ValueError("not enough frames in the replay memory to sample from")
        t = oldest + rng.integers(0, count, size=(n_agents, batch))
        w = rng.integers(0, n_worlds, size=(n_agents, batch))
        agent = np.arange(n_agents)[:, None]
        returns = np.zeros((n_agents, batch), dtype=np.float64)
        alive = np.ones((n_agents, batch), dtype=bool)
        scale = 1.0
        for k in range(n_step):
            row = (t + k) % self.capacity
            returns += np.where(alive, scale * self.cost[row, w, agent], 0.0)
            alive &= ~self.done[row]
            scale *= gamma
        nxt = (t + n_step) % self.capacity
        # where the episode ended inside the window, the next state is irrelevant (discount 0)
        return Batch(
            obs=self.obs[t % self.capacity, w, agent],
            action=self.action[t % self.capacity, w, agent],
            returns=returns.astype(np.float32),
            next_obs=self.obs[nxt, w, agent],
            next_mask=self.mask[nxt, w, agent],
            discount=np.where(alive, scale, 0.0).astype(np.float32),
        )

    def state(self) -> dict[str, object]:
        """The stored rows, oldest first (for a checkpoint)."""
        n = min(self.written, self.capacity)
        order = (np.arange(self.written - n, self.written)) % self.capacity
        return {
            "written": self.written,
            "obs": self.obs[order],
            "action": self.action[order],
            "mask": self.mask[order],
            "cost": self.cost[order],
            "done": self.done[order],
        }

    def load_state(self, state: dict[str, object]) -> None:
        written = int(state["written"])  # type: ignore[call-overload]
        n = min(written, self.capacity)
        order = (np.arange(written - n, written)) % self.capacity
        for name in ("obs", "action", "mask", "cost", "done"):
            value = np.asarray(state[name])
            if value.shape[1:] != getattr(self, name).shape[1:] or value.shape[0] != n:
                raise ValueError(f"replay field {name} has shape {value.shape}")
            getattr(self, name)[order] = value
        self.written = written
