"""Training throughput (issue 10), all in one run on the same machine, agent-steps/s
(one UAV's decision in one frame = one agent-step):

- env_alone: the VectorEnv (num_envs worlds) under uniformly random actions;
- acting: the same with the learner choosing (epsilon-greedy through its Q networks, or
  MF-HPPO's sampling through its actor, rollout stored but no update);
- training: full training rounds (acting, storing, updating);
- projected_thesis_budget_min: the wall time of the thesis' episode budget (1,000 episodes
  for the packet-loss problem, 3,000 for AoI) on the scenario at the training rate, per
  training seed.

Targets: the thesis budget in at most 30 minutes on the 2-core CPU (madrl_sa: 1,000
episodes of madrl_sa_paper; mf_hppo: 3,000 episodes of mfhppo_paper), with training at
least 1/4 of the env-alone rate.

    python benchmarks/train_throughput.py [--scenario madrl_sa_paper] [--algo madrl_sa]
        [--config FILE.yaml] [--episodes 16] [--out out.json]
    python benchmarks/train_throughput.py --scenario mfhppo_paper --algo mf_hppo
    python benchmarks/train_throughput.py --scenario mfhppo_paper --algo madqn
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from learner_common import THESIS_EPISODES, learner_parser, learner_setup  # noqa: E402
from sitl_common import emit, environment  # noqa: E402

from policies.envs.vector import UasnetVectorEnv  # noqa: E402
from policies.learners import runs  # noqa: E402


def main() -> None:
    ap = learner_parser(__doc__, "madrl_sa_paper", "madrl_sa")
    ap.add_argument("--episodes", type=int, default=16, help="training episodes to time")
    args = ap.parse_args()
    sc, algo, cfg = learner_setup(args)
    b, agents, frames = cfg.num_envs, sc.fleet.count, sc.frames

    env = UasnetVectorEnv(sc, num_envs=b, seed=0)
    env.action_space.seed(0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(frames):
        env.step(env.action_space.sample())
    env_rate = frames * b * agents / (time.perf_counter() - t0)

    spec = runs.RunSpec(algo.name, cfg, 0, max(args.episodes, b), "cpu", sc)
    learner = runs.make_learner(spec)
    t0 = time.perf_counter()
    if hasattr(learner, "collect"):  # on-policy: one rollout, no update
        learner.collect(env)
    else:
        obs, info = env.reset(seed=1)
        for _ in range(frames):
            raw = learner.act(obs, info["sensor_mask"], 0.05)
            obs, _, _, _, info = env.step(learner.env_action(raw))
    act_rate = frames * b * agents / (time.perf_counter() - t0)

    # full training: rounds fill the memory past learning_starts, then timed rounds
    learner = runs.make_learner(replace(spec))
    env = UasnetVectorEnv(sc, num_envs=b, seed=0)
    while learner.updates == 0:
        learner.play_round(env, spec.episodes)
    rounds = max(1, args.episodes // b)
    steps0 = learner.env_steps
    updates0 = learner.updates
    t0 = time.perf_counter()
    for _ in range(rounds):
        learner.play_round(env, spec.episodes)
    seconds = time.perf_counter() - t0
    train_rate = (learner.env_steps - steps0) * b * agents / seconds
    thesis_episodes = THESIS_EPISODES[sc.problem.value]
    thesis_steps = thesis_episodes * frames * agents
    emit(
        {
            "benchmark": "train_throughput",
            "scenario": sc.name,
            "algo": algo.name,
            "config_file": args.config,
            "num_envs": b,
            "agents": agents,
            "torch_threads": torch.get_num_threads(),
            "agent_steps_per_s": {
                "env_alone": round(env_rate),
                "acting": round(act_rate),
                "training": round(train_rate),
            },
            "training_over_env_alone": round(train_rate / env_rate, 3),
            "updates_per_s": round((learner.updates - updates0) / seconds, 1),
            "timed_episodes": rounds * b,
            "thesis_episodes": thesis_episodes,
            "projected_thesis_budget_min": round(thesis_steps / train_rate / 60, 1),
            "targets": {"thesis_budget_min": 30, "training_over_env_alone": 0.25},
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
