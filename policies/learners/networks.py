"""Q networks for I agents: one MLP per agent with its parameters stacked along a leading
agent dimension (evaluated with torch.vmap or with a plain loop over the agents, the same
numbers either way), or one MLP shared by every agent with a one-hot agent id appended to
its input.

Layers are initialised as torch.nn.Linear's default (uniform in +-1/sqrt(fan_in)).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch
from torch import nn


def _mlp(
    weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], x: torch.Tensor
) -> torch.Tensor:
    last = len(weights) - 1
    for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
        x = torch.addmm(b, x, w) if x.dim() == 2 else x @ w + b
        if k < last:
            x = torch.relu(x)
    return x


class AgentMLPs(nn.Module):
    """(A, N, in) -> (A, N, out): agent a's rows through agent a's network (or the shared one)."""

    def __init__(
        self,
        n_agents: int,
        in_features: int,
        hidden: Sequence[int],
        out_features: int,
        shared: bool,
        batching: str = "vmap",
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if batching not in ("vmap", "loop"):
            raise ValueError(f"batching must be 'vmap' or 'loop', got {batching!r}")
        self.n_agents = n_agents
        self.shared = shared
        self.batching = batching
        self.in_features = in_features
        self.out_features = out_features
        copies = 1 if shared else n_agents
        sizes = [in_features + (n_agents if shared else 0), *hidden, out_features]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(sizes):
            bound = 1.0 / math.sqrt(fan_in)
            w = torch.empty(copies, fan_in, fan_out).uniform_(-bound, bound, generator=generator)
            b = torch.empty(copies, fan_out).uniform_(-bound, bound, generator=generator)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a, n, _ = x.shape
        if a != self.n_agents:
            raise ValueError(
                f"expected {self.n_agents} agents, got input of shape {tuple(x.shape)}"
            )
        ws, bs = list(self.weights), list(self.biases)
        if self.shared:
            agent_id = torch.eye(a, dtype=x.dtype, device=x.device)[:, None, :].expand(a, n, a)
            flat = torch.cat([x, agent_id], dim=-1).reshape(a * n, -1)
            return _mlp([w[0] for w in ws], [b[0] for b in bs], flat).reshape(a, n, -1)
        if self.batching == "vmap":
            return torch.vmap(_mlp)(tuple(ws), tuple(bs), x)
        return torch.stack([_mlp([w[k] for w in ws], [b[k] for b in bs], x[k]) for k in range(a)])
