"""MAVSDK mission uploads over lossy links (issue 9): `uasnet sitl serve --link-loss P`
(each datagram dropped with probability P, each way, on every link) and MAVSDK's own
mission upload of N waypoints, T tries per (P, N). Target: 50 items at 30 % loss complete
in at least 9 of 10 tries.

Each row also gives `bound`: the most any vehicle that asks for the items in order can get
from MAVSDK's upload client (each MAVLink item is sent at most 5 times; a MissionItem with a
speed is 2 MAVLink items), (1 - P^5)^(2N + 1), and `p_at_least_9_of_10` at that bound
(benchmarks/mission_upload_model.py). For 50 items at 30 % loss the bound is 0.78: 9 of 10 is
met only about a third of the time even by a perfect vehicle.

    python benchmarks/mission_upload_lossy.py [--tries 10] [--losses 0.1,0.3]
        [--items 4,20,50] [--out out.json]
"""

from __future__ import annotations

import argparse
import asyncio
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.plugins.mission import MissionItem, MissionPlan
from mission_upload_model import at_least, bound
from sitl_common import emit, environment, free_base

ROOT = Path(__file__).resolve().parents[1]


def plan(n: int) -> MissionPlan:
    return MissionPlan(
        [
            MissionItem(
                latitude_deg=41.1785 + 1e-5 * k,
                longitude_deg=-8.5955,
                relative_altitude_m=20.0,
                speed_m_s=5.0,
                is_fly_through=True,
                acceptance_radius_m=1.0,
                vehicle_action=MissionItem.VehicleAction.NONE,
            )
            for k in range(n)
        ]
    )


async def try_upload(port: int, n: int) -> tuple[bool, float, str]:
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=20)
        if system is None:
            return False, 0.0, "no autopilot"
        t0 = time.monotonic()
        try:
            await MissionAsync(system).upload_mission(plan(n))
        except Exception as exc:  # MissionError: TIMEOUT and the like
            why = str(exc).split(";")[0]  # "TIMEOUT", without the plan's repr
            return False, time.monotonic() - t0, f"{type(exc).__name__}: {why}"
        return True, time.monotonic() - t0, ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tries", type=int, default=10)
    ap.add_argument("--losses", default="0.1,0.3")
    ap.add_argument("--items", default="4,20,50")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    rows = []
    for loss in (float(x) for x in args.losses.split(",")):
        for n in (int(x) for x in args.items.split(",")):
            ok, secs, errors = 0, [], []
            for t in range(args.tries):
                base, gcs = free_base(1), free_base(1)
                with tempfile.TemporaryDirectory() as tmp:
                    sc = Path(tmp) / "lossy.yaml"
                    sc.write_text(yaml.safe_dump({
                        "name": "lossy", "problem": "aoi", "fleet": {"count": 1, "start": "home"},
                        "network": {"api_base_port": base, "gcs_port": gcs},
                        "run": {"seed": 1000 * t + n},
                    }))  # fmt: skip
                    proc = subprocess.Popen(
                        [sys.executable, "-m", "uasnet", "sitl", "serve", str(sc), "--no-tlog",
                         "--link-loss", str(loss)],
                        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                    )  # fmt: skip
                    try:
                        done, s, err = asyncio.run(try_upload(base, n))
                    finally:
                        proc.terminate()
                        proc.wait(timeout=10)
                ok += done
                secs.append(round(s, 2))
                if err:
                    errors.append(err)
            best = bound(2 * n, loss)
            rows.append({"loss": loss, "items": n, "tries": args.tries, "completed": ok,
                         "seconds": secs, "errors": sorted(set(errors)),
                         "bound": round(best, 4),
                         "p_at_least_9_of_10": round(at_least(9, 10, best), 3)})  # fmt: skip
            print(
                f"loss {loss:.0%}, {n} items: {ok}/{args.tries} (bound {best:.3f})",
                file=sys.stderr,
            )
    target = next((r for r in rows if r["loss"] == 0.3 and r["items"] == 50), None)
    emit(
        {
            "benchmark": "mission_upload_lossy",
            "rows": rows,
            "target": "50 items at 30 % loss in >= 9 of 10 tries",
            "target_met": None if target is None else target["completed"] >= 0.9 * target["tries"],
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
