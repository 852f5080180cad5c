"""`uasnet mission run` end to end in real time (x4): the fleet and one companion per UAV as
separate processes over loopback UDP, metrics with the keys of `uasnet eval`, tlogs, decision
logs.

x4, not faster: a companion's link watchdog runs on its x4 clock, so the vehicle's 3 s of
heartbeat timeout are 0.75 s of wall time. At x10 (0.3 s), with two trainings beside the
suite, the fleet fell behind to x3.4-x4.8 and a companion lost its link during take-off
(which ended it then; the runner now waits such a loss out, as mid-mission). The tests take
as long at x4: process start-up, not flight, is most of their time."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sitl.records import read_records
from tests.harness.mission import pids_matching, run_mission, start_mission, statustexts

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(180)]
SPEEDUP = "4"
SHORT = """
name: short_mission
problem: packet_loss
area: {size_m: [600, 600]}
time: {duration_s: 12}
sensors: {count: 30, seed: 7}
fleet: {count: 3, altitude_m: 10, trajectory: {kind: lawnmower, waypoints: 20}, start: trajectory}
policy: {default: lqca}
run: {seed: 1}
"""


def short_scenario(tmp_path: Path, duration_s: float = 12) -> Path:
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT.replace("duration_s: 12", f"duration_s: {duration_s}"))
    return scen


def test_mission_run_writes_metrics_logs_and_tlogs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run = run_mission(short_scenario(tmp_path), out, "--speedup", SPEEDUP, lockstep=False,
                      timeout=170)  # fmt: skip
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
    records = read_records(out / "records.jsonl")
    assert [r.frame for r in records] == list(range(12))
    assert ep["delivered"] == sum(int(r.result.delivered[0]) for r in records)
    for k in range(3):
        # real time: a companion that falls behind skips a frame (how often is the machine's
        # business: tests/bridge/test_runner_mission.py holds that to the mechanism); each
        # frame the radio counted UAV k's beacon in is one it decided, with that sensor
        lines = [
            json.loads(x) for x in (out / "decisions" / f"uav_{k}.jsonl").read_text().splitlines()
        ]
        decided = {d["frame"]: d for d in lines}
        assert lines and len(decided) == len(lines) and set(decided) <= set(range(12))
        for r in records:
            if r.beaconed[k]:
                assert int(r.action.sensor[0, k]) == decided[r.frame]["sensor"], (k, r.frame)
        tlog = out / "tlogs" / f"vehicle_{k + 1}.tlog"
        assert tlog.stat().st_size > 10_000
    for png in ("trajectories.png", "cost.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"


def test_a_companion_that_dies_leaves_its_vehicle_to_the_failsafe(tmp_path: Path) -> None:
    import os
    import signal

    out = tmp_path / "out"
    proc, radio = start_mission(short_scenario(tmp_path, 15), out, 1, 4, "--speedup", SPEEDUP,
                                lockstep=False)  # fmt: skip
    victims = pids_matching("companion", f"udpout://127.0.0.1:{radio + 1}")
    assert len(victims) == 1
    os.kill(victims[0], signal.SIGKILL)  # the companion computer dies mid-mission
    stdout, stderr = proc.communicate(timeout=150)
    assert proc.returncode == 1, stdout + stderr  # results written, the failure reported
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["failed_companions"] == [1]
    assert m["mission"]["frames_recorded"] == 15  # the others flew the mission to its end
    others = [c for c in m["mission"]["companions"] if c["uav"] != 1]
    assert all(c["exit_code"] == 0 for c in others)
    # vehicle 2 (UAV 1) saw its setpoint stream stop and went to its failsafe
    texts = statustexts(out / "tlogs" / "vehicle_2.tlog")
    assert any("offboard setpoints lost" in t for t in texts), texts


def test_sigterm_stops_the_mission_and_keeps_partial_results(tmp_path: Path) -> None:
    out = tmp_path / "out"
    # 600 frames: 2.5 minutes of real time at x4 left when SIGTERM comes after frame 4, and
    # the fleet is told to stop at once (not after the companions), so the episode cannot
    # finish on its own meanwhile
    proc, _ = start_mission(short_scenario(tmp_path, 600), out, 1, 4, "--speedup", SPEEDUP,
                            lockstep=False)  # fmt: skip
    proc.terminate()
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["interrupted"] is True
    assert 3 <= m["mission"]["frames_recorded"] < 600
    assert (out / "tlogs" / "vehicle_1.tlog").stat().st_size > 0
