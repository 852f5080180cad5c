"""`uasnet mission run` end to end: the fleet and one companion per UAV as separate
processes over loopback UDP, metrics with the keys of `uasnet eval`, tlogs, decision logs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.harness.paths import ROOT
from tests.harness.ports import free_udp_block

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(180)]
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


def test_mission_run_writes_metrics_logs_and_tlogs(tmp_path: Path) -> None:
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    out = tmp_path / "out"
    api, radio = free_udp_block(3), free_udp_block(3)
    run = subprocess.run(
        [sys.executable, "-m", "uasnet", "mission", "run", str(scen), "--speedup", "10",
         "--out", str(out), "--api-base-port", str(api), "--gcs-port", str(free_udp_block(1)),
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


def statustexts(tlog: Path) -> list[str]:
    """Every STATUSTEXT a vehicle sent, from its tlog (pymavlink reads it)."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    texts = []
    while (msg := log.recv_match(type="STATUSTEXT")) is not None:
        texts.append(msg.text)
    return texts


def _pids_matching(*needles: str) -> list[int]:
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if all(n in cmd for n in needles):
            pids.append(int(proc.name))
    return pids


def _start_mission(tmp_path: Path, duration_s: float) -> tuple[subprocess.Popen, Path, int]:
    import time

    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT.replace("duration_s: 12", f"duration_s: {duration_s}"))
    out = tmp_path / "out"
    api, radio = free_udp_block(3), free_udp_block(3)
    proc = subprocess.Popen(
        [sys.executable, "-m", "uasnet", "mission", "run", str(scen), "--speedup", "10",
         "--out", str(out), "--api-base-port", str(api), "--gcs-port", str(free_udp_block(1)),
         "--radio-base-port", str(radio), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    decisions = out / "decisions" / "uav_1.jsonl.partial"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60:
        if decisions.exists() and len(decisions.read_text().splitlines()) >= 4:
            break
        time.sleep(0.1)
    else:
        proc.kill()
        raise AssertionError("the mission never got going")
    return proc, out, radio


def test_a_companion_that_dies_leaves_its_vehicle_to_the_failsafe(tmp_path: Path) -> None:
    import os
    import signal

    proc, out, radio = _start_mission(tmp_path, 25)
    victims = _pids_matching("companion", f"udpout://127.0.0.1:{radio + 1}")
    assert len(victims) == 1
    os.kill(victims[0], signal.SIGKILL)  # the companion computer dies mid-mission
    stdout, stderr = proc.communicate(timeout=150)
    assert proc.returncode == 1, stdout + stderr  # results written, the failure reported
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["failed_companions"] == [1]
    assert m["mission"]["frames_recorded"] == 25  # the others flew the mission to its end
    others = [c for c in m["mission"]["companions"] if c["uav"] != 1]
    assert all(c["exit_code"] == 0 for c in others)
    # vehicle 2 (UAV 1) saw its setpoint stream stop and went to its failsafe
    texts = statustexts(out / "tlogs" / "vehicle_2.tlog")
    assert any("offboard setpoints lost" in t for t in texts), texts


def test_sigterm_stops_the_mission_and_keeps_partial_results(tmp_path: Path) -> None:
    proc, out, _ = _start_mission(tmp_path, 60)
    proc.terminate()
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["interrupted"] is True
    assert 3 <= m["mission"]["frames_recorded"] < 60
    assert (out / "tlogs" / "vehicle_1.tlog").stat().st_size > 0
