"""The compute floor of a learner's thesis budget (the training-throughput targets of issues 10
and 11), in one run on this machine:

- the matrix-product FLOPs the budget takes, counted by torch's FlopCounterMode on the
  preset's networks at the scenario's sizes as this implementation forms them (the first
  layer's product formed again in the loss's backward pass, scorers padded to 16 outputs:
  networks.MEAN_CHUNK_BYTES, NARROW_PRODUCT_WIDTH); elementwise work and the optimiser step
  are not counted. A DQN algorithm: one gradient step (DqnLearner.update:
  the forward passes of the taken action, of the greedy next action and of the target, and
  the backward pass) and one acting step (the greedy values of num_envs worlds), times the
  updates and acting steps of the thesis' episodes under the preset's schedule (num_envs,
  train_every, updates_per_step). MF-HPPO: one round (num_envs episodes of acting, then the
  PPO update), times the rounds;
- gemm_gflop_s: the best float32 rate of this CPU, the median of --repeats square products
  of --gemm-size (torch's threads as set), and training_gflop_s, the rate one update (DQN) or
  one round (MF-HPPO) reaches;
- floor_min: the budget's FLOPs at the GEMM rate, the wall time that this implementation of
  these networks and this schedule cannot beat here; required_gflop_s_for_target: the rate that
  the 30-minute target needs.

    python benchmarks/compute_floor.py [--scenario madrl_sa_paper] [--algo madrl_sa]
        [--config FILE.yaml] [--repeats 5] [--gemm-size 2048] [--out out.json]
    python benchmarks/compute_floor.py --scenario mfhppo_paper --algo mf_hppo
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch.utils.flop_counter import FlopCounterMode

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from learner_common import (  # noqa: E402
    THESIS_EPISODES,
    filled_dqn_learner,
    learner_parser,
    learner_setup,
)
from sitl_common import emit, environment  # noqa: E402

from policies.envs import make_vector_env  # noqa: E402
from policies.learners.dqn import DqnConfig  # noqa: E402
from policies.learners.mf_hppo import HppoConfig, HppoLearner  # noqa: E402
from scenarios.schema import Scenario  # noqa: E402

TARGET_MIN = 30


def significant(x: float, digits: int = 4) -> float:
    """x to `digits` significant digits: the figures keep their precision on a small scenario
    (a fraction of a TFLOP) as on the paper's."""
    return float(f"{x:.{digits}g}")


def counted_flops(step: Callable[[], object]) -> int:
    with FlopCounterMode(display=False) as counter:
        step()
    return int(counter.get_total_flops())


def median_seconds(step: Callable[[], object], repeats: int) -> float:
    step()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def dqn_budget(sc: Scenario, cfg: DqnConfig, repeats: int) -> tuple[int, float, dict[str, Any]]:
    """The budget's FLOPs, the rate one update reaches, and the DQN figures to report."""
    learner, env = filled_dqn_learner(sc, cfg)
    obs, info = env.reset(seed=1)

    def act() -> None:
        learner.greedy(obs, info["sensor_mask"])

    flops_update = counted_flops(learner.update)
    flops_act = counted_flops(act)
    update_s = median_seconds(learner.update, repeats)
    rounds = -(-THESIS_EPISODES[sc.problem.value] // cfg.num_envs)
    acting_steps = rounds * sc.frames
    updates = rounds * (sc.frames // cfg.train_every) * cfg.updates_per_step
    report = {
        "batch_size": cfg.batch_size,
        "schedule": {
            "num_envs": cfg.num_envs,
            "train_every": cfg.train_every,
            "updates_per_step": cfg.updates_per_step,
        },
        "gflop_per_update": significant(flops_update / 1e9),
        "gflop_per_act": significant(flops_act / 1e9),
        "updates_in_budget": updates,
        "acting_steps_in_budget": acting_steps,
        "seconds_per_update": significant(update_s),
    }
    return updates * flops_update + acting_steps * flops_act, flops_update / update_s, report


def hppo_budget(sc: Scenario, cfg: HppoConfig, repeats: int) -> tuple[int, float, dict[str, Any]]:
    """The same for MF-HPPO: one round is num_envs episodes of acting, then the PPO update."""
    learner = HppoLearner(sc, cfg, seed=0, device="cpu")
    env = make_vector_env(sc, cfg.num_envs, seed=0)
    episodes = THESIS_EPISODES[sc.problem.value]

    def round_() -> None:
        learner.play_round(env, episodes)

    flops_round = counted_flops(round_)
    round_s = median_seconds(round_, repeats)
    rounds = -(-episodes // cfg.num_envs)
    report = {
        "schedule": {
            "num_envs": cfg.num_envs,
            "epochs": cfg.epochs,
            "minibatches": cfg.minibatches,
        },
        "gflop_per_round": significant(flops_round / 1e9),
        "rounds_in_budget": rounds,
        "seconds_per_round": significant(round_s),
    }
    return rounds * flops_round, flops_round / round_s, report


def main() -> None:
    ap = learner_parser(__doc__, "madrl_sa_paper", "madrl_sa")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--gemm-size", type=int, default=2048)
    args = ap.parse_args()
    sc, algo, cfg = learner_setup(args)
    if isinstance(cfg, DqnConfig):
        total_flops, step_rate, report = dqn_budget(sc, cfg, args.repeats)
    else:
        total_flops, step_rate, report = hppo_budget(sc, cfg, max(1, args.repeats // 2))

    n = args.gemm_size
    g = torch.Generator().manual_seed(0)
    a, b = torch.rand(n, n, generator=g), torch.rand(n, n, generator=g)
    gemm_rate = 2 * n**3 / median_seconds(lambda: a @ b, args.repeats)
    emit(
        {
            "benchmark": "compute_floor",
            "scenario": sc.name,
            "algo": algo.name,
            "config_file": args.config,
            "agents": sc.fleet.count,
            "sensors": sc.sensors.count,
            "torch_threads": torch.get_num_threads(),
            "thesis_episodes": THESIS_EPISODES[sc.problem.value],
            **report,
            "tflop_in_budget": significant(total_flops / 1e12),
            "gemm_gflop_s": significant(gemm_rate / 1e9),
            "training_gflop_s": significant(step_rate / 1e9),
            "floor_min": significant(total_flops / gemm_rate / 60),
            "required_gflop_s_for_target": significant(total_flops / (TARGET_MIN * 60) / 1e9),
            "target_min": TARGET_MIN,
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
