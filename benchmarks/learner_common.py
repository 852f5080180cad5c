"""What the learner benchmarks share: the --scenario / --algo / --config / --out arguments and
the scenario, algorithm and config they name (the preset, with a config file's changes as in
`uasnet train --config`), the thesis' episode budgets, and a DQN learner whose replay memory
random play has filled."""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from policies.envs import make_vector_env
from policies.envs.vector import UasnetVectorEnv
from policies.learners import runs
from policies.learners.allocator import keep_freed_memory
from policies.learners.dqn import DqnConfig, DqnLearner
from scenarios import load_scenario
from scenarios.errors import UserError
from scenarios.schema import Scenario

THESIS_EPISODES = {"packet_loss": 1_000, "aoi": 3_000}
"""The thesis' training episodes per seed, by problem."""


def learner_parser(doc: str | None, scenario: str, algo: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenario", default=scenario)
    ap.add_argument("--algo", default=algo)
    ap.add_argument(
        "--config", help="YAML file of config fields to change, as for `uasnet train --config`"
    )
    ap.add_argument("--out", help="also write the JSON here")
    return ap


def learner_setup(args: argparse.Namespace) -> tuple[Scenario, runs.Algorithm, Any]:
    """The scenario, the algorithm and its config: the preset with --config's changes. Bad
    names, fields and values exit with the loader's message. The process keeps the memory it
    frees, as `uasnet train` does (policies.learners.allocator)."""
    keep_freed_memory()
    try:
        sc = load_scenario(args.scenario)
        algo = runs.algorithm(args.algo, sc)
        overrides = runs.read_config_file(args.config) if args.config else {}
        source = args.config or args.algo
        cfg = runs.make_config(algo, overrides, source)
        runs.check_fits(algo, sc, cfg, source)
    except UserError as err:
        raise SystemExit(f"error: {err}") from None
    return sc, algo, cfg


def filled_dqn_learner(sc: Scenario, cfg: DqnConfig) -> tuple[DqnLearner, UasnetVectorEnv]:
    """A learner that never updates on its own (learning_starts out of reach) after one round
    of random play has filled its replay memory, and the env it played on."""
    learner = DqnLearner(sc, replace(cfg, learning_starts=10**9), seed=0, device="cpu")
    env = make_vector_env(sc, learner.config.num_envs, seed=0)
    learner.play_round(env, total_episodes=1)
    return learner, env
