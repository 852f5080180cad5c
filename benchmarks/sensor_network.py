"""The per-sensor network (policies.learners.networks.SensorQNets) at a scenario's sizes, two
ways in the same run:

- plain: the network as defined, every sensor's row [the UAV's own features, the sensor's
  block] through the first layer, and every sensor's output scored (the code before
  2026-12-22), the baseline;
- factored: SensorQNets as it is: the first layer's product with the UAV's own features
  formed once per row, and the DQN update scoring only the one sensor row it needs of the
  taken action and of the target (SensorQNets.forward_at).

For a DQN algorithm (madrl_sa, drl_sa, madqn) it times one whole gradient step
(DqnLearner.update, a replay memory filled by one round of random play); for MF-HPPO one
minibatch pass (forward and backward through the actor-critic over whole training
sequences). Prints seconds per step (the median of --repeats, the two alternating), their
ratio, and how far the two ways' outputs are apart on random inputs (they must agree).

    python benchmarks/sensor_network.py [--scenario madrl_sa_paper] [--algo madrl_sa]
        [--config FILE.yaml] [--repeats 5] [--out out.json]
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from learner_common import filled_dqn_learner, learner_parser, learner_setup  # noqa: E402
from sitl_common import emit, environment  # noqa: E402

from policies.learners.dqn import DqnConfig  # noqa: E402
from policies.learners.mf_hppo import HppoConfig, HppoLearner  # noqa: E402
from policies.learners.networks import SensorQNets  # noqa: E402
from scenarios.schema import Scenario  # noqa: E402

Step = tuple[Callable[[], object], list[SensorQNets], dict[str, int]]
"""What to time, the per-sensor networks in it, and the sizes to report."""


def plain_forward(net: SensorQNets, x: torch.Tensor) -> torch.Tensor:
    """SensorQNets' output computed as the network is defined, without its shortcuts."""
    a, n, _ = x.shape
    j = net.n_sensors
    own = x[..., : net.own]
    if net.shared:
        agent_id = torch.eye(a, dtype=x.dtype)[:, None, :].expand(a, n, a)
        own = torch.cat([own, agent_id], dim=-1)
    blocks = x[..., net.own :].reshape(a, n, net.per, j).transpose(-1, -2)
    rows = torch.cat([own[..., None, :].expand(a, n, j, own.shape[-1]), blocks], dim=-1)

    def layer(h: torch.Tensor, w: torch.Tensor) -> torch.Tensor:  # (A, N, J, d) @ (A | 1, d, o)
        return (h.reshape(a, n * j, -1) @ w).reshape(a, n, j, -1)

    h1 = torch.relu(layer(rows, net.w1) + net.b1[:, None, None])
    context = (h1.mean(dim=2) @ net.u2)[:, :, None]
    h2 = torch.relu(layer(h1, net.w2) + context + net.b2[:, None, None])
    q_sensor = layer(h2, net.w3) + net.b3[:, None, None]
    ctx2 = h2.mean(dim=2)
    q_nobody = ctx2 @ net.wn + net.bn[:, None]
    q = torch.cat([q_sensor, q_nobody[:, :, None, :]], dim=2)
    if net.branching:
        return torch.cat([q[..., 0], ctx2 @ net.wb + net.bb[:, None]], dim=-1)
    if net.additive:  # each row's Q(j) + Q(j, m) + Q(j, l), m major
        m, _ = net.additive
        q = q[..., :1, None] + q[..., 1 : 1 + m, None] + q[..., None, 1 + m :]
    return q.reshape(a, n, -1)


def plain_at(net: SensorQNets, x: torch.Tensor, sensor: torch.Tensor) -> torch.Tensor:
    """forward_at as the code before did it: every output, then the row picked."""
    a, n, _ = x.shape
    q = plain_forward(net, x).reshape(a, n, net.n_sensors + 1, -1)
    return torch.gather(q, 2, sensor[:, :, None, None].expand(a, n, 1, q.shape[-1]))[:, :, 0]


def output_difference(nets: list[SensorQNets], rows: int = 8) -> float:
    """The largest difference between the network's outputs (forward, and forward_at on random
    sensors) and the plain computation's, on random inputs: the two ways must agree for the
    timing to compare like with like."""
    g = torch.Generator().manual_seed(1)
    worst = 0.0
    with torch.no_grad():
        for net in nets:
            a, width = net.n_agents, net.own + net.per * net.n_sensors
            x = torch.rand(a, rows, width, generator=g)
            sensor = torch.randint(0, net.n_sensors + 1, (a, rows), generator=g)
            pairs = [(net(x), plain_forward(net, x))]
            if not net.branching:
                pairs.append((net.forward_at(x, sensor), plain_at(net, x, sensor)))
            for fast, plain in pairs:
                worst = max(worst, float((fast - plain).abs().max()))
    return worst


def patch(nets: list[SensorQNets], plain: bool) -> None:
    for net in nets:
        if plain:
            net.forward = lambda x, net=net: plain_forward(net, x)  # type: ignore[method-assign, misc]
            net.forward_at = lambda x, s, net=net: plain_at(net, x, s)  # type: ignore[method-assign, misc]
        else:
            net.__dict__.pop("forward", None)
            net.__dict__.pop("forward_at", None)


def dqn_step(sc: Scenario, cfg: DqnConfig) -> Step:
    learner, _ = filled_dqn_learner(sc, cfg)
    nets = [n for n in (learner.q, learner.q_target) if isinstance(n, SensorQNets)]
    if not nets:
        raise SystemExit("this algorithm has no per-sensor network")
    return learner.update, nets, {"batch_size": learner.config.batch_size}


def hppo_step(sc: Scenario, cfg: HppoConfig) -> Step:
    learner = HppoLearner(sc, replace(cfg), seed=0, device="cpu")
    net = learner.net
    if not isinstance(net.sensor_head, SensorQNets):
        raise SystemExit("this configuration has no per-sensor actor")
    length = cfg.sequence_length or sc.frames
    sequences = max(1, cfg.num_envs * (sc.frames // length) // cfg.minibatches)
    g = torch.Generator().manual_seed(0)
    x = torch.rand(learner.n_agents, length, sequences, learner.n_features, generator=g)
    state = net.zero_state(sequences, torch.device("cpu"))

    def step() -> None:
        net.zero_grad(set_to_none=True)
        logits, mean, value = net.unroll(x, state)
        (logits.mean() + mean.mean() + value.mean()).backward()

    return step, [net.sensor_head], {"sequence_frames": length, "sequences": sequences}


def main() -> None:
    ap = learner_parser(__doc__, "madrl_sa_paper", "madrl_sa")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    sc, algo, cfg = learner_setup(args)
    is_dqn = isinstance(cfg, DqnConfig)
    step, nets, sizes = (dqn_step if is_dqn else hppo_step)(sc, cfg)
    times: dict[str, list[float]] = {"plain": [], "factored": []}
    for k in range(args.repeats + 1):  # alternate, so both see the same machine
        for name in times:
            patch(nets, plain=name == "plain")
            t0 = time.perf_counter()
            step()
            if k:  # the first of each warms up
                times[name].append(time.perf_counter() - t0)
    patch(nets, plain=False)
    median = {k: statistics.median(v) for k, v in times.items()}
    emit(
        {
            "benchmark": "sensor_network",
            "scenario": sc.name,
            "algo": algo.name,
            "config_file": args.config,
            "step": "DqnLearner.update" if is_dqn else "MF-HPPO minibatch pass",
            "agents": sc.fleet.count,
            "sensors": sc.sensors.count,
            **sizes,
            "torch_threads": torch.get_num_threads(),
            "seconds_per_step": {k: round(v, 6) for k, v in median.items()},
            "speed_up": round(median["plain"] / median["factored"], 2),
            "max_output_difference": output_difference(nets),
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
