"""`uasnet scenario check FILE`: validate a scenario and print it resolved."""

from __future__ import annotations

import argparse
import sys


def add_check_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file (or a shipped name such as demo)")


def run_check(args: argparse.Namespace) -> int:
    from policies.runtime.catalogue import scenario_policy_problems
    from scenarios.errors import ScenarioError
    from scenarios.loader import dump_resolved, load_scenario

    sc = load_scenario(args.scenario)
    problems = scenario_policy_problems(sc)
    if problems:
        raise ScenarioError(f"{args.scenario}: invalid scenario\n  " + "\n  ".join(problems))
    sys.stdout.write(f"# {args.scenario}: valid ({sc.problem.value}, {sc.frames} frames)\n")
    sys.stdout.write(dump_resolved(sc))
    return 0
