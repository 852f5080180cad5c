"""`uasnet sweep SCENARIO`: the cost over a grid of cruise speeds and modulations."""

from __future__ import annotations

import argparse
import sys

from uasnet.commands import seed_arg


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="a packet_loss scenario")
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--out", default="results/sweep")


def run(args: argparse.Namespace) -> int:
    from policies.sweep import plot_sweep, sweep_speed_modulation
    from scenarios.errors import UserError
    from scenarios.files import output_folder, write_json
    from scenarios.loader import load_scenario

    scenario = load_scenario(args.scenario)
    if scenario.problem.value != "packet_loss":
        raise UserError(f"{args.scenario}: the sweep needs a packet_loss scenario")
    if args.episodes < 1:
        raise UserError(f"--episodes must be at least 1, got {args.episodes}")
    out = output_folder(args.out)
    result = sweep_speed_modulation(scenario, args.episodes, args.seed)
    write_json(out / "sweep.json", result)
    plot_sweep(result, out / "sweep.png")
    best = min(result["rows"], key=lambda r: r["total"])
    sys.stdout.write(
        f"lowest cost {best['total']:.1f} at {best['speed_m_s']:g} m/s, modulation "
        f"{best['modulation']}; wrote {out}/sweep.json and sweep.png\n"
    )
    return 0
