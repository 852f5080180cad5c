"""`uasnet mission run`: fly a scenario in the SITL with one companion process per UAV."""

from __future__ import annotations

import argparse
import sys

from uasnet.commands import seed_arg


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file (or a shipped name such as demo)")
    p.add_argument(
        "--speedup", type=float, help="simulated seconds per wall second (default: run.speedup)"
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="simulated time moves only while every companion waits: deterministic, as fast "
        "as the machine allows, control at the physics rate (--speedup is ignored)",
    )
    p.add_argument(
        "--control-port",
        type=int,
        help="lockstep control port (default: the API base port - 1, 14539)",
    )
    p.add_argument("--policy", help="one policy for every UAV (default: the scenario's)")
    p.add_argument(
        "--seed",
        type=seed_arg,
        help="run seed (default: run.seed); the world draws "
        "what `uasnet eval --episodes 1 --seed S` draws",
    )
    p.add_argument("--out", help="results folder (default: run.output_dir)")
    p.add_argument(
        "--api-base-port", type=int, help="vehicle k's API link port base (default: scenario)"
    )
    p.add_argument("--gcs-port", type=int, help="GCS link port (default: scenario)")
    p.add_argument("--radio-base-port", type=int, default=24600, help="radio k listens here + k")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    # imported here: building the `uasnet` parser must not load matplotlib, tqdm, ...
    from policies.plots import plot_costs, plot_trajectories
    from policies.runtime.loader import scenario_policy
    from scenarios.errors import UserError
    from scenarios.files import output_folder, versions, write_json, write_text
    from scenarios.loader import dump_resolved, load_scenario
    from scenarios.schema import speedup_option
    from uasnet.mission import MissionPorts, episode_log, fly_mission, mission_metrics

    scenario = load_scenario(args.scenario)
    speedup = speedup_option(args.speedup if args.speedup is not None else scenario.run.speedup)
    # each companion loads it again; a bad name or file is refused here, before any starts
    scenario_policy(scenario, args.policy)
    out = output_folder(args.out if args.out is not None else scenario.run.output_dir)
    net = scenario.network
    ports = MissionPorts(
        api_base=args.api_base_port or net.api_base_port,
        gcs=args.gcs_port or net.gcs_port,
        radio_base=args.radio_base_port,
        control=args.control_port,
    )
    for name, port in (("--api-base-port", ports.api_base), ("--gcs-port", ports.gcs),
                       ("--radio-base-port", ports.radio_base),
                       ("--control-port", ports.control_port)):  # fmt: skip
        if not 1 <= port <= 65535:
            raise UserError(f"{name} must be a UDP port (1-65535), got {port}")
    policy = args.policy or scenario.policy.default
    seed = args.seed if args.seed is not None else scenario.run.seed
    outcome = fly_mission(args.scenario, scenario, out, speedup, args.policy, ports,
                          progress=not args.quiet, seed=seed, lockstep=args.lockstep)  # fmt: skip
    log = episode_log(scenario, outcome, out, policy)
    metrics = {
        "scenario": scenario.name,
        "problem": scenario.problem.value,
        "policy": policy,
        "seed": seed,
        **mission_metrics(log, outcome, speedup),
        "resolved_scenario": scenario.model_dump(mode="json"),
        "versions": versions(),
    }
    write_json(out / "metrics.json", metrics)
    write_text(out / "scenario.yaml", dump_resolved(scenario))
    if log.per_frame["generated"].shape[1]:
        plot_trajectories(log, scenario, out / "trajectories.png")
        plot_costs(log, scenario, out / "cost.png", f"{policy} (SITL mission)")
    failed = metrics["mission"]["failed_companions"]
    if not args.quiet:
        m = metrics["mission"]
        frames = m["frames_recorded"]
        timing = "in lockstep" if args.lockstep else f"at x{speedup:g}"
        line = (f"{scenario.name} / {policy}: SITL mission, {frames} frames {timing} "
                f"({m['wall_s']:.1f} s)")  # fmt: skip
        if "packet_loss" in metrics:
            pl, aoi = metrics["packet_loss"], metrics["aoi"]
            line += (f"\n  packet loss {pl['total']:.0f} (fading {pl['fading']:.0f}, overflow "
                     f"{pl['overflow']:.0f}); AoI mean {aoi['mean_s']:.2f} s")  # fmt: skip
        if failed:
            line += f"\n  companions that failed: {failed} (see {out}/logs)"
        sys.stdout.write(line + f"\n  wrote {out}/metrics.json, plots, tlogs/, decisions/\n")
    if outcome.interrupted:
        return 130
    return 1 if failed else 0
