"""How many vehicles one process serves in real time at default telemetry rates.

For each fleet size, the fleet runs at speed-up 1 for a few wall seconds with
every vehicle hovering at 20 m and its API and GCS links streaming their
default telemetry to bound loopback sockets. "Keeps up" means simulated time
advanced by at least 98 % of
wall time and no tick started more than 50 ms late. Pin to one core with
`taskset -c 0` to measure "on one core".

    python benchmarks/sitl_fleet_capacity.py --sizes 50 100 200 300 --seconds 5 --out out.json
"""

from __future__ import annotations

import argparse
import time

from sitl_common import emit, environment, free_base, scenario, sinks

from sitl.clock import ScaledClock
from sitl.fleet import Fleet, FleetConfig


def measure(n: int, seconds: float) -> dict:
    base = free_base(n)
    gcs = free_base(1)
    held = sinks(base, n) + sinks(gcs, 1)
    fleet = Fleet(
        scenario(n),
        FleetConfig(api_base_port=base, api_local_base=0, gcs_port=gcs, gcs_local_base=0, count=n),
    )
    try:
        for ap in fleet.autopilots:  # everyone airborne and hovering, as in a mission
            ap.params.set("COM_DISARM_PRFLT", -1.0, 9)
            ap.arm(force=True)
            ap.takeoff(ap.area_home.alt_m + 20.0, float("nan"), float("nan"))
        fleet.run_for(15.0)
        airborne = sum(ap.in_air for ap in fleet.autopilots)
        sent0 = sum(link.stats.sent for ep in fleet.endpoints for link in ep.links)
        t0 = fleet.time_s
        clock = ScaledClock(1.0, start_s=fleet.time_s)
        w0, c0 = time.monotonic(), time.process_time()
        fleet.run_realtime(clock, lambda: time.monotonic() - w0 >= seconds)
        wall, cpu = time.monotonic() - w0, time.process_time() - c0
        sent = sum(link.stats.sent for ep in fleet.endpoints for link in ep.links) - sent0
        ratio = (fleet.time_s - t0) / wall
        return {
            "vehicles": n,
            "airborne": airborne,
            "wall_s": round(wall, 3),
            "sim_s": round(fleet.time_s - t0, 3),
            "realtime_ratio": round(ratio, 4),
            "cpu_fraction": round(cpu / wall, 3),
            "late_ticks": fleet.stats.late_ticks,
            "max_lag_s": round(fleet.stats.max_lag_s, 4),
            "messages_sent_per_s": round(sent / wall),
            "keeps_up": ratio >= 0.98 and fleet.stats.max_lag_s <= 0.05,
        }
    finally:
        fleet.close()
        for s in held:
            s.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 100, 150, 200, 254])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    rows = [measure(n, args.seconds) for n in args.sizes]
    best = max((r["vehicles"] for r in rows if r["keeps_up"]), default=0)
    emit(
        {
            "benchmark": "sitl_fleet_capacity",
            "physics_hz": 100.0,
            "max_vehicles_realtime": best,
            "target": 200,
            "runs": rows,
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
