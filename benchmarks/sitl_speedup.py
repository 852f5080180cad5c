"""The highest speed-up one simulated vehicle sustains (default telemetry, physics_hz 100).

First the free-running rate (lockstep ticks as fast as possible, a hovering
vehicle streaming telemetry) gives the ceiling; then the real-time loop is
run at candidate speed-ups and the largest one that keeps up is reported.

    python benchmarks/sitl_speedup.py --out out.json
"""

from __future__ import annotations

import argparse
import time

from sitl_common import emit, environment, free_base, scenario, sinks

from mavproto.px4_modes import Px4Mode
from sitl.clock import ScaledClock
from sitl.fleet import Fleet, FleetConfig


def make(physics_hz: float) -> tuple[Fleet, list]:
    base, gcs = free_base(1), free_base(1)
    held = sinks(base, 1) + sinks(gcs, 1)
    fleet = Fleet(
        scenario(1, physics_hz),
        FleetConfig(api_base_port=base, api_local_base=0, gcs_port=gcs, gcs_local_base=0),
    )
    ap = fleet.autopilots[0]
    ap.params.set("COM_DISARM_PRFLT", -1.0, 9)
    ap.arm(force=True)
    ap.takeoff(ap.area_home.alt_m + 10.0, float("nan"), float("nan"))
    fleet.run_for(10.0)
    assert ap.mode is Px4Mode.AUTO_LOITER and ap.in_air
    return fleet, held


def free_running(physics_hz: float, seconds: float) -> dict:
    fleet, held = make(physics_hz)
    try:
        t0, w0 = fleet.time_s, time.perf_counter()
        while time.perf_counter() - w0 < seconds:
            fleet.run_for(1.0)
        wall = time.perf_counter() - w0
        return {
            "physics_hz": physics_hz,
            "ticks_per_s": round((fleet.time_s - t0) * physics_hz / wall),
            "max_speedup": round((fleet.time_s - t0) / wall, 1),
        }
    finally:
        fleet.close()
        for s in held:
            s.close()


def realtime(physics_hz: float, speedup: float, seconds: float) -> dict:
    fleet, held = make(physics_hz)
    try:
        fleet.time_s = 0.0
        clock = ScaledClock(speedup)
        w0 = time.monotonic()
        fleet.run_realtime(clock, lambda: time.monotonic() - w0 >= seconds)
        wall = time.monotonic() - w0
        ratio = fleet.time_s / (wall * speedup)
        return {
            "physics_hz": physics_hz,
            "speedup": speedup,
            "achieved": round(fleet.time_s / wall, 1),
            "ratio": round(ratio, 4),
            "keeps_up": ratio >= 0.98,
        }
    finally:
        fleet.close()
        for s in held:
            s.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--physics-hz", type=float, nargs="+", default=[100.0, 50.0])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    ceilings = [free_running(hz, args.seconds) for hz in args.physics_hz]
    checks = []
    for c in ceilings:
        for frac in (0.5, 0.8, 0.95):
            checks.append(realtime(c["physics_hz"], round(c["max_speedup"] * frac), args.seconds))
    best = {}
    for r in checks:
        if r["keeps_up"]:
            best[str(r["physics_hz"])] = max(best.get(str(r["physics_hz"]), 0), r["speedup"])
    emit(
        {
            "benchmark": "sitl_speedup",
            "target": 500,
            "free_running": ceilings,
            "realtime_checks": checks,
            "max_sustained_speedup_by_physics_hz": best,
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
