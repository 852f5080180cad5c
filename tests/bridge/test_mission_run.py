"""`uasnet mission run` end to end: the fleet and one companion per UAV as separate
processes over loopback UDP, metrics with the keys of `uasnet eval`, tlogs, decision logs."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.timeout(180)
SHORT = """
name: short_mission
problem: packet_loss
area: {size_m: [600, 600]}
time: {duration_s: 12}
sensors: {count: 30, seed: 7}
fleet: {count: 3, altitude_m: 20, trajectory: {kind: lawnmower, waypoints: 20}, start: trajectory}
policy: {default: lqca}
run: {seed: 1}
"""


def free_block(n: int) -> int:
    for _ in range(100):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            base = s.getsockname()[1]
        if base + n >= 65000:
            continue
        socks = []
        try:
            for k in range(n):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free port block")


def test_mission_run_writes_metrics_logs_and_tlogs(tmp_path: Path) -> None:
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    out = tmp_path / "out"
    api, radio = free_block(3), free_block(3)
    run = subprocess.run(
        [sys.executable, "-m", "scenarios.cli", "mission", "run", str(scen), "--speedup", "10",
         "--out", str(out), "--api-base-port", str(api), "--gcs-port", str(free_block(1)),
         "--radio-base-port", str(radio), "--quiet"],
        capture_output=True, text=True, timeout=170, cwd=ROOT,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    m = json.loads((out / "metrics.json").read_text())
    keys = ("packet_loss", "overflow_rate", "generated", "delivered", "dropped", "queued_at_end")
    for key in (*keys, "aoi", "per_episode", "resolved_scenario", "versions"):
        assert key in m
    assert m["mission"]["frames_recorded"] == 12 and m["mission"]["failed_companions"] == []
    ep = m["per_episode"][0]
    assert ep["initial_queued"] + ep["generated"] == (
        ep["delivered"] + ep["dropped"] + ep["queued_at_end"]
    )
    assert ep["delivered"] > 0
    for k in range(3):
        lines = (out / "decisions" / f"uav_{k}.jsonl").read_text().splitlines()
        assert len(lines) >= 10
        tlog = out / "tlogs" / f"vehicle_{k + 1}.tlog"
        assert tlog.stat().st_size > 10_000
    for png in ("trajectories.png", "cost.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"


def test_mission_run_refuses_lockstep_clearly(tmp_path: Path) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "scenarios.cli", "mission", "run", "demo", "--lockstep",
         "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert run.returncode == 2 and "not supported yet" in run.stderr
    assert "Traceback" not in run.stderr
