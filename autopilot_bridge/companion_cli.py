"""`uasnet companion`: fly one UAV of a scenario with a policy, over MAVLink and the radio.

Errors are raised (BridgeError, PolicyError, UserError) and reported by uasnet.cli.
"""

from __future__ import annotations

import argparse
import sys

from autopilot_bridge.lockstep import LockstepClock
from autopilot_bridge.radio import RadioClient
from autopilot_bridge.runner import CompanionRunner, DecisionLog, RunnerOptions, speedup_clock
from autopilot_bridge.vehicle import Vehicle
from policies.runtime.loader import load_policy
from scenarios.errors import UserError
from scenarios.schema import Scenario, speedup_option

PHASE_PREFIX = "uasnet companion: UAV "
"""Each phase of the flight is one stdout line `PHASE_PREFIX K: PHASE` (runner.PHASE_*)."""


def run_companion(scenario: Scenario, args: argparse.Namespace) -> int:
    if not 0 <= args.uav < scenario.fleet.count:
        raise UserError(
            f"--uav {args.uav}: scenario {scenario.name!r} has UAVs 0..{scenario.fleet.count - 1}"
        )
    name = args.policy or scenario.policy.per_uav.get(args.uav, scenario.policy.default)
    policy = load_policy(name, scenario)
    speedup = speedup_option(args.speedup if args.speedup is not None else scenario.run.speedup)
    if not 0 < args.timeout <= 1e6:
        raise UserError(f"--timeout must be positive (seconds), got {args.timeout}")

    def report_phase(name: str) -> None:
        sys.stdout.write(f"{PHASE_PREFIX}{args.uav}: {name}\n")
        sys.stdout.flush()

    lockstep = args.lockstep is not None
    key = args.signing_key or scenario.network.signing_key_hex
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
                    RunnerOptions(land_at_end=not args.hold_at_end, lockstep=lockstep,
                                  run_seed=args.seed, phase_report=report_phase),
                )  # fmt: skip
                report = runner.run()
        finally:
            radio.close()
    finally:
        if isinstance(clock, LockstepClock):
            clock.close()
    sys.stdout.write(
        f"uasnet companion: UAV {args.uav} flew {report.frames} frames, "
        f"{report.deliveries} deliveries ({report.packets} packets): {report.outcomes}\n"
    )
    return 0
