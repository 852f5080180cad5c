"""`uasnet companion`: fly one UAV of a scenario with a policy, over MAVLink and the radio
(the companion computer's program; the work: autopilot_bridge.companion_cli)."""

from __future__ import annotations

import argparse

from uasnet.commands import seed_arg


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--connect",
        required=True,
        help="autopilot URL, e.g. udpin://0.0.0.0:14540 (vehicle k: 14540+k)",
    )
    p.add_argument(
        "--radio",
        required=True,
        help="sensor radio URL, e.g. udpout://127.0.0.1:24600 (UAV k: 24600+k)",
    )
    p.add_argument("--scenario", required=True, help="scenario YAML (the fleet's own)")
    p.add_argument("--uav", type=int, required=True, help="this UAV's index (0-based)")
    p.add_argument("--policy", help="heuristic name (default: the scenario's policy for this UAV)")
    p.add_argument(
        "--seed",
        type=seed_arg,
        help="run seed (default: run.seed): the policy draws what `uasnet eval --episodes 1 "
        "--seed S` draws for this UAV",
    )
    p.add_argument("--speedup", type=float, help="the SITL's speed-up (default: run.speedup)")
    p.add_argument(
        "--lockstep",
        metavar="HOST:PORT",
        help="run on the lockstep fleet's simulated time, joining its control port "
        "(`uasnet sitl serve --lockstep --companions N`); --speedup is then ignored",
    )
    p.add_argument(
        "--signing-key",
        metavar="HEX",
        help="MAVLink 2 signing key, 64 hex characters (default: the scenario's "
        "network.signing_key_hex; none: unsigned)",
    )
    p.add_argument("--log", help="decision log (JSON lines), written atomically at the end")
    p.add_argument("--hold-at-end", action="store_true", help="hold instead of returning to land")
    p.add_argument("--timeout", type=float, default=10.0,
                   help="seconds to wait for the vehicle and the radio")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from autopilot_bridge.companion_cli import run_companion
    from scenarios.loader import load_scenario

    return run_companion(load_scenario(args.scenario), args)
