"""One MF-HPPO minibatch pass (forward and backward through the actor-critic over whole
training sequences) at a scenario's sizes, with the LSTM run two ways in the same run:

- cell_loop: autograd over L calls of the acting cell (AgentLSTM.forward), the baseline;
- sequence: AgentLSTM.unroll, whose backward pass is written out by hand
  (policies.learners.lstm_sequence).

Prints seconds per pass (the median of --repeats), their ratio, and how far the two
passes' outputs and gradients are apart (the sequence forms the input's product for all
frames at once, so its outputs are the cell loop's to rounding).

    python benchmarks/lstm_backward.py [--scenario mfhppo_paper] [--config FILE.yaml]
        [--repeats 5] [--out out.json]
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

from learner_common import learner_parser, learner_setup  # noqa: E402
from sitl_common import emit, environment  # noqa: E402

from policies.learners.mf_hppo import HppoLearner  # noqa: E402

Unroll = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def main() -> None:
    ap = learner_parser(__doc__, "mfhppo_paper", "mf_hppo")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    sc, algo, cfg = learner_setup(args)
    if not cfg.lstm:
        raise SystemExit(f"--algo {args.algo}: has no LSTM layer")
    learner = HppoLearner(sc, replace(cfg), seed=0, device="cpu")
    net, lstm = learner.net, learner.net.lstm
    assert lstm is not None
    length = cfg.sequence_length or sc.frames
    per_world = sc.frames // length
    sequences = max(1, cfg.num_envs * per_world // cfg.minibatches)
    g = torch.Generator().manual_seed(0)
    x = torch.rand(learner.n_agents, length, sequences, learner.n_features, generator=g)
    state = net.zero_state(sequences, torch.device("cpu"))
    assert state is not None

    def cell_loop(z: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        out = []
        for t in range(z.shape[1]):
            h, c = lstm(z[:, t], h, c)
            out.append(h)
        return torch.stack(out, dim=1)

    sequence: Unroll = lstm.unroll

    def one_pass(unroll: Unroll) -> tuple[float, torch.Tensor, list[torch.Tensor]]:
        lstm.unroll = unroll  # type: ignore[method-assign]
        net.zero_grad(set_to_none=True)
        t0 = time.perf_counter()
        logits, mean, value = net.unroll(x, state)
        (logits.mean() + mean.mean() + value.mean()).backward()
        seconds = time.perf_counter() - t0
        grads = [p.grad.detach().clone() for p in net.parameters() if p.grad is not None]
        return seconds, logits.detach(), grads

    times: dict[str, list[float]] = {"cell_loop": [], "sequence": []}
    results = {}
    for _ in range(args.repeats):  # alternate, so both see the same machine
        for name, unroll in (("cell_loop", cell_loop), ("sequence", sequence)):
            seconds, logits, grads = one_pass(unroll)
            times[name].append(seconds)
            results[name] = (logits, grads)
    lstm.unroll = sequence  # type: ignore[method-assign]
    median = {k: statistics.median(v) for k, v in times.items()}
    (la, ga), (lb, gb) = results["cell_loop"], results["sequence"]
    emit(
        {
            "benchmark": "lstm_backward",
            "scenario": sc.name,
            "algo": algo.name,
            "config_file": args.config,
            "agents": learner.n_agents,
            "sequence_frames": length,
            "sequences_per_minibatch": sequences,
            "torch_threads": torch.get_num_threads(),
            "seconds_per_pass": {k: round(v, 3) for k, v in median.items()},
            "speed_up": round(median["cell_loop"] / median["sequence"], 2),
            "max_output_difference": float((la - lb).abs().max()),
            "max_gradient_difference": max(
                float((a - b).abs().max()) for a, b in zip(ga, gb, strict=True)
            ),
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
