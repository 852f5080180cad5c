"""`uasnet eval`: N episodes in-process -> DIR/metrics.json, scenario.yaml and plots."""

from __future__ import annotations

import argparse
import sys

from uasnet.commands import seed_arg


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file (or a shipped name such as demo)")
    p.add_argument("--policy", help="policy name (default: the scenario's policy.default)")
    p.add_argument("--episodes", type=int, help="number of episodes (default: run.episodes)")
    p.add_argument("--seed", type=seed_arg, help="run seed (default: run.seed)")
    p.add_argument("--out", help="output folder (default: run.output_dir)")
    p.add_argument(
        "--substeps",
        type=int,
        help="vehicle sub-steps per frame (default: time.train_substeps; the SITL's rate is "
        "physics_hz x dt_frame_s)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


def run(args: argparse.Namespace) -> int:
    from policies.evaluate import run_episodes, summarise
    from policies.plots import plot_costs, plot_trajectories
    from policies.runtime.loader import scenario_policy
    from scenarios.errors import UserError
    from scenarios.files import output_folder, versions, write_json, write_text
    from scenarios.loader import dump_resolved, load_scenario

    scenario = load_scenario(args.scenario)
    episodes = args.episodes if args.episodes is not None else scenario.run.episodes
    seed = args.seed if args.seed is not None else scenario.run.seed
    if episodes < 1:
        raise UserError(f"--episodes must be at least 1, got {episodes}")
    substeps = getattr(args, "substeps", None)
    if substeps is not None and not 1 <= substeps <= 10_000:
        raise UserError(f"--substeps must be in 1..10000, got {substeps}")
    scenario_policy(scenario, args.policy)  # a bad name or file is refused before --out is made
    out = output_folder(args.out if args.out is not None else scenario.run.output_dir)
    log = run_episodes(
        scenario, args.policy, episodes, seed, progress=not args.quiet, substeps=substeps
    )
    policy = log.policy
    metrics = {
        "scenario": scenario.name,
        "problem": scenario.problem.value,
        "policy": policy,
        "seed": seed,
        "substeps": substeps if substeps is not None else scenario.time.train_substeps,
        **summarise(log),
        "resolved_scenario": scenario.model_dump(mode="json"),
        "versions": versions(),
    }
    write_json(out / "metrics.json", metrics)
    write_text(out / "scenario.yaml", dump_resolved(scenario))
    plot_trajectories(log, scenario, out / "trajectories.png")
    plot_costs(log, scenario, out / "cost.png", policy)
    if not args.quiet:
        pl, aoi = metrics["packet_loss"], metrics["aoi"]
        sys.stdout.write(
            f"{scenario.name} / {policy}: {episodes} episode(s) of {metrics['frames_per_episode']} "
            f"frames\n"
            f"  packet loss per episode: {pl['total']:.1f} "
            f"(fading {pl['fading']:.1f}, overflow {pl['overflow']:.1f}); "
            f"overflow rate {metrics['overflow_rate']:.3f}\n"
            f"  AoI: mean {aoi['mean_s']:.2f} s, peak {aoi['peak_s']:.2f} s\n"
            f"  wrote {out}/metrics.json, scenario.yaml, trajectories.png, cost.png\n"
        )
    return 0
