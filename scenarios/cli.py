"""The `uasnet` command.

Each subcommand's work lives in the package it belongs to and is imported only
when that subcommand runs, so `uasnet scenario check` never loads matplotlib
and the companion side never loads the learners.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from scenarios.errors import UserError
from scenarios.loader import ScenarioError, dump_resolved, load_scenario


def _scenario_check(args: argparse.Namespace) -> int:
    sc = load_scenario(args.scenario)
    sys.stdout.write(f"# {args.scenario}: valid ({sc.problem.value}, {sc.frames} frames)\n")
    sys.stdout.write(dump_resolved(sc))
    return 0


def _eval(args: argparse.Namespace) -> int:
    from policies.cli_eval import run_eval

    return run_eval(args)


def _sweep(args: argparse.Namespace) -> int:
    from policies.sweep import plot_sweep, sweep_speed_modulation
    from scenarios.files import write_json

    scenario = load_scenario(args.scenario)
    if scenario.problem.value != "packet_loss":
        raise UserError(f"{args.scenario}: the sweep needs a packet_loss scenario")
    out = Path(args.out)
    result = sweep_speed_modulation(scenario, args.episodes, args.seed)
    write_json(out / "sweep.json", result)
    plot_sweep(result, out / "sweep.png")
    best = min(result["rows"], key=lambda r: r["total"])
    sys.stdout.write(
        f"lowest cost {best['total']:.1f} at {best['speed_m_s']:g} m/s, modulation "
        f"{best['modulation']}; wrote {out}/sweep.json and sweep.png\n"
    )
    return 0


def _mission_run(args: argparse.Namespace) -> int:
    from policies.cli_mission import run_mission

    return run_mission(args)


def _companion(args: argparse.Namespace) -> int:
    from autopilot_bridge.companion_cli import run_companion

    return run_companion(load_scenario(args.scenario), args)


def _radio_serve(args: argparse.Namespace) -> int:
    from sitl.radio.standalone_cli import run

    return run(args)


def _sitl_serve(args: argparse.Namespace) -> int:
    from sitl.serve import run

    return run(args)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uasnet",
        description="MAVLink-linked SITL flight stack for UAV-assisted sensor networks.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sc = sub.add_parser("scenario", help="scenario files")
    sc_sub = sc.add_subparsers(dest="scenario_command", required=True, metavar="ACTION")
    check = sc_sub.add_parser("check", help="validate a scenario and print it resolved")
    check.add_argument("scenario", help="scenario YAML file (or a shipped name such as demo)")
    check.set_defaults(func=_scenario_check)

    ev = sub.add_parser("eval", help="run episodes in-process and write metrics and plots")
    ev.add_argument("scenario", help="scenario YAML file (or a shipped name such as demo)")
    ev.add_argument("--policy", help="policy name (default: the scenario's policy.default)")
    ev.add_argument("--episodes", type=int, help="number of episodes (default: run.episodes)")
    ev.add_argument("--seed", type=int, help="run seed (default: run.seed)")
    ev.add_argument("--out", help="output folder (default: run.output_dir)")
    ev.add_argument(
        "--substeps",
        type=int,
        help="vehicle sub-steps per frame (default: time.train_substeps; the SITL's rate is "
        "physics_hz x dt_frame_s)",
    )
    ev.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    ev.set_defaults(func=_eval)

    sw = sub.add_parser("sweep", help="cost vs cruise speed and modulation (does each matter?)")
    sw.add_argument("scenario", help="a packet_loss scenario")
    sw.add_argument("--episodes", type=int, default=4)
    sw.add_argument("--seed", type=int, default=0)
    sw.add_argument("--out", default="results/sweep")
    sw.set_defaults(func=_sweep)

    mission = sub.add_parser("mission", help="SITL missions")
    mission_sub = mission.add_subparsers(dest="mission_command", required=True, metavar="ACTION")
    mrun = mission_sub.add_parser("run", help="fly a scenario: fleet + one companion per UAV")
    from policies.cli_mission import add_arguments as mission_arguments

    mission_arguments(mrun)
    mrun.set_defaults(func=_mission_run)

    comp = sub.add_parser("companion", help="fly one UAV with a policy (companion computer)")
    from autopilot_bridge.companion_cli import add_arguments as companion_arguments

    companion_arguments(comp)
    comp.set_defaults(func=_companion)

    sitl = sub.add_parser("sitl", help="the simulated MAVLink fleet")
    sitl_sub = sitl.add_subparsers(dest="sitl_command", required=True, metavar="ACTION")
    serve = sitl_sub.add_parser("serve", help="serve the scenario's fleet over MAVLink/UDP")
    try:
        from sitl.serve import add_arguments
    except ImportError:
        serve.add_argument("scenario")
    else:
        add_arguments(serve)
    serve.set_defaults(func=_sitl_serve)

    radio = sub.add_parser("radio", help="the simulated sensor radio on its own")
    radio_sub = radio.add_subparsers(dest="radio_command", required=True, metavar="ACTION")
    rserve = radio_sub.add_parser(
        "serve", help="serve the sensor radios for vehicles simulated elsewhere (PX4 SITL)"
    )
    from sitl.radio.standalone_cli import add_arguments as radio_arguments

    radio_arguments(rserve)
    rserve.set_defaults(func=_radio_serve)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from policies.runtime.base import PolicyError

    try:
        return int(args.func(args) or 0)
    except (ScenarioError, PolicyError, UserError) as exc:
        sys.stderr.write(f"uasnet: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("uasnet: interrupted\n")
        return 130
    except OSError as exc:
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        sys.stderr.write(f"uasnet: error:{where} {exc.strerror or exc}\n")
        return 1


def resolve_out(arg: str | None, default: str) -> Path:
    return Path(arg if arg is not None else default)


if __name__ == "__main__":
    raise SystemExit(main())
