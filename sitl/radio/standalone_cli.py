"""`uasnet radio serve SCENARIO --vehicles URL`: the sensor radios for vehicles simulated
elsewhere (PX4 SITL, or `uasnet sitl serve` without --radio); sitl.radio.standalone does
the work."""

from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path


def run(args: argparse.Namespace) -> int:
    from scenarios import load_scenario
    from scenarios.errors import UserError
    from scenarios.schema import speedup_option
    from sitl.radio.endpoint import RadioError
    from sitl.radio.standalone import StandaloneRadio, pymavlink_url

    scenario = load_scenario(args.scenario)
    speedup_option(args.speedup)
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
        raise UserError(str(exc)) from exc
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
        raise UserError(f"cannot write the frame records: {close_error}")
    done = f", records in {args.records}" if args.records else ""
    print(
        f"uasnet radio: stopped; {len(radio.endpoint.records)} frame(s) resolved, "
        f"{radio.vehicles.messages} vehicle messages read{done}",
        flush=True,
    )
    return 0
