"""Q networks for I agents: one MLP per agent with its parameters stacked along a leading
agent dimension (evaluated with torch.vmap or with a plain loop over the agents, the same
numbers either way), or one MLP shared by every agent with a one-hot agent id appended to
its input.

Layers are initialised as torch.nn.Linear's default (uniform in +-1/sqrt(fan_in)).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from typing import Any

import torch
from torch import nn

MEAN_CHUNK_BYTES = 2**22
"""Where only the first layer's mean over the sensors is needed (the values of single rows),
SensorQNets forms it over chunks of inputs whose (A, inputs, J, h1) layer takes about this
many bytes, and keeps the mean only: the whole layer (10 x 100 x 100 x 64 floats in a
paper-scale DQN update, 26 MB) made each elementwise pass over it a trip to memory. With a
gradient, the backward pass forms each chunk's layer again (`sensor_mean`). Chunks of 0.5
to 4 MB were timed on this 2-core CPU (the first layer alone): without a gradient 4 MB was
the fastest (2.3 against 3.2-3.4 ms for the whole layer at two threads, 3.9 against 6.2-6.7
at one); with one, forward and backward, 2-4 MB (7.5-7.8 against 10.8 ms at two threads,
2026-12-25)."""


NARROW_PRODUCT_WIDTH = 16
"""SensorQNets' scorers ("nobody"'s, every sensor row's, the branching head's) with more than
one but fewer than this many outputs form their products with the weights padded with zero
columns to this width, and drop the extra outputs: this CPU's sgemm ran (100,000 x 64) @
(64 x 11), the additive head's scorer at paper scale, in 7.8-8.1 ms, and the same product
padded to 16 columns in 2.7-3.8 ms (2026-12-25, two threads; every width from 2 to 13 was
slower than 16). A single column (MF-HPPO's scorer) was fastest as it is, and widths above
16 gained nothing from padding."""


def _mlp(
    weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], x: torch.Tensor
) -> torch.Tensor:
    last = len(weights) - 1
    for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
        x = torch.addmm(b, x, w) if x.dim() == 2 else x @ w + b
        if k < last:
            x = torch.relu(x)
    return x


def stacked_uniform(
    copies: int, fan_in: int, shape: tuple[int, ...], generator: torch.Generator | None
) -> nn.Parameter:
    """`copies` stacked tensors of `shape`, uniform in +-1/sqrt(fan_in) (nn.Linear's init)."""
    bound = 1.0 / math.sqrt(fan_in)
    t = torch.empty(copies, *shape).uniform_(-bound, bound, generator=generator)
    return nn.Parameter(t)


class AgentMLPs(nn.Module):
    """(A, N, in) -> (A, N, out): agent a's rows through agent a's network (or the shared one);
    batching 'vmap' or 'loop' (training) or 'matmul' (the exported graph)."""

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
        if batching not in ("vmap", "loop", "matmul"):
            raise ValueError(f"batching must be 'vmap', 'loop' or 'matmul', got {batching!r}")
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
            self.weights.append(stacked_uniform(copies, fan_in, (fan_in, fan_out), generator))
            self.biases.append(stacked_uniform(copies, fan_in, (fan_out,), generator))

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
        if self.batching == "matmul":  # broadcast over the agent dimension (ONNX export)
            h = x
            for k, (w, b) in enumerate(zip(ws, bs, strict=True)):
                h = torch.matmul(h, w) + b[:, None, :]
                if k < len(ws) - 1:
                    h = torch.relu(h)
            return h
        return torch.stack([_mlp([w[k] for w in ws], [b[k] for b in bs], x[k]) for k in range(a)])


def _per_agent(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """(A, N, J, d) @ (A or 1, d, h) -> (A, N, J, h) as one (A, N * J, d) batched product, or
    one (A * N * J, d) product for a single shared weight (a broadcast over N would copy the
    weights N times, forward and backward)."""
    return _rows_product(_product_rows(x, w), w).reshape(*x.shape[:3], w.shape[-1])


def _product_rows(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """x (A, N, J, d) as the rows of _per_agent's product: (A * N * J, d) for a shared weight,
    else (A, N * J, d)."""
    a, n, j, d = x.shape
    return x.reshape(a * n * j, d) if w.shape[0] == 1 else x.reshape(a, n * j, d)


def _rows_product(rows: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    return rows @ w[0] if w.shape[0] == 1 else rows @ w


def _narrow_product(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """x @ w, with w's columns padded to NARROW_PRODUCT_WIDTH where it has fewer (and more
    than one)."""
    width = w.shape[-1]
    if not 1 < width < NARROW_PRODUCT_WIDTH:
        return x @ w
    return (x @ nn.functional.pad(w, (0, NARROW_PRODUCT_WIDTH - width)))[..., :width]


class _SensorLayer(torch.autograd.Function):
    """One layer of SensorQNets over every sensor row: h = relu(x w + add) with add (A, N, h)
    the row's term shared by its sensors, and m the mean of h over the sensors; x (A, N, J,
    d). The same values as autograd over `_per_agent`, the broadcast addition and relu, and
    the same gradients bit for bit, with the backward pass written out: the gradients that
    reach h from the next layer and from m are summed, and relu's mask applied, in one buffer
    of (A, N, J, h) instead of three (a third of a paper-scale MF-HPPO minibatch's time went
    into such elementwise passes over 41 MB). Where only one of h and m is used, the other's
    gradient is not formed (None) and takes no pass."""

    @staticmethod
    def forward(
        ctx: Any, x: torch.Tensor, w: torch.Tensor, add: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        ctx.set_materialize_grads(False)
        rows = _product_rows(x, w)
        h = _rows_product(rows, w).reshape(*x.shape[:3], w.shape[-1])
        h = h.add_(add[:, :, None]).relu_()
        ctx.save_for_backward(rows, w, h)
        ctx.x_shape = x.shape
        ctx.x_needs_grad = ctx.needs_input_grad[0]
        return h, h.sum(dim=2) * (1.0 / h.shape[2])

    @staticmethod
    def backward(
        ctx: Any, g_h: torch.Tensor | None, g_m: torch.Tensor | None
    ) -> tuple[torch.Tensor | None, ...]:
        rows, w, h = ctx.saved_tensors
        if g_h is None and g_m is None:
            return None, None, None
        if g_m is None:
            g_out = g_h
        else:
            g_mean = (g_m * (1.0 / h.shape[2]))[:, :, None].expand_as(h)
            g_out = g_mean if g_h is None else g_h + g_mean
        # relu's backward as autograd forms it: aten's threshold_backward, a tenth of the time
        # of masked_fill_ or where with a boolean mask of this size
        g = torch.ops.aten.threshold_backward(g_out, h, 0.0)
        g_add = g.sum(dim=2)
        g_rows = g.reshape(*rows.shape[:-1], g.shape[-1])
        g_x = None
        if w.shape[0] == 1:  # mm's backward
            g_w = rows.t().mm(g_rows)[None]
            if ctx.x_needs_grad:
                g_x = g_rows.mm(w[0].t()).reshape(ctx.x_shape)
        else:  # bmm's
            g_w = rows.transpose(1, 2).bmm(g_rows)
            if ctx.x_needs_grad:
                g_x = g_rows.bmm(w.transpose(1, 2)).reshape(ctx.x_shape)
        return g_x, g_w, g_add


def sensor_layer(
    x: torch.Tensor, w: torch.Tensor, add: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """relu(x w + add[:, :, None]) over every sensor row and its mean over the sensors: x
    (A, N, J, d), w (A or 1, d, h), add (A, N, h). Autograd's graph of these operations
    without a gradient to form (acting, export), the hand-written backward pass otherwise."""
    if torch.is_grad_enabled() and (w.requires_grad or add.requires_grad or x.requires_grad):
        h, m = _SensorLayer.apply(x, w, add)
        return h, m
    h = _per_agent(x, w).add_(add[:, :, None]).relu_()
    return h, h.sum(dim=2) * (1.0 / h.shape[2])


def _chunk_layer(
    x: torch.Tensor, w: torch.Tensor, add: torch.Tensor, start: int, step: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs start..start + step of sensor_layer's product before relu, x w + add, (A,
    step, J, h), and their product rows."""
    rows = _product_rows(x[:, start : start + step], w)
    pre = _rows_product(rows, w).reshape(x.shape[0], -1, x.shape[2], w.shape[-1])
    return pre.add_(add[:, start : start + step, None]), rows


def _chunked_mean(x: torch.Tensor, w: torch.Tensor, add: torch.Tensor, step: int) -> torch.Tensor:
    means = [
        _chunk_layer(x, w, add, s, step)[0].relu_().sum(dim=2) * (1.0 / x.shape[2])
        for s in range(0, x.shape[1], step)
    ]
    return torch.cat(means, dim=1) if means else add.new_zeros(add.shape[:2] + w.shape[-1:])


class _SensorMean(torch.autograd.Function):
    """sensor_layer's mean alone, formed over chunks of `step` inputs; the backward pass
    forms each chunk's layer again instead of keeping the whole one, so that its elementwise
    passes stay in cache."""

    @staticmethod
    def forward(
        ctx: Any, x: torch.Tensor, w: torch.Tensor, add: torch.Tensor, step: int
    ) -> torch.Tensor:
        ctx.save_for_backward(x, w, add)
        ctx.step = step
        return _chunked_mean(x, w, add, step)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx: Any, g_m: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, w, add = ctx.saved_tensors
        x_grad, w_grad, add_grad = ctx.needs_input_grad[:3]
        g_m = g_m * (1.0 / x.shape[2])
        g_w = torch.zeros_like(w) if w_grad else None
        g_add = torch.empty_like(add) if add_grad else None
        g_x = torch.empty_like(x) if x_grad else None
        for s in range(0, x.shape[1], ctx.step):
            pre, rows = _chunk_layer(x, w, add, s, ctx.step)
            g = torch.ops.aten.threshold_backward(
                g_m[:, s : s + ctx.step, None].expand_as(pre), pre, 0.0
            )
            g_rows = g.reshape(*rows.shape[:-1], g.shape[-1])
            if g_add is not None:
                g_add[:, s : s + ctx.step] = g.sum(dim=2)
            # out of place, so that torch's FlopCounterMode (compute_floor.py) sees the product
            if g_w is not None and w.shape[0] == 1:
                g_w[0] += rows.t() @ g_rows
            elif g_w is not None:
                g_w += rows.transpose(1, 2) @ g_rows
            if g_x is not None:
                chunk = g_x[:, s : s + ctx.step]
                chunk.copy_((g_rows @ w.transpose(1, 2)).reshape(chunk.shape))
        return g_x, g_w, g_add, None


def sensor_mean(x: torch.Tensor, w: torch.Tensor, add: torch.Tensor, step: int) -> torch.Tensor:
    """sensor_layer's mean over the sensors (A, N, h) alone, formed over chunks of `step`
    inputs and never keeping the whole layer; with a gradient to form, its backward pass
    forms each chunk's layer again. sensor_layer's mean to rounding (the products are formed
    chunk by chunk, and the gradient of w is summed over the chunks)."""
    if torch.is_grad_enabled() and (w.requires_grad or add.requires_grad or x.requires_grad):
        mean: torch.Tensor = _SensorMean.apply(x, w, add, step)
        return mean
    return _chunked_mean(x, w, add, step)


class SensorQNets(nn.Module):
    """Per-sensor Q networks for I agents, one weight set shared by every sensor: sensor j's
    row is scored from the UAV's own features and sensor j's own features (its uasnet-obs/1
    block entries), with a mean over all sensors' hidden units as context (a DeepSets layer);
    "nobody" is scored from that context alone. Out: (A, N, (J + 1) * M * L), the joint
    (sensor, modulation, speed) values in the flat head's order; or, with `branching` widths
    (M, L), the factored head's (A, N, (J + 1) + M + L): one value per sensor (and "nobody")
    plus modulation and speed values from the context; or, with `additive` widths (M, L), the
    flat head's layout with each row's values the sum Q(j) + Q(j, m) + Q(j, l) of 1 + M + L
    outputs of that row (a branching head inside each sensor's row, so the modulation and
    speed that pay can differ by sensor). Learning one scorer for all
    sensors instead of J separate output rows is what makes the sensor choice learnable from a
    few thousand episodes. Weights carry a leading agent dimension (or one copy and a one-hot
    UAV id) and every product broadcasts over it, so this also exports to ONNX as is."""

    def __init__(
        self,
        n_agents: int,
        own_features: int,
        per_sensor_features: int,
        n_sensors: int,
        hidden: Sequence[int],
        out_per_sensor: int,
        shared: bool,
        generator: torch.Generator | None = None,
        branching: tuple[int, int] | None = None,
        additive: tuple[int, int] | None = None,
    ) -> None:
        super().__init__()
        if len(hidden) != 2:
            raise ValueError("the per-sensor network has two hidden layers")
        if branching and additive:
            raise ValueError("a head is branching or additive, not both")
        if additive and additive[0] * additive[1] != out_per_sensor:
            raise ValueError(f"additive widths {additive} do not make {out_per_sensor} outputs")
        self.n_agents = n_agents
        self.shared = shared
        self.mean_chunk_bytes = MEAN_CHUNK_BYTES
        self.own = own_features
        self.per = per_sensor_features
        self.n_sensors = n_sensors
        self.branching = branching
        self.additive = additive
        self.out_per_sensor = 1 if branching else out_per_sensor
        # the scorer's outputs per row; _rows turns an additive row into its M * L values
        scorer_width = 1 if branching else (1 + sum(additive) if additive else out_per_sensor)
        copies = 1 if shared else n_agents
        h1, h2 = hidden
        own_in = own_features + (n_agents if shared else 0)

        def param(fan_in: int, *shape: int) -> nn.Parameter:
            return stacked_uniform(copies, fan_in, shape, generator)

        d_in = own_in + per_sensor_features
        self.w1, self.b1 = param(d_in, d_in, h1), param(d_in, h1)
        self.w2, self.u2, self.b2 = param(2 * h1, h1, h2), param(2 * h1, h1, h2), param(2 * h1, h2)
        self.w3, self.b3 = param(h2, h2, scorer_width), param(h2, scorer_width)
        self.wn, self.bn = param(h2, h2, scorer_width), param(h2, scorer_width)
        if branching:
            self.wb, self.bb = param(h2, h2, sum(branching)), param(h2, sum(branching))

    def _blocks(self, x: torch.Tensor) -> torch.Tensor:
        """(A, N, F) -> each sensor's own features (A, N, J, per). The blocks are observations
        wherever this network is used (in MF-HPPO's actor x also holds the LSTM's outputs),
        so no gradient is formed for them."""
        a, n, _ = x.shape
        blocks = x[..., self.own :].detach().reshape(a, n, self.per, self.n_sensors)
        return blocks.transpose(-1, -2)

    def _own_term(self, x: torch.Tensor) -> torch.Tensor:
        """(A, N, F) -> the first layer's product with the UAV's own features (and, shared,
        its id) plus its bias, (A, N, h1). It is the same for every sensor, so it is formed
        once per row and added to each sensor's product with its block."""
        a, n, _ = x.shape
        own = x[..., : self.own]
        if self.shared:
            agent_id = torch.eye(a, dtype=x.dtype, device=x.device)[:, None, :].expand(a, n, a)
            own = torch.cat([own, agent_id], dim=-1)
        return own @ self.w1[:, : own.shape[-1]] + self.b1[:, None]

    def _sensor_weights(self) -> torch.Tensor:
        """(copies, per, h1): the first layer's weights on a sensor's block."""
        return self.w1[:, self.w1.shape[1] - self.per :]

    def _first_layer(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(A, N, F) -> every sensor's first hidden layer (A, N, J, h1), the second layer's
        term shared by the row's sensors, from the first layer's mean (A, N, h2), and the
        first layer's own-features term (A, N, h1)."""
        own_term = self._own_term(x)
        h1, mean1 = sensor_layer(self._blocks(x), self._sensor_weights(), own_term)
        return h1, mean1 @ self.u2 + self.b2[:, None], own_term

    def _context(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """_first_layer's context and own-features term without keeping every sensor's first
        layer: what the values of single rows need (forward_at, row_scores with rows). The
        layer's mean is formed over chunks of the inputs (MEAN_CHUNK_BYTES, sensor_mean)."""
        own_term = self._own_term(x)
        w = self._sensor_weights()
        input_bytes = x.shape[0] * self.n_sensors * w.shape[-1] * x.element_size()
        step = max(1, self.mean_chunk_bytes // input_bytes)
        mean1 = sensor_mean(self._blocks(x), w, own_term, step)
        return mean1 @ self.u2 + self.b2[:, None], own_term

    def _per_copy(self, mask: torch.Tensor) -> Iterator[tuple[int, torch.Tensor]]:
        """Each weight copy k with the part of `mask` (A, N, ...) that its inputs hold: the
        whole mask for one shared copy, UAV k's part for per-UAV copies."""
        if self.shared:
            yield 0, mask
            return
        agent = torch.arange(mask.shape[0], device=mask.device)
        agent = agent.reshape(-1, *([1] * (mask.dim() - 1)))
        for k in range(self.w2.shape[0]):
            yield k, mask & (agent == k)

    def _nobody_values(
        self, blocks: torch.Tensor, own_term: torch.Tensor, context: torch.Tensor, k: int
    ) -> torch.Tensor:
        """The scorer's outputs for "nobody" (R, out) of R inputs of weight copy k, from their
        blocks (R, J, per), own-features terms and contexts (R, h): the mean of every sensor's
        second layer, so both layers of every sensor, for these inputs alone."""
        h1, _ = sensor_layer(blocks[None], self._sensor_weights()[k : k + 1], own_term[None])
        _, ctx2 = sensor_layer(h1, self.w2[k : k + 1], context[None])
        return _narrow_product(ctx2[0], self.wn[k]) + self.bn[k]

    def hidden(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(A, N, F) -> every sensor's second hidden layer (A, N, J, h2) and its mean over the
        sensors (A, N, h2)."""
        h1, context, _ = self._first_layer(x)
        return sensor_layer(h1, self.w2, context)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a, n, _ = x.shape
        j = self.n_sensors
        q, ctx2 = self._scores(x)
        if self.branching:
            q_rest = _narrow_product(ctx2, self.wb) + self.bb[:, None]  # (A, N, M + L)
            return torch.cat([q[..., 0], q_rest], dim=-1)
        return self._rows(q).reshape(a, n, (j + 1) * self.out_per_sensor)

    def row_scores(self, x: torch.Tensor, rows: torch.Tensor | None = None) -> torch.Tensor:
        """The scorer's outputs of every sensor's row and of "nobody" (A, N, J + 1, out): an
        additive row's 1 + M + L values before _rows sums them into M * L. With `rows`
        (A, N, J + 1) bool, only those rows are scored and the others hold +inf: a sensor's
        row needs its own second layer alone (beside every sensor's first, for the mean), so
        the second layer is formed for the rows asked for, and for every sensor only where
        "nobody" is asked for (its context is the mean of them all). The TD target's argmin
        asks for the choices the mask allows, a sixth of the sensors at paper scale. Where
        every input asks for "nobody" or most sensor rows are asked for, every sensor's
        second layer is formed anyway, so the whole output is formed and the other rows set
        to +inf."""
        j = self.n_sensors
        if rows is None:
            return self._scores(x)[0]
        if rows[..., j].all() or rows[..., :j].sum() * 2 > rows[..., :j].numel():
            return self._scores(x)[0].masked_fill(~rows[..., None], math.inf)
        a, n, _ = x.shape
        context, own_term = self._context(x)
        blocks = self._blocks(x)
        out = x.new_full((a, n, j + 1, self.w3.shape[-1]), math.inf)
        for k, mine in self._per_copy(rows):
            at = mine[..., :j].nonzero(as_tuple=True)
            if at[0].numel():
                inputs = at[0] * n + at[1]  # index_select: a tenth of own_term[at[:2]]'s time
                own = own_term.reshape(a * n, -1).index_select(0, inputs)
                h1 = torch.relu(blocks[at] @ self._sensor_weights()[k] + own)
                h2 = torch.relu(
                    h1 @ self.w2[k] + context.reshape(a * n, -1).index_select(0, inputs)
                )
                out.index_put_(at, _narrow_product(h2, self.w3[k]) + self.b3[k])
            nobody = mine[..., j].nonzero(as_tuple=True)
            if nobody[0].numel():
                values = self._nobody_values(blocks[nobody], own_term[nobody], context[nobody], k)
                out.index_put_((*nobody, torch.full_like(nobody[0], j)), values)
        return out

    def _scores(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h2, ctx2 = self.hidden(x)
        rows = _product_rows(h2, self.w3)
        q_sensor = _narrow_product(rows, self.w3[0] if self.w3.shape[0] == 1 else self.w3)
        q_sensor = q_sensor.reshape(*h2.shape[:3], -1) + self.b3[:, None, None]  # (A, N, J, out)
        q_nobody = _narrow_product(ctx2, self.wn) + self.bn[:, None]  # (A, N, out)
        return torch.cat([q_sensor, q_nobody[:, :, None, :]], dim=2), ctx2

    def _rows(self, q: torch.Tensor) -> torch.Tensor:
        """(..., out) the scorer's outputs of a row -> (..., M * L) its flat-layout values."""
        if not self.additive:
            return q
        m, ls = self.additive
        joint = q[..., :1, None] + q[..., 1 : 1 + m, None] + q[..., None, 1 + m :]
        return joint.reshape(*q.shape[:-1], m * ls)

    def forward_at(self, x: torch.Tensor, sensor: torch.Tensor) -> torch.Tensor:
        """The flat layout's values (flat or additive head) of one sensor row per input,
        (A, N, M * L): `sensor` (A, N) in 0..J (J: "nobody"). The same numbers as forward's
        (to rounding), without the parts of the network that they do not depend on: what the
        TD loss needs of the taken action and of the target. A sensor's value needs every
        sensor's first layer (through its mean) but only its own row of the second, the wide
        one; only a "nobody" value needs the second layer of every sensor (its mean), and it
        is formed for those inputs alone."""
        if self.branching:
            raise ValueError("forward_at is for the flat head")
        a, n, _ = x.shape
        j = self.n_sensors
        context, own_term = self._context(x)
        # the chosen sensor's first layer again, from its own block, so that no gradient of
        # the whole first layer is formed for it
        blocks = self._blocks(x)
        index = sensor.clamp(max=j - 1)[:, :, None, None].expand(a, n, 1, self.per)
        chosen_block = torch.gather(blocks, 2, index)[:, :, 0]  # (A, N, per)
        chosen1 = torch.relu(chosen_block @ self._sensor_weights() + own_term)  # (A, N, h1)
        chosen2 = torch.relu(chosen1 @ self.w2 + context)  # (A, N, h2)
        q = (_narrow_product(chosen2, self.w3) + self.b3[:, None]).reshape(a * n, -1)
        for k, rows in self._per_copy(sensor == j):
            at = rows.nonzero(as_tuple=True)
            if at[0].numel() == 0:
                continue
            values = self._nobody_values(blocks[at], own_term[at], context[at], k)
            q = q.index_put((at[0] * n + at[1],), values)
        return self._rows(q.reshape(a, n, -1))
