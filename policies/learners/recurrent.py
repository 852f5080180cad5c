"""The actor-critic network of MF-HPPO (thesis ch. 4) for I agents, with the weights of each
agent stacked along a leading agent dimension (or one copy shared with a one-hot agent id),
as policies.learners.networks does for the Q networks.

Per agent: features -> Linear(hidden) ReLU -> [LSTM(lstm_size)] -> three heads, each
Linear(hidden) ReLU -> out: the sensor logits (J + 1, "nobody" last), the mean of the
velocity (2, tanh) and the value (1). With `lstm_skip` the heads take the hidden layer's
output beside the LSTM's (a skip connection around the LSTM). With a `sensor_hidden` width
the sensor logits come instead from one scorer shared by all sensors
(policies.learners.networks.SensorQNets, a DeepSets layer over the sensors' uasnet-obs/1
blocks) fed with the body's output and the UAV's own features, as MADRL-SA's Q networks are
built. The LSTM is written out with matmuls (gates i, f, g, o as torch.nn.LSTM orders them),
so the same graph runs stacked over agents and exports to ONNX as plain operators.
"""

from __future__ import annotations

import torch
from torch import nn

from policies.learners.lstm_sequence import lstm_cell, lstm_sequence
from policies.learners.networks import AgentMLPs, SensorQNets, stacked_uniform
from policies.runtime.features import OWN_FEATURES, PER_SENSOR_FEATURES


class AgentLSTM(nn.Module):
    """One LSTM cell per agent: (A, N, in), state (A, N, H) x 2 -> new state."""

    def __init__(
        self,
        n_agents: int,
        in_features: int,
        size: int,
        shared: bool,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.size = size
        self.shared = shared
        copies = 1 if shared else n_agents
        fan_in = size  # torch.nn.LSTM's init: uniform in +-1/sqrt(hidden size)
        self.w = stacked_uniform(copies, fan_in, (in_features + size, 4 * size), generator)
        self.b = stacked_uniform(copies, fan_in, (4 * size,), generator)
        with torch.no_grad():  # forget gate bias 1: remember by default at the start
            self.b[:, size : 2 * size] += 1.0

    def forward(
        self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        h_new, c_new, *_ = lstm_cell(x, h, c, self.w, self.b)
        return h_new, c_new

    def unroll(self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """x (A, L, K, in) from the state (A, K, H) x 2: the output at every frame, (A, L, K, H),
        the same values as L calls of the cell, with a cheaper backward pass
        (policies.learners.lstm_sequence)."""
        return lstm_sequence(x, h, c, self.w, self.b)


class HybridActorCritic(nn.Module):
    """(A, N, F) features [+ LSTM state] -> sensor logits (A, N, J + 1), velocity mean
    (A, N, 2) in [-1, 1], value (A, N) [+ new state]."""

    def __init__(
        self,
        n_agents: int,
        in_features: int,
        n_choices: int,
        hidden: int,
        lstm_size: int,
        shared: bool,
        batching: str,
        generator: torch.Generator | None = None,
        sensor_hidden: int = 0,
        lstm_skip: bool = False,
    ) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.lstm_size = lstm_size
        self.encoder = AgentMLPs(n_agents, in_features, (), hidden, shared, batching, generator)
        self.lstm = AgentLSTM(n_agents, hidden, lstm_size, shared, generator) if lstm_size else None
        self.lstm_skip = bool(lstm_size and lstm_skip)
        body = lstm_size + hidden if self.lstm_skip else lstm_size or hidden

        def head(out: int) -> AgentMLPs:
            return AgentMLPs(n_agents, body, (hidden,), out, shared, batching, generator)

        self.sensor_head: nn.Module = (
            SensorQNets(
                n_agents, body + OWN_FEATURES, PER_SENSOR_FEATURES, n_choices - 1,
                (sensor_hidden, sensor_hidden), 1, shared, generator,
            )
            if sensor_hidden
            else head(n_choices)
        )  # fmt: skip
        self.per_sensor_actor = bool(sensor_hidden)
        self.velocity_head = head(2)
        self.value_head = head(1)

    def set_batching(self, batching: str) -> None:
        for m in (self.encoder, self.sensor_head, self.velocity_head, self.value_head):
            if isinstance(m, AgentMLPs):
                m.batching = batching

    def body(
        self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor] | None]:
        z = torch.relu(self.encoder(x))
        if self.lstm is None or state is None:
            return z, None
        h, c = self.lstm(z, *state)
        return (torch.cat([h, z], dim=-1) if self.lstm_skip else h), (h, c)

    def heads(
        self, z: torch.Tensor, x: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sensor logits, velocity mean and value from the body's output z and the features x."""
        sensor_in = torch.cat([z, x], dim=-1) if self.per_sensor_actor else z
        return (
            self.sensor_head(sensor_in),
            torch.tanh(self.velocity_head(z)),
            self.value_head(z)[..., 0],
        )

    def unroll(
        self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """A sequence (A, L, K, F) from `state` (A, K, H) x 2: the heads' outputs at every
        frame, (A, L, K, ...). The layers that do not recur run on all L x K rows at once;
        only the LSTM steps frame by frame."""
        a, length, k, f = x.shape
        rows = x.reshape(a, length * k, f)
        z = torch.relu(self.encoder(rows))
        if self.lstm is not None and state is not None:
            h = self.lstm.unroll(z.reshape(a, length, k, -1), *state).reshape(a, length * k, -1)
            z = torch.cat([h, z], dim=-1) if self.lstm_skip else h
        logits, mean, value = self.heads(z, rows)
        return (
            logits.reshape(a, length, k, -1),
            mean.reshape(a, length, k, 2),
            value.reshape(a, length, k),
        )

    def zero_state(self, n: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor] | None:
        if self.lstm is None:
            return None
        zeros = torch.zeros(self.n_agents, n, self.lstm_size, device=device)
        return zeros, zeros.clone()
