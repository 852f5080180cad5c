"""`uasnet train`: train a learner on a scenario into a run folder (resumable)."""

from __future__ import annotations

import argparse
import sys

from uasnet.commands import seed_arg


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file (or a shipped name such as demo)")
    p.add_argument(
        "--algo",
        required=True,
        help="packet loss: madrl_sa, madrl_sa_thesis, drl_sa; "
        "AoI: mf_hppo, mf_hppo_thesis, mf_hppo_no_lstm, ppo, madqn",
    )
    p.add_argument("--config", help="YAML file of config fields to change (policies.learners)")
    p.add_argument(
        "--episodes",
        type=int,
        help="episode budget (default 200), rounded up to whole rounds of the config's "
        "num_envs episodes",
    )
    p.add_argument("--seed", type=seed_arg, help="training seed (default 0)")
    p.add_argument("--device", default="auto", help="auto (a GPU when present), cpu or cuda")
    p.add_argument("--out", required=True, help="the run folder")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from uasnet.commands.learners import runs_module

    train = runs_module().train

    policy = train(
        args.scenario,
        args.algo,
        args.out,
        config_path=args.config,
        episodes=args.episodes,
        seed=args.seed,
        device=args.device,
        resume=args.resume,
        progress=not args.quiet,
    )
    if not args.quiet:
        print(f"trained policy: {policy}", file=sys.stderr)
    return 0
