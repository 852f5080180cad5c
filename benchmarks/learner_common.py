"""What the learner benchmarks share: the --scenario / --algo / --out arguments and the
scenario, algorithm and preset config they name."""

from __future__ import annotations

import argparse
from typing import Any

from policies.learners import runs
from scenarios import load_scenario
from scenarios.errors import UserError
from scenarios.schema import Scenario


def learner_parser(doc: str | None, scenario: str, algo: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenario", default=scenario)
    ap.add_argument("--algo", default=algo)
    ap.add_argument("--out")
    return ap


def learner_setup(args: argparse.Namespace) -> tuple[Scenario, runs.Algorithm, Any]:
    """The scenario, the algorithm and its preset config (no overrides); bad names exit with
    the loader's message."""
    try:
        sc = load_scenario(args.scenario)
        algo = runs.algorithm(args.algo, sc)
    except UserError as err:
        raise SystemExit(f"error: {err}") from None
    return sc, algo, runs.make_config(algo, {}, args.algo)
