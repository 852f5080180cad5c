"""COMMAND_LONG -> COMMAND_ACK round trip with pymavlink on loopback.

The fleet runs in its own process (`uasnet sitl serve`, one vehicle, real
time), the client here; each sample sends a COMMAND_LONG (an idempotent
SET_MESSAGE_INTERVAL) and waits for its COMMAND_ACK on the same UDP socket.

    python benchmarks/sitl_command_rtt.py --samples 2000 --out out.json
"""

from __future__ import annotations

import argparse
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from pymavlink.dialects.v20 import common as mav
from sitl_common import emit, environment, free_base

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    base, gcs = free_base(1), free_base(1)
    with tempfile.TemporaryDirectory() as tmp:
        sc = Path(tmp) / "rtt.yaml"
        sc.write_text(
            yaml.safe_dump(
                {
                    "name": "rtt",
                    "problem": "aoi",
                    "fleet": {"count": 1, "start": "home"},
                    "network": {"api_base_port": base, "gcs_port": gcs},
                }
            )
        )
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", base))
        sock.settimeout(5.0)
        proc = subprocess.Popen(
            [sys.executable, "-m", "uasnet", "sitl", "serve", str(sc), "--no-tlog"],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        try:
            data, vehicle = sock.recvfrom(4096)  # first telemetry tells us where the vehicle is
            codec = mav.MAVLink(None, srcSystem=255, srcComponent=190)
            codec.robust_parsing = True
            rtts = []
            for i in range(args.samples + 50):
                msg = mav.MAVLink_command_long_message(
                    1,
                    1,
                    mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                    0,
                    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                    1e6,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
                buf = msg.pack(codec)
                codec.seq = (codec.seq + 1) % 256
                t0 = time.perf_counter()
                sock.sendto(buf, vehicle)
                while True:
                    data, _ = sock.recvfrom(4096)
                    done = False
                    for m in codec.parse_buffer(data) or []:
                        if m.get_type() == "COMMAND_ACK" and m.command == msg.command:
                            done = True
                    if done:
                        break
                if i >= 50:  # warm-up
                    rtts.append((time.perf_counter() - t0) * 1e3)
        finally:
            proc.terminate()
            proc.wait(timeout=10)
            sock.close()
    rtts.sort()
    q = statistics.quantiles(rtts, n=100)
    emit(
        {
            "benchmark": "sitl_command_rtt",
            "samples": len(rtts),
            "target_median_ms": 1.0,
            "median_ms": round(statistics.median(rtts), 4),
            "p90_ms": round(q[89], 4),
            "p99_ms": round(q[98], 4),
            "max_ms": round(rtts[-1], 4),
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
