"""A command right after hostile traffic: a 20,000-datagram garbage flood, or one malformed
datagram, then a COMMAND_LONG, retried every 0.1 s as clients do; the wall time to its
COMMAND_ACK. Target (issue 9): within 0.5 s in every trial.

The fleet runs in its own process (`uasnet sitl serve`, one vehicle, real time); the
garbage comes from another socket than the client's, as from anyone on the network.

    python benchmarks/sitl_flood.py [--floods 32] [--singles 16] [--out out.json]
"""

from __future__ import annotations

import argparse
import random
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from pymavlink.dialects.v20 import common as mav
from sitl_common import emit, environment, free_base

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 0.5
RETRY_S = 0.1
GIVE_UP_S = 10.0
MALFORMED = [b"\xfd\xff", b"\xfd", b"\xfe\xff\x00", b"\xfd\x09" + b"\x00" * 5, bytes(range(256))]


def time_to_ack(sock: socket.socket, vehicle: tuple[str, int], codec: mav.MAVLink) -> float:
    msg = mav.MAVLink_command_long_message(
        1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0,
        0, 0,
    )  # fmt: skip
    t0 = time.perf_counter()
    next_send = t0
    while time.perf_counter() - t0 < GIVE_UP_S:
        if time.perf_counter() >= next_send:
            sock.sendto(msg.pack(codec), vehicle)
            codec.seq = (codec.seq + 1) % 256
            next_send += RETRY_S
        sock.settimeout(max(0.001, next_send - time.perf_counter()))
        try:
            data, _ = sock.recvfrom(4096)
        except TimeoutError:
            continue
        for m in codec.parse_buffer(data) or []:
            if m.get_type() == "COMMAND_ACK" and m.command == msg.command:
                return time.perf_counter() - t0
    return float("inf")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--floods", type=int, default=32, help="flood trials (500-20,000 datagrams)")
    ap.add_argument("--singles", type=int, default=16, help="single-malformed-datagram trials")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    base, gcs = free_base(1), free_base(1)
    rng = random.Random(0)
    with tempfile.TemporaryDirectory() as tmp:
        sc = Path(tmp) / "flood.yaml"
        sc.write_text(yaml.safe_dump({
            "name": "flood", "problem": "aoi", "fleet": {"count": 1, "start": "home"},
            "network": {"api_base_port": base, "gcs_port": gcs},
        }))  # fmt: skip
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", base))
        sock.settimeout(10.0)
        intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        proc = subprocess.Popen(
            [sys.executable, "-m", "uasnet", "sitl", "serve", str(sc), "--no-tlog"],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        )  # fmt: skip
        try:
            _, vehicle = sock.recvfrom(4096)
            codec = mav.MAVLink(None, srcSystem=255, srcComponent=190)
            codec.robust_parsing = True
            singles, floods = [], []
            for i in range(args.singles):
                intruder.sendto(MALFORMED[i % len(MALFORMED)], vehicle)
                singles.append(time_to_ack(sock, vehicle, codec))
            for i in range(args.floods):
                n = 500 + (19_500 * i) // max(1, args.floods - 1)
                for _ in range(n):
                    intruder.sendto(bytes([0xFD, rng.randrange(256)]) * rng.randrange(1, 20),
                                    vehicle)  # fmt: skip
                floods.append((n, time_to_ack(sock, vehicle, codec)))
        finally:
            proc.terminate()
            proc.wait(timeout=10)
            sock.close()
            intruder.close()
    flood_s = [t for _, t in floods]
    emit(
        {
            "benchmark": "sitl_flood",
            "target_s": TARGET_S,
            "single_malformed": {
                "trials": len(singles),
                "within_target": sum(t <= TARGET_S for t in singles),
                "max_s": round(max(singles), 4),
            },
            "floods": {
                "trials": len(floods),
                "datagrams": [n for n, _ in floods],
                "within_target": sum(t <= TARGET_S for t in flood_s),
                "max_s": round(max(flood_s), 4),
                "median_s": round(sorted(flood_s)[len(flood_s) // 2], 4),
            },
            "all_within_target": all(t <= TARGET_S for t in singles + flood_s),
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
