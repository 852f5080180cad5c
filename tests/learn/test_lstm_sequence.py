"""The LSTM sequence with its hand-written backward pass against autograd over the cell loop."""

from __future__ import annotations

import pytest
import torch

from policies.learners.lstm_sequence import lstm_cell, lstm_sequence
from policies.learners.recurrent import AgentLSTM


def cell_loop(
    x: torch.Tensor, h: torch.Tensor, c: torch.Tensor, w: torch.Tensor, b: torch.Tensor
) -> torch.Tensor:
    out = []
    for t in range(x.shape[1]):
        h, c, *_ = lstm_cell(x[:, t], h, c, w, b)
        out.append(h)
    return torch.stack(out, dim=1)


def random_case(agents: int, copies: int, dtype: torch.dtype, seed: int) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    length, k, n_in, size = 5, 3, 4, 6

    def rand(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=g, dtype=dtype).requires_grad_()

    return [
        rand(agents, length, k, n_in),
        rand(agents, k, size),
        rand(agents, k, size),
        rand(copies, n_in + size, 4 * size),
        rand(copies, 4 * size),
    ]


@pytest.mark.parametrize(("agents", "copies"), [(3, 3), (3, 1), (1, 1)])
def test_the_gradients_are_autograds_over_the_cell_loop(agents: int, copies: int) -> None:
    inputs = random_case(agents, copies, torch.float64, seed=agents + copies)
    weights = torch.randn(agents, 5, 3, 6, dtype=torch.float64)
    fused = torch.autograd.grad((lstm_sequence(*inputs) * weights).sum(), inputs)
    reference = torch.autograd.grad((cell_loop(*inputs) * weights).sum(), inputs)
    for name, got, want in zip(("x", "h0", "c0", "w", "b"), fused, reference, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-12, msg=name)


def test_gradcheck() -> None:
    assert torch.autograd.gradcheck(lstm_sequence, random_case(2, 2, torch.float64, seed=7))


def test_the_forward_pass_is_the_acting_cells() -> None:
    """The same values as the acting (and exported) cell stepped frame by frame, up to the
    rounding of the input's product formed for all frames at once instead of per frame."""
    lstm = AgentLSTM(4, 8, 16, shared=False, generator=torch.Generator().manual_seed(3))
    g = torch.Generator().manual_seed(4)
    x = torch.randn(4, 40, 2, 8, generator=g)
    h0, c0 = torch.randn(4, 2, 16, generator=g), torch.randn(4, 2, 16, generator=g)
    h, c, stepped = h0, c0, []
    for t in range(40):
        h, c = lstm(x[:, t], h, c)
        stepped.append(h)
    torch.testing.assert_close(
        lstm.unroll(x, h0, c0), torch.stack(stepped, dim=1), rtol=0, atol=1e-6
    )
