"""The LSTM of MF-HPPO over a whole training sequence, with back-propagation through time
written out by hand.

Autograd over a frame-by-frame loop of stacked per-agent cells computes the weight gradient
once per frame, as an (A, in + H, 4H) product accumulated L times: for 20 UAVs with 256-wide
layers that is 40 passes over 42 MB, which made the LSTM's backward pass 90 % of an MF-HPPO
gradient step on the paper scenario. Here the backward loop carries only the state's
gradients; the weight and input gradients come from one batched product over all frames
afterwards. The forward pass forms the gates' part from the input (input_projection) for
all frames in one product and steps only the recurrent part (lstm_step): a step then reads
the recurrent half of the weights alone, 21 MB instead of 42 MB on the paper scenario. The
acting (and exported) cell `lstm_cell` is the same two functions on one frame, so a re-run
sequence reproduces the rollout's values up to the rounding of the product's row blocking
(within 1e-6; tests/learn/test_mf_hppo.py).
"""

from __future__ import annotations

from typing import Any

import torch


def lstm_cell(
    x: torch.Tensor, h: torch.Tensor, c: torch.Tensor, w: torch.Tensor, b: torch.Tensor
) -> tuple[torch.Tensor, ...]:
    """One step for every agent: x (A, N, in), h and c (A, N, H), w (C, in + H, 4H) and
    b (C, 4H) with C = A or 1 (shared). Returns h', c' and the gates i, f, g, o (after
    their activations), gates ordered as torch.nn.LSTM orders them."""
    return lstm_step(input_projection(x, w, b), h, c, w)


def input_projection(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The gates' part from the input, x (A, N, in) -> (A, N, 4H): x w_x + b. It does not
    depend on the state, so a sequence forms it for all its frames in one product."""
    n_in = x.shape[-1]
    return torch.matmul(x, w[:, :n_in, :]) + b[:, None, :]


def lstm_step(
    zx: torch.Tensor, h: torch.Tensor, c: torch.Tensor, w: torch.Tensor
) -> tuple[torch.Tensor, ...]:
    """One step from the input's part of the gates zx (A, N, 4H) (input_projection)."""
    size = h.shape[-1]
    z = zx + torch.matmul(h, w[:, w.shape[1] - size :, :])
    zi, zf, zg, zo = torch.split(z, size, dim=-1)
    i, f, g, o = torch.sigmoid(zi), torch.sigmoid(zf), torch.tanh(zg), torch.sigmoid(zo)
    c_new = f * c + i * g
    h_new = o * torch.tanh(c_new)
    return h_new, c_new, i, f, g, o


class _LstmSequence(torch.autograd.Function):
    """x (A, L, K, in), h0 and c0 (A, K, H), w, b -> the hidden state at every frame,
    (A, L, K, H)."""

    @staticmethod
    def forward(
        ctx: Any,
        x: torch.Tensor,
        h0: torch.Tensor,
        c0: torch.Tensor,
        w: torch.Tensor,
        b: torch.Tensor,
    ) -> torch.Tensor:
        a, length, k, n_in = x.shape
        zx = input_projection(x.reshape(a, length * k, n_in), w, b).reshape(a, length, k, -1)
        h, c = h0, c0
        states, cells, gates = [h0], [c0], []
        for t in range(length):
            h, c, i, f, g, o = lstm_step(zx[:, t], h, c, w)
            states.append(h)
            cells.append(c)
            gates.append(torch.stack([i, f, g, o]))
        ctx.save_for_backward(
            x, torch.stack(states[:-1], dim=1), torch.stack(cells, dim=1),
            torch.stack(gates, dim=2), w,
        )  # fmt: skip
        ctx.shared = b.shape[0] == 1 and x.shape[0] > 1
        return torch.stack(states[1:], dim=1)

    @staticmethod
    def backward(ctx: Any, grad_out: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, states, cells, gates, w = ctx.saved_tensors
        n_in = x.shape[-1]
        w_h_t = w[:, n_in:, :].transpose(-1, -2).contiguous()
        dh = torch.zeros_like(grad_out[:, 0])
        dc = torch.zeros_like(dh)
        dz_all = []
        for t in reversed(range(grad_out.shape[1])):
            i, f, g, o = gates[:, :, t].unbind(0)
            tanh_c = torch.tanh(cells[:, t + 1])
            dh = dh + grad_out[:, t]
            dc = dc + dh * o * (1 - tanh_c * tanh_c)
            dz = torch.cat(
                [
                    dc * g * i * (1 - i),
                    dc * cells[:, t] * f * (1 - f),
                    dc * i * (1 - g * g),
                    dh * tanh_c * o * (1 - o),
                ],
                dim=-1,
            )
            dz_all.append(dz)
            dc = dc * f
            dh = torch.matmul(dz, w_h_t)
        dz_seq = torch.stack(dz_all[::-1], dim=1)  # (A, L, K, 4H)
        a, length, k, four_h = dz_seq.shape
        dz_rows = dz_seq.reshape(a, length * k, four_h)
        d_x = torch.matmul(dz_rows, w[:, :n_in, :].transpose(-1, -2)).reshape(a, length, k, n_in)
        inputs = torch.cat([x, states], dim=-1).reshape(a, length * k, -1)
        d_w = torch.matmul(inputs.transpose(1, 2), dz_rows)
        d_b = dz_rows.sum(dim=1)
        if ctx.shared:
            d_w, d_b = d_w.sum(0, keepdim=True), d_b.sum(0, keepdim=True)
        return d_x, dh, dc, d_w, d_b


def lstm_sequence(
    x: torch.Tensor, h0: torch.Tensor, c0: torch.Tensor, w: torch.Tensor, b: torch.Tensor
) -> torch.Tensor:
    """The hidden state at every frame, (A, L, K, H), of the stacked cells (w, b) run over
    x (A, L, K, in) from the state (h0, c0), each (A, K, H); differentiable in all five."""
    out: torch.Tensor = _LstmSequence.apply(x, h0, c0, w, b)
    return out
