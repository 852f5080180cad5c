"""`uasnet radio serve SCENARIO --vehicles URL`: the sensor radios for vehicles simulated
elsewhere (PX4 SITL, or `uasnet sitl serve` without --radio); sitl.radio.standalone_cli
does the work."""

from __future__ import annotations

import argparse

from uasnet.commands import seed_arg


def add_serve_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML (area.home must be the vehicles' home)")
    p.add_argument(
        "--vehicles",
        nargs="+",
        required=True,
        metavar="URL",
        help="where the vehicles' telemetry arrives (system 1+k is UAV k), e.g. "
        "udpin://0.0.0.0:14550",
    )
    p.add_argument(
        "--speedup", type=float, default=1.0, help="the vehicles' simulator speed-up (default 1)"
    )
    p.add_argument(
        "--radio-base-port", type=int, default=24600, help="radio k listens on 127.0.0.1:this+k"
    )
    p.add_argument(
        "--start",
        choices=("airborne", "offboard", "now"),
        default="offboard",
        help="when the episode starts (default: every UAV airborne and in OFFBOARD)",
    )
    p.add_argument(
        "--first-sysid",
        type=int,
        default=1,
        help="UAV k is MAVLink system first-sysid + k (default 1; PX4's Gazebo Classic "
        "multi-vehicle script starts at 2)",
    )
    p.add_argument("--seed", type=seed_arg, help="the episode's seed (default: run.seed)")
    p.add_argument("--records", help="write the frame records (JSON lines) here")


def run_serve(args: argparse.Namespace) -> int:
    from sitl.radio.standalone_cli import run

    return run(args)
