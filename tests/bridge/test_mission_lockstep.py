"""Lockstep SITL missions (issue 4, part 5, lockstep half): `uasnet mission run --lockstep`.

The fleet, its radios and one companion process per UAV over loopback UDP, time moving
only while every companion waits (sitl.lockstep). On demo.yaml with GPS noise and wind
off, a lockstep mission and `uasnet eval --substeps 100` (the world's sub-steps at the
SITL's physics rate, where the companions control) give the same cost in every frame, for
two heuristics. Measured (2-CPU VM): identical in all 120 frames for lqca seeds 0-2 and
chsa seeds 0-2; about 30 s of wall time per 120-frame mission (19,000 physics steps).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from policies.evaluate import run_episodes
from scenarios import load_scenario
from sitl.fleet_radio import read_records
from tests.harness.paths import ROOT
from tests.harness.ports import free_udp_block

pytestmark = pytest.mark.timeout(420)
COST_FIELDS = ("fading_loss", "overflow", "delivered", "transmissions", "collisions")


def quiet_demo(tmp_path: Path, **time: float) -> Path:
    """demo.yaml with GPS noise and wind off (the SITL's wind is not the world's draws)."""
    data = yaml.safe_load((ROOT / "scenarios" / "demo.yaml").read_text())
    data["fleet"].update(gps_noise_m=0.0, wind_sigma_m_sqrt_s=0.0)
    data["time"].update(time)
    path = tmp_path / "demo_quiet.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def mission(
    scen: Path, out: Path, *extra: str, timeout: float = 400
) -> subprocess.CompletedProcess:
    taken: set[int] = set()
    api, radio = free_udp_block(3, taken), free_udp_block(3, taken)
    gcs, control = free_udp_block(1, taken), free_udp_block(1, taken)
    return subprocess.run(
        [sys.executable, "-m", "uasnet", "mission", "run", str(scen), "--lockstep",
         "--out", str(out), "--api-base-port", str(api), "--gcs-port", str(gcs),
         "--radio-base-port", str(radio), "--control-port", str(control), "--quiet", *extra],
        capture_output=True, text=True, timeout=timeout, cwd=ROOT,
    )  # fmt: skip


def start_mission(
    scen: Path, out: Path, uav: int, frames: int
) -> tuple[subprocess.Popen[str], int]:
    """A lockstep mission in the background, returned once UAV `uav` has decided `frames`
    frames; also the radio base port (companion k talks to radio_base + k)."""
    import time

    taken: set[int] = set()
    api, radio = free_udp_block(3, taken), free_udp_block(3, taken)
    gcs, control = free_udp_block(1, taken), free_udp_block(1, taken)
    proc = subprocess.Popen(
        [sys.executable, "-m", "uasnet", "mission", "run", str(scen), "--lockstep",
         "--out", str(out), "--api-base-port", str(api), "--gcs-port", str(gcs),
         "--radio-base-port", str(radio), "--control-port", str(control), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    partial = out / "decisions" / f"uav_{uav}.jsonl.partial"
    t0 = time.monotonic()
    while not (partial.exists() and len(partial.read_text().splitlines()) >= frames):
        if time.monotonic() - t0 > 90 or proc.poll() is not None:
            proc.kill()
            raise AssertionError("the mission never got going")
        time.sleep(0.05)
    return proc, radio


@pytest.mark.parametrize(("policy", "seed"), [("lqca", 1), ("chsa", 0)])
def test_lockstep_mission_costs_equal_eval_frame_by_frame(
    tmp_path: Path, policy: str, seed: int
) -> None:
    scen = quiet_demo(tmp_path)
    out = tmp_path / "out"
    run = mission(scen, out, "--policy", policy, "--seed", str(seed))
    assert run.returncode == 0, run.stdout + run.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["lockstep"] is True and m["mission"]["failed_companions"] == []

    sc = load_scenario(scen)
    substeps = round(sc.time.physics_hz * sc.time.dt_frame_s)
    ev = run_episodes(sc, policy, 1, seed, progress=False, substeps=substeps)
    records = read_records(out / "records.jsonl")
    assert len(records) == sc.frames == 120
    for name in (*COST_FIELDS, "aoi_mean_s"):
        mission_series = np.array([float(getattr(r.result, name)[0]) for r in records])
        np.testing.assert_allclose(mission_series, ev.per_frame[name][0], rtol=0, atol=1e-9,
                                   err_msg=f"{policy} seed {seed}: {name} per frame")  # fmt: skip
    assert ev.per_frame["delivered"].sum() > 500  # a mission that did collect data

    # the tracks agree too: each companion's position at each frame start (from telemetry)
    for k in range(sc.fleet.count):
        for line in (out / "decisions" / f"uav_{k}.jsonl").read_text().splitlines():
            d = json.loads(line)
            truth = ev.positions_ned_m[0, d["frame"], k]
            assert np.abs(np.asarray(d["position_ned_m"]) - truth).max() < 0.05, (k, d["frame"])


def test_lockstep_mission_goes_on_when_a_companion_dies(tmp_path: Path) -> None:
    """A companion killed mid-mission is dropped from the lockstep at once: time and the
    radio stop waiting for it, the others fly every frame, its vehicle's failsafe acts."""
    import os
    import signal

    scen = quiet_demo(tmp_path, duration_s=30.0)
    out = tmp_path / "out"
    proc, radio = start_mission(scen, out, uav=1, frames=5)
    from tests.bridge.test_mission_run import _pids_matching, statustexts

    victims = _pids_matching("companion", f"udpout://127.0.0.1:{radio + 1}")
    assert len(victims) == 1
    os.kill(victims[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1, stdout + stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["failed_companions"] == [1]
    assert m["mission"]["frames_recorded"] == 30
    records = read_records(out / "records.jsonl")
    assert all(r.beaconed[0] and r.beaconed[2] for r in records)
    assert not records[-1].beaconed[1]
    fleet_log = (out / "logs" / "fleet.log").read_text()
    assert "companion of UAV 1 dropped by the mission" in fleet_log
    texts = statustexts(out / "tlogs" / "vehicle_2.tlog")
    assert any("offboard setpoints lost" in t for t in texts), texts


def test_lockstep_mission_with_its_control_port_taken_fails_clearly(tmp_path: Path) -> None:
    import socket

    scen = quiet_demo(tmp_path, duration_s=5.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as squatter:
        squatter.bind(("127.0.0.1", 0))
        port = squatter.getsockname()[1]
        taken = {port}
        api, radio = free_udp_block(3, taken), free_udp_block(3, taken)
        run = subprocess.run(
            [sys.executable, "-m", "uasnet", "mission", "run", str(scen), "--lockstep",
             "--out", str(tmp_path / "out"), "--api-base-port", str(api),
             "--gcs-port", str(free_udp_block(1, taken)), "--radio-base-port", str(radio),
             "--control-port", str(port), "--quiet"],
            capture_output=True, text=True, timeout=120, cwd=ROOT,
        )  # fmt: skip
    assert run.returncode != 0
    assert "Traceback" not in run.stderr
    assert f"lockstep control port to 127.0.0.1:{port}" in run.stdout + run.stderr


def test_lockstep_mission_flies_an_exported_policy_file_as_eval_does(tmp_path: Path) -> None:
    """A real ONNX file, run by onnxruntime in every companion process, decides exactly as it
    does in `uasnet eval`: the companion's Observation (telemetry + radio) encodes like the
    world's own."""
    from tests.policy_files import write_linear_policy

    scen = quiet_demo(tmp_path, duration_s=20.0)
    sc = load_scenario(scen)
    policy = write_linear_policy(tmp_path / "linear.onnx", sc, seed=7).path
    out = tmp_path / "out"
    run = mission(scen, out, "--policy", str(policy), "--seed", "3")
    assert run.returncode == 0, run.stdout + run.stderr
    substeps = round(sc.time.physics_hz * sc.time.dt_frame_s)
    ev = run_episodes(sc, str(policy), 1, 3, progress=False, substeps=substeps)
    records = read_records(out / "records.jsonl")
    assert len(records) == 20
    sensors = np.array([r.action.sensor[0] for r in records])
    assert (sensors >= 0).any()  # it did schedule sensors
    for name in (*COST_FIELDS, "aoi_mean_s"):
        got = np.array([float(getattr(r.result, name)[0]) for r in records])
        np.testing.assert_allclose(got, ev.per_frame[name][0], rtol=0, atol=1e-9, err_msg=name)


def test_sigterm_stops_a_lockstep_mission_and_keeps_partial_results(tmp_path: Path) -> None:

    scen = quiet_demo(tmp_path, duration_s=60.0)
    out = tmp_path / "out"
    proc, _ = start_mission(scen, out, uav=0, frames=3)
    proc.terminate()
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["interrupted"] is True and m["mission"]["lockstep"] is True
    assert 3 <= m["mission"]["frames_recorded"] < 60


def test_a_signed_mission_signs_every_companion_link(tmp_path: Path) -> None:
    """network.signing_key_hex set: the fleet refuses unsigned messages, the companions sign
    with the scenario's key (`--signing-key` overrides it), the mission flies."""
    data = yaml.safe_load(quiet_demo(tmp_path, duration_s=5.0).read_text())
    data["network"] = {"signing_key_hex": "ab" * 32}
    scen = tmp_path / "signed.yaml"
    scen.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    run = mission(scen, out)
    assert run.returncode == 0, run.stdout + run.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["frames_recorded"] == 5 and m["mission"]["failed_companions"] == []
