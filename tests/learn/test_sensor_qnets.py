"""The per-sensor network against its definition written out plainly, and the one-row values
that the DQN update takes against the full output."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from policies.learners import networks
from policies.learners.dqn import PRESETS, DqnConfig, DqnLearner
from policies.learners.networks import SensorQNets, _per_agent, sensor_layer, sensor_mean
from scenarios.loader import load_scenario
from tests.harness.paths import ROOT

OWN, PER, J = 4, 3, 6


def plain_forward(net: SensorQNets, x: torch.Tensor) -> torch.Tensor:
    """Every sensor's row [own features, agent id, its block] through the layers, with the
    means over the sensors as context: the network's definition, without its shortcuts."""
    a, n, _ = x.shape
    own = x[..., :OWN]
    if net.shared:
        own = torch.cat([own, torch.eye(a, dtype=x.dtype)[:, None, :].expand(a, n, a)], dim=-1)
    blocks = x[..., OWN:].reshape(a, n, PER, J).transpose(-1, -2)
    rows = torch.cat([own[:, :, None, :].expand(a, n, J, own.shape[-1]), blocks], dim=-1)

    def w(p: torch.Tensor) -> torch.Tensor:  # one copy per agent
        return p.expand(a, *p.shape[1:])[:, None, None]

    def b(p: torch.Tensor) -> torch.Tensor:
        return p.expand(a, *p.shape[1:])[:, None, None, None, :]

    h1 = torch.relu((rows[..., None, :] @ w(net.w1))[..., 0, :] + b(net.b1)[..., 0, :])
    ctx1 = h1.mean(dim=2, keepdim=True)
    h2 = torch.relu(
        (h1[..., None, :] @ w(net.w2))[..., 0, :]
        + (ctx1[..., None, :] @ w(net.u2))[..., 0, :]
        + b(net.b2)[..., 0, :]
    )
    q_sensor = (h2[..., None, :] @ w(net.w3))[..., 0, :] + b(net.b3)[..., 0, :]
    ctx2 = h2.mean(dim=2, keepdim=True)
    q_nobody = (ctx2[..., None, :] @ w(net.wn))[..., 0, :] + b(net.bn)[..., 0, :]
    q = torch.cat([q_sensor, q_nobody], dim=2)
    if net.branching:
        q_rest = (ctx2[..., None, :] @ w(net.wb))[..., 0, :] + b(net.bb)[..., 0, :]
        return torch.cat([q[..., 0], q_rest[:, :, 0]], dim=-1)
    if net.additive:  # each row's Q(j) + Q(j, m) + Q(j, l), m major
        m, ls = net.additive
        joint = torch.stack(
            [
                q[..., 0] + q[..., 1 + mi] + q[..., 1 + m + li]
                for mi in range(m)
                for li in range(ls)
            ],
            dim=-1,
        )
        return joint.reshape(a, n, -1)
    return q.reshape(a, n, -1)


def make_net(
    shared: bool,
    branching: tuple[int, int] | None,
    out: int = 6,
    additive: tuple[int, int] | None = None,
) -> SensorQNets:
    generator = torch.Generator().manual_seed(1)
    net = SensorQNets(3, OWN, PER, J, (7, 5), out, shared, generator, branching, additive)
    return net.double()


def inputs(seed: int, n: int = 4) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(3, n, OWN + PER * J, generator=g, dtype=torch.float64)


@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("head", ["flat", "branching", "additive"])
def test_the_network_computes_its_definition(shared: bool, head: str) -> None:
    net = make_net(
        shared,
        (2, 3) if head == "branching" else None,
        additive=(2, 3) if head == "additive" else None,
    )
    x = inputs(2)
    torch.testing.assert_close(net(x), plain_forward(net, x), rtol=1e-12, atol=1e-12)
    grads = torch.autograd.grad(net(x).square().sum(), list(net.parameters()))
    plain = torch.autograd.grad(plain_forward(net, x).square().sum(), list(net.parameters()))
    for got, want in zip(grads, plain, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("additive", [None, (3, 2)])
def test_one_rows_values_and_gradients_are_the_full_outputs(
    shared: bool, additive: tuple[int, int] | None
) -> None:
    net = make_net(shared, None, additive=additive)
    x = inputs(3, n=8)
    sensor = torch.tensor([[0, 6, 5, 2, 6, 1, 3, 4]] * 3)  # 6 = J: "nobody"
    full = net(x).reshape(3, 8, J + 1, 6)
    want = torch.gather(full, 2, sensor[:, :, None, None].expand(3, 8, 1, 6))[:, :, 0]
    got = net.forward_at(x, sensor)
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)
    weights = torch.linspace(-1, 1, 6, dtype=torch.float64)
    g_got = torch.autograd.grad((got * weights).sum(), list(net.parameters()))
    g_want = torch.autograd.grad((want * weights).sum(), list(net.parameters()))
    for a, b in zip(g_got, g_want, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)


def test_a_branching_network_has_no_one_row_values() -> None:
    with pytest.raises(ValueError, match="flat head"):
        make_net(True, (2, 3)).forward_at(inputs(4), torch.zeros(3, 4, dtype=torch.int64))


def test_additive_widths_must_make_the_rows_outputs() -> None:
    with pytest.raises(ValueError, match=r"additive widths \(2, 2\) do not make 6 outputs"):
        make_net(True, None, additive=(2, 2))
    with pytest.raises(ValueError, match="branching or additive, not both"):
        make_net(True, (2, 3), additive=(2, 3))


def test_an_additive_rows_best_modulation_and_speed_differ_by_sensor() -> None:
    """What the branching head cannot express: each sensor's row has its own best
    (modulation, speed), and the row's values are additive in the two."""
    net = make_net(True, None, additive=(3, 2))
    with torch.no_grad():
        net.w3.normal_(generator=torch.Generator().manual_seed(7))
    q = net(inputs(5, n=6)).reshape(3, 6, J + 1, 3, 2)
    torch.testing.assert_close(
        q[..., 1:, 1:] - q[..., 1:, :1] - q[..., :1, 1:] + q[..., :1, :1],
        torch.zeros_like(q[..., 1:, 1:]),
        rtol=0,
        atol=1e-12,
    )
    best = q.reshape(3, 6, J + 1, 6).argmin(dim=-1)
    assert len(torch.unique(best[:, :, :J])) > 1


@pytest.mark.parametrize(("algo", "head"), [("madrl_sa", "flat"), ("drl_sa", "flat"),
                                           ("madrl_sa", "additive"),
                                           ("drl_sa", "additive")])  # fmt: skip
def test_the_update_takes_the_values_that_the_full_output_gives(algo: str, head: str) -> None:
    scenario = load_scenario(ROOT / "scenarios" / "demo.yaml")
    config = DqnConfig(**{**PRESETS[algo], "head": head})  # forward_at is the flat layout's
    agent = DqnLearner(scenario, config, seed=0, device="cpu")
    rng = np.random.default_rng(5)
    a, n, j = agent.n_agents, 16, agent.n_sensors
    x = torch.as_tensor(rng.uniform(-1, 1, (a, n, agent.n_features)), dtype=torch.float32)
    action = torch.as_tensor(
        np.stack(
            [rng.integers(0, j + 1, (a, n)), rng.integers(0, agent.heads[1], (a, n)),
             rng.integers(0, agent.heads[2], (a, n))],
            axis=-1,
        )
    )  # fmt: skip
    mask = rng.random((a, n, j + 1)) < 0.5
    mask[..., j] = True
    penalty = agent._sensor_penalty(mask)
    with torch.no_grad():
        want = agent.taken_values(agent.joint_values(agent.q, x, penalty), action)
        got = agent.values_at(agent.q, x, action, penalty)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("head", ["additive", "flat"])
def test_the_targets_greedy_actions_are_the_argmin_of_the_joint_values(head: str) -> None:
    """The double-DQN target's argmin, which for the additive head is formed row by row
    without the (J + 1) x M x L values, is the argmin of those values."""
    scenario = load_scenario(ROOT / "scenarios" / "demo.yaml")
    agent = DqnLearner(scenario, DqnConfig(**{**PRESETS["madrl_sa"], "head": head}), 0, "cpu")
    rng = np.random.default_rng(8)
    a, n, j = agent.n_agents, 64, agent.n_sensors
    x = torch.as_tensor(rng.uniform(-1, 1, (a, n, agent.n_features)), dtype=torch.float32)
    mask = rng.random((a, n, j + 1)) < 0.3
    mask[..., j] = True
    mask[0, :5, :j] = False  # no sensor in range: "nobody" is the only choice allowed
    with torch.no_grad():
        for penalty in (agent._sensor_penalty(mask), None):
            want = agent.greedy_from_values(agent.joint_values(agent.q, x, penalty))
            got = agent.greedy_actions(agent.q, x, penalty)
            assert torch.equal(got, want)
            assert len(torch.unique(got[..., 1])) > 1 and len(torch.unique(got[..., 2])) > 1
            if penalty is not None:
                assert torch.all(got[0, :5, 0] == j) and torch.all(got[1:, :, 0] < j)


@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("asked", ["some", "every nobody", "most", "all"])
def test_the_rows_asked_for_are_scored_as_the_full_output_and_the_others_are_inf(
    shared: bool, asked: str
) -> None:
    """row_scores with `rows` gives the full output's numbers on those rows (float64; shared
    and per-UAV weights; inputs where "nobody" is asked for, alone or with sensors; an input
    and a UAV with nothing asked for) and +inf on every other row, whether it forms the
    rows asked for alone or (every input asking for "nobody", or most rows asked for) the
    whole output."""
    net = make_net(shared, None, additive=(3, 2))
    x = inputs(3, n=6)
    share = 0.8 if asked in ("most", "all") else 0.4
    rows = torch.as_tensor(np.random.default_rng(2).random((3, 6, J + 1)) < share)
    rows[0, 1] = False
    rows[0, 1, J] = True  # "nobody" alone
    rows[2, 3, J] = True
    rows[1, 2] = False  # nothing asked for
    if asked == "some":
        rows[1] = False  # nothing asked of one UAV
    elif asked == "every nobody":
        rows[..., J] = True
    elif asked == "all":
        rows[...] = True
    assert rows[..., J].sum() >= 2 and (rows[..., :J].any(-1) & rows[..., J]).any()
    with torch.no_grad():
        full = net.row_scores(x)
        part = net.row_scores(x, rows)
    torch.testing.assert_close(part[rows], full[rows], rtol=1e-12, atol=1e-12)
    assert torch.all(torch.isinf(part[~rows]) & (part[~rows] > 0))


def count_calls(monkeypatch: pytest.MonkeyPatch, module: object, name: str) -> list[int]:
    """Count the calls of module.name from now on (one entry per call)."""
    calls: list[int] = []
    function = getattr(module, name)

    def counted(*args: object) -> object:
        calls.append(1)
        return function(*args)

    monkeypatch.setattr(module, name, counted)
    return calls


@pytest.mark.parametrize("shared", [True, False])
def test_the_first_layers_mean_over_chunks_of_inputs_is_the_whole_layers(
    shared: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first layer's mean is formed over chunks of the inputs: the one-row values and the
    scored rows are the same (float64) with chunks of one, two or three inputs as with one
    chunk of all seven, and so are the loss gradients of every weight through forward_at
    (the backward pass forms each chunk's layer again; the next test holds the chunked
    gradients to autograd's through the whole layer); the chunking is in use at a
    paper-scale DQN update's sizes."""
    net = make_net(shared, None, additive=(3, 2))
    x = inputs(4, n=7)
    sensor = torch.as_tensor(np.random.default_rng(3).integers(0, J + 1, (3, 7)))
    rows = torch.as_tensor(np.random.default_rng(4).random((3, 7, J + 1)) < 0.3)
    rows[1, 2, J] = True
    weight = torch.randn(3, 7, 6, generator=torch.Generator().manual_seed(5), dtype=x.dtype)

    def gradients() -> list[torch.Tensor]:
        net.zero_grad()
        (net.forward_at(x, sensor) * weight).sum().backward()
        return [p.grad.clone() for p in net.parameters() if p.grad is not None]

    layer_bytes = 3 * J * 7 * 8  # one input's (A, 1, J, h1) float64 layer
    net.mean_chunk_bytes = 7 * layer_bytes
    whole_grads = gradients()
    with torch.no_grad():
        whole = net.forward_at(x, sensor), net.row_scores(x, rows)
    for per_chunk in (1, 2, 3):
        net.mean_chunk_bytes = per_chunk * layer_bytes
        for got, want in zip(gradients(), whole_grads, strict=True):
            torch.testing.assert_close(got, want, rtol=0, atol=1e-12)
        with torch.no_grad():
            torch.testing.assert_close(net.forward_at(x, sensor), whole[0], rtol=0, atol=1e-12)
            torch.testing.assert_close(net.row_scores(x, rows), whole[1], rtol=0, atol=1e-12)
        for grad in (False, True):
            calls = count_calls(monkeypatch, networks, "_chunk_layer")
            with torch.set_grad_enabled(grad):
                context, _ = net._context(x)
            if grad:
                context.sum().backward()
            monkeypatch.undo()
            # one layer per chunk, and each again in the backward pass
            assert len(calls) == (1 + grad) * -(-7 // per_chunk)
    paper_input_bytes = 10 * 100 * 64 * 4  # 10 UAVs, 100 sensors, 64 units, float32
    assert networks.MEAN_CHUNK_BYTES // paper_input_bytes < 100  # of the 100 transitions


@pytest.mark.parametrize("copies", [5, 1])
@pytest.mark.parametrize("x_grad", [False, True])
@pytest.mark.parametrize("step", [1, 3, 7])
def test_the_chunked_mean_is_the_layers_mean_and_its_gradients(
    copies: int, x_grad: bool, step: int
) -> None:
    """sensor_mean: sensor_layer's mean, the same numbers, and gradients (float64) equal to
    autograd's through the whole layer to rounding: the gradient of w is summed chunk by
    chunk."""
    g = torch.Generator().manual_seed(copies + 2 * x_grad + 4 * step)
    a, n, j, d, h = 5, 7, 30, 9, 16
    x0 = torch.randn(a, n, j, d, generator=g, dtype=torch.float64)
    w0 = torch.randn(copies, d, h, generator=g, dtype=torch.float64)
    add0 = torch.randn(a, n, h, generator=g, dtype=torch.float64)
    weight = torch.randn(a, n, h, generator=g, dtype=torch.float64)
    grads = []
    for mean in (lambda *t: sensor_mean(*t, step), lambda *t: autograd_sensor_layer(*t)[1]):
        x, w, add = (t.clone().requires_grad_(t is not x0 or x_grad) for t in (x0, w0, add0))
        with FlopCounterMode(display=False) as counter:
            out = mean(x, w, add)
            (out * weight).sum().backward()
        grads.append([out.detach(), w.grad, add.grad, x.grad])
        if len(grads) == 1:  # the product forward, again in the backward pass, w's gradient's
            products = (3 + x_grad) * 2 * a * n * j * d * h  # and x's
            assert counter.get_total_flops() == products
    for name, got, want in zip(("mean", "w", "add", "x"), *grads, strict=True):
        if want is None:
            assert got is None, name
        else:
            torch.testing.assert_close(got, want, rtol=0, atol=1e-12, msg=name)
    with torch.no_grad():
        plain = sensor_layer(x0, w0, add0)[1]
        torch.testing.assert_close(sensor_mean(x0, w0, add0, step), plain, rtol=0, atol=1e-12)
        assert sensor_mean(x0[:, :0], w0, add0[:, :0], step).shape == (a, 0, h)
    w = w0.clone().requires_grad_()  # a gradient for w alone
    (sensor_mean(x0, w, add0, step) * weight).sum().backward()
    torch.testing.assert_close(w.grad, grads[1][1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("width", [1, 2, 11, 16, 20])
def test_a_narrow_product_is_the_product(width: int) -> None:
    """Padded to NARROW_PRODUCT_WIDTH columns or not, the same numbers and gradients (float64)
    in the shape of x @ w, for one weight copy and for a batch of them."""
    g = torch.Generator().manual_seed(width)
    for w_shape, x_shape in (((9, width), (4, 7, 9)), ((3, 9, width), (3, 7, 9))):
        w = torch.randn(w_shape, generator=g, dtype=torch.float64, requires_grad=True)
        x = torch.randn(x_shape, generator=g, dtype=torch.float64, requires_grad=True)
        weight = torch.randn(*x_shape[:-1], width, generator=g, dtype=torch.float64)
        grads = []
        for product in (networks._narrow_product, torch.matmul):
            out = product(x, w)
            assert out.shape == (*x_shape[:-1], width)
            (out * weight).sum().backward()
            grads.append((out.detach(), x.grad, w.grad))
            x.grad = w.grad = None
        for got, want in zip(*grads, strict=True):
            torch.testing.assert_close(got, want, rtol=0, atol=1e-12)


def matmul_flops(step: Callable[[], object]) -> int:
    with FlopCounterMode(display=False) as counter:
        step()
    return int(counter.get_total_flops())


@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("additive", [None, (3, 2)])
def test_the_products_with_the_own_features_and_the_unused_rows_are_skipped(
    shared: bool, additive: tuple[int, int] | None
) -> None:
    """The speed-up without a clock: the matrix-product FLOPs are those of the first layer's
    own-features product formed once per input (not once per sensor), and forward_at forms
    the second layer and the scorer of the chosen sensor's row alone (and its first layer a
    second time, so that no gradient of every sensor's first layer is formed for it), and
    the second layer of every sensor only for the inputs valued at "nobody"; row_scores with
    `rows` likewise for the rows asked for (benchmarks/compute_floor.py counts the same
    way). The scorers' products are formed at NARROW_PRODUCT_WIDTH outputs."""
    net = make_net(shared, None, additive=additive)
    a, n, (h1, h2) = 3, 4, (7, 5)
    own_in = OWN + (a if shared else 0)
    width = 1 + sum(additive) if additive else 6
    assert 1 < width < networks.NARROW_PRODUCT_WIDTH
    scorer = networks.NARROW_PRODUCT_WIDTH  # the width its products are formed at
    x = inputs(6, n=n)
    first = 2 * a * n * ((own_in + J * PER) * h1 + h1 * h2)  # with the context product
    hidden = first + 2 * a * n * J * h1 * h2
    with torch.no_grad():
        assert matmul_flops(lambda: net(x)) == hidden + 2 * a * n * (J + 1) * h2 * scorer
        sensor = torch.zeros(a, n, dtype=torch.int64)
        one_row = first + 2 * a * n * (PER * h1 + h1 * h2 + h2 * scorer)  # its first layer again
        assert matmul_flops(lambda: net.forward_at(x, sensor)) == one_row
        sensor[0, 1] = sensor[2, 3] = J  # two inputs valued at "nobody": both layers again
        nobody = 2 * (2 * J * (PER * h1 + h1 * h2) + 2 * h2 * scorer)
        assert matmul_flops(lambda: net.forward_at(x, sensor)) == one_row + nobody
        if additive:  # the target's argmin: the three layers of the rows asked for
            rows = torch.zeros(a, n, J + 1, dtype=torch.bool)
            rows[..., :2] = True  # two sensors of every input
            rows[1, 0, J] = True  # and "nobody" of one
            asked = 2 * a * n * 2 * (PER * h1 + h1 * h2 + h2 * scorer) + nobody // 2
            assert matmul_flops(lambda: net.row_scores(x, rows)) == first + asked


def autograd_sensor_layer(
    x: torch.Tensor, w: torch.Tensor, add: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """What `sensor_layer` replaces: autograd over the product, the addition and relu."""
    h = torch.relu(_per_agent(x, w) + add[:, :, None])
    return h, h.sum(dim=2) * (1.0 / h.shape[2])


@pytest.mark.parametrize("copies", [5, 1])
@pytest.mark.parametrize("x_grad", [False, True])
@pytest.mark.parametrize("used", ["both", "h", "m"])
def test_the_hand_written_layer_is_autograds_bit_for_bit(
    copies: int, x_grad: bool, used: str
) -> None:
    """Both outputs in the loss, or one (forward_at uses only the mean of a "nobody" input's
    second layer): the gradients that reach the other are then not formed."""
    g = torch.Generator().manual_seed(copies + 2 * x_grad)
    a, n, j, d, h = 5, 7, 30, 9, 16
    x0 = torch.randn(a, n, j, d, generator=g)
    w0 = torch.randn(copies, d, h, generator=g)
    add0 = torch.randn(a, n, h, generator=g)
    weight_h, weight_m = torch.randn(a, n, j, h, generator=g), torch.randn(a, n, h, generator=g)
    grads = []
    for layer in (sensor_layer, autograd_sensor_layer):
        x, w, add = (t.clone().requires_grad_(t is not x0 or x_grad) for t in (x0, w0, add0))
        out_h, out_m = layer(x, w, add)
        loss_h, loss_m = (out_h * weight_h).sum(), (out_m * weight_m).sum()
        {"both": loss_h + loss_m, "h": loss_h, "m": loss_m}[used].backward()
        grads.append([out_h.detach(), out_m.detach(), w.grad, add.grad, x.grad])
    for name, got, want in zip(("h", "m", "w", "add", "x"), *grads, strict=True):
        if want is None:
            assert got is None, name
        else:
            assert torch.equal(got, want), name
    with torch.no_grad():  # acting: the plain operations, the same values
        h_plain, m_plain = sensor_layer(x0, w0, add0)
    assert torch.equal(h_plain, grads[0][0]) and torch.equal(m_plain, grads[0][1])


def test_the_mf_hppo_actor_gradients_are_autograds_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The whole per-sensor actor (non-shared, MF-HPPO's shape) with and without the
    hand-written layer: the same loss gradient for every weight."""
    net = SensorQNets(3, OWN, PER, J, (8, 8), 1, False, torch.Generator().manual_seed(5))
    x = torch.randn(3, 11, OWN + PER * J, generator=torch.Generator().manual_seed(6))
    x.requires_grad_()
    grads = []
    for layer in (sensor_layer, autograd_sensor_layer):
        monkeypatch.setattr(networks, "sensor_layer", layer)
        net.zero_grad()
        x.grad = None
        (net(x) ** 2).sum().backward()
        grads.append(
            {"x": x.grad.clone(), **{k: p.grad.clone() for k, p in net.named_parameters()}}
        )
    for name in grads[0]:
        assert torch.equal(grads[0][name], grads[1][name]), name
