"""`uasnet companion`: fly one UAV of a scenario with a policy, over MAVLink and the radio."""

from __future__ import annotations

import argparse
import sys
from typing import Any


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


def run_companion(scenario: Any, args: argparse.Namespace) -> int:
    # imported here: building the `uasnet` parser must not load pymavlink, filterpy, ...
    from autopilot_bridge.errors import BridgeError
    from autopilot_bridge.lockstep import LockstepClock
    from autopilot_bridge.radio import RadioClient
    from autopilot_bridge.runner import (
        CompanionRunner,
        DecisionLog,
        RunnerOptions,
        speedup_clock,
    )
    from autopilot_bridge.vehicle import Vehicle
    from policies.runtime import PolicyError, load_policy

    if not 0 <= args.uav < scenario.fleet.count:
        sys.stderr.write(
            f"uasnet companion: error: --uav {args.uav}: scenario {scenario.name!r} has UAVs "
            f"0..{scenario.fleet.count - 1}\n"
        )
        return 2
    name = args.policy or scenario.policy.per_uav.get(args.uav, scenario.policy.default)
    try:
        policy = load_policy(name, scenario)
    except PolicyError as exc:
        sys.stderr.write(f"uasnet companion: error: {exc}\n")
        return 2
    speedup = args.speedup if args.speedup is not None else scenario.run.speedup
    lockstep = args.lockstep is not None
    key = args.signing_key or scenario.network.signing_key_hex
    try:
        clock = (
            LockstepClock(args.lockstep, args.uav, join_timeout_s=args.timeout)
            if lockstep
            else speedup_clock(speedup)
        )
        try:
            radio = RadioClient(args.radio, sysid=1 + args.uav, clock=clock)
            try:
                with Vehicle.connect(
                    args.connect, timeout_s=args.timeout, clock=clock, signing_key=key
                ) as vehicle:
                    runner = CompanionRunner(
                        scenario, args.uav, vehicle, radio, policy, clock, DecisionLog(args.log),
                        RunnerOptions(land_at_end=not args.hold_at_end, lockstep=lockstep),
                    )  # fmt: skip
                    report = runner.run()
            finally:
                radio.close()
        finally:
            if isinstance(clock, LockstepClock):
                clock.close()
    except BridgeError as exc:
        sys.stderr.write(f"uasnet companion: error: {exc}\n")
        return 1
    except KeyboardInterrupt:
        sys.stderr.write("uasnet companion: interrupted\n")
        return 130
    sys.stdout.write(
        f"uasnet companion: UAV {args.uav} flew {report.frames} frames, "
        f"{report.deliveries} deliveries ({report.packets} packets): {report.outcomes}\n"
    )
    return 0
