"""`uasnet sitl serve SCENARIO`: the scenario's fleet as PX4 multirotors over MAVLink/UDP
(the work: sitl.serve)."""

from __future__ import annotations

import argparse

from uasnet.commands import seed_arg

# the defaults of sitl.lockstep / sitl.radio.endpoint / sitl.serve, written here so that
# building the parser loads no SITL (tests/test_cli_arguments.py holds them equal)
DEFAULT_SILENCE_S = 30.0
DEFAULT_BASE_PORT = 24600
RADIO_WAIT_S = 5.0


def add_serve_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML file (or the name of a shipped one)")
    parser.add_argument(
        "--speedup",
        type=float,
        default=None,
        help="simulated seconds per wall second (default: the scenario's "
        "run.speedup); every timeout scales with it",
    )
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="time advances only when told to, on the control port",
    )
    parser.add_argument(
        "--companions",
        type=int,
        default=None,
        help="with --lockstep: time moves by itself whenever these N companion computers "
        "all wait (they join on the control port; `uasnet companion --lockstep`)",
    )
    parser.add_argument(
        "--companion-timeout-s",
        type=float,
        default=DEFAULT_SILENCE_S,
        help="with --companions: a companion awake and silent this many wall seconds is "
        f"dropped (default {DEFAULT_SILENCE_S:g})",
    )
    parser.add_argument(
        "--control-port",
        type=int,
        default=None,
        help="UDP port of the control commands (lockstep: default api_base_port - 1; real "
        "time: only if given, for 'time', 'fault ...' and 'quit')",
    )
    parser.add_argument(
        "--api-base-port",
        type=int,
        default=None,
        help="vehicle k sends its API link here + k (default: scenario, 14540)",
    )
    parser.add_argument(
        "--gcs-port",
        type=int,
        default=None,
        help="every vehicle sends its GCS link here (default: scenario, 14550)",
    )
    parser.add_argument(
        "--bind", default=None, help="address the vehicles bind to (default: scenario, 127.0.0.1)"
    )
    parser.add_argument(
        "--tlog-dir",
        default=None,
        help="folder for one .tlog per vehicle (default: <run.output_dir>/tlogs)",
    )
    parser.add_argument("--no-tlog", action="store_true", help="write no telemetry logs")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="stop after this many simulated seconds (default: run until stopped)",
    )
    parser.add_argument(
        "--link-loss",
        type=float,
        default=0.0,
        help="drop this share of the datagrams on every vehicle link, each way, at random "
        "(seeded by run.seed; for testing clients); default 0",
    )
    parser.add_argument(
        "--radio",
        action="store_true",
        help="also serve each UAV's sensor radio (component 158) on radio_base_port + k",
    )
    parser.add_argument(
        "--radio-base-port",
        type=int,
        default=DEFAULT_BASE_PORT,
        help=f"radio k listens on 127.0.0.1:this + k (default {DEFAULT_BASE_PORT}; 0: any)",
    )
    parser.add_argument(
        "--radio-start",
        choices=("airborne", "offboard", "now"),
        default="airborne",
        help="start the radio episode once every vehicle is airborne at fleet.altitude_m "
        "(default), once every one is also under OFFBOARD control (missions), or at once",
    )
    parser.add_argument(
        "--radio-seed",
        type=seed_arg,
        default=None,
        help="the radio episode's seed (default: the scenario's run.seed)",
    )
    parser.add_argument(
        "--radio-wait-s",
        type=float,
        default=RADIO_WAIT_S,
        help="lockstep: wall seconds a 'step' waits at a radio frame for every UAV's beacon "
        f"before it answers 'held T' (default {RADIO_WAIT_S:g})",
    )
    parser.add_argument(
        "--records",
        default=None,
        help="write the radio's frame records here (JSON lines) when the episode ends and "
        "at exit (needs --radio)",
    )


def run_serve(args: argparse.Namespace) -> int:
    from sitl.serve import run

    return run(args)
