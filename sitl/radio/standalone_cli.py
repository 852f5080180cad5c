"""`uasnet radio serve SCENARIO --vehicles URL`: the sensor radios for vehicles simulated
elsewhere (PX4 SITL, or `uasnet sitl serve` without --radio); sitl.radio.standalone does
the work. Only argparse here: building the `uasnet` parser must stay cheap."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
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
    p.add_argument("--seed", type=int, help="the episode's seed (default: run.seed)")
    p.add_argument("--records", help="write the frame records (JSON lines) here")


def _error(msg: str) -> int:
    print(f"uasnet radio: error: {msg}", file=sys.stderr, flush=True)
    return 2


def run(args: argparse.Namespace) -> int:
    from scenarios import ScenarioError, load_scenario
    from sitl.radio.endpoint import RadioError
    from sitl.radio.standalone import StandaloneRadio, pymavlink_url

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        return _error(str(exc))
    if not args.speedup > 0:
        return _error(f"--speedup must be > 0, got {args.speedup}")
    records = Path(args.records) if args.records else None
    try:
        urls = [pymavlink_url(u) for u in args.vehicles]
        radio = StandaloneRadio(
            scenario,
            urls,
            args.speedup,
            args.radio_base_port,
            args.start,
            args.seed,
            records,
            first_sysid=args.first_sysid,
        )
    except (ValueError, RadioError, OSError) as exc:
        return _error(str(exc))
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    ports = " ".join(f"{h}:{p}" for h, p in radio.endpoint.addresses)
    print(
        f"uasnet radio: sensor radio ports {ports} (component 158) for "
        f"{scenario.fleet.count} UAV(s), positions from {' '.join(args.vehicles)}; episode of "
        f"{scenario.frames} frames, seed {radio.seed}, starts {args.start}",
        flush=True,
    )
    close_error: OSError | None = None
    try:
        radio.serve(stop.is_set)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        try:
            radio.close()  # writes the records, if asked for
        except OSError as exc:
            close_error = exc
    if close_error is not None:
        return _error(f"cannot write the frame records: {close_error}")
    done = f", records in {args.records}" if args.records else ""
    print(
        f"uasnet radio: stopped; {len(radio.endpoint.records)} frame(s) resolved, "
        f"{radio.vehicles.messages} vehicle messages read{done}",
        flush=True,
    )
    return 0
