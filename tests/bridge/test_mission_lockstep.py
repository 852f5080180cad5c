"""Lockstep SITL missions (issue 4, part 5, lockstep half): `uasnet mission run --lockstep`.

The fleet, its radios and one companion process per UAV over loopback UDP, time moving
only while every companion waits (sitl.lockstep). On demo.yaml with GPS noise and wind
off, a lockstep mission and `uasnet eval --substeps 100` (the world's sub-steps at the
SITL's physics rate, where the companions control) give the same cost in every frame, for
two heuristics and an exported policy file. The default suite flies a short copy (30 frames
at 30 m: a 20 s climb instead of 67 s), the heuristics in one process (threads for the
processes, 2-3 times quicker), the policy file through the CLI (20 frames); the shipped
120-frame demo through the CLI is the `slow` test (and benchmarks/sim_to_sitl.py
--lockstep). Measured (2-CPU VM): identical in all 120 frames for lqca seeds 0-2 and chsa
seeds 0-2; about 30 s of wall time per 120-frame mission (19,000 physics steps). "The same"
holds as long as no event sits on a threshold within the tracks' sub-millimetre difference:
at 20 m, chsa seed 0 has a sensor whose energy is just short in the mission and just enough
in eval at frame 15 (its delivery moves to frame 16). The missions that check no costs fly
at 10 m.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from policies.evaluate import run_episodes
from scenarios import Scenario, load_scenario
from sitl.fleet_radio import FleetRadioConfig
from sitl.model.seeds import episode_seeds
from sitl.radio.frames import FrameRecord
from sitl.records import read_records
from tests.harness.bridge import fly_lockstep
from tests.harness.mission import (
    COST_FIELDS,
    pids_matching,
    quiet_demo,
    run_mission,
    start_mission,
    statustexts,
)
from tests.harness.paths import ROOT
from tests.harness.ports import free_api_block, free_gcs_port, free_udp_block

pytestmark = pytest.mark.timeout(420)
SHORT_FRAMES = 30
LOW_M = 30.0
"""The short missions' altitude: the takeoff climbs at 1.5 m/s (MPC_TKO_SPEED)."""
LOWER_M = 10.0
"""... of those that check no costs."""


def short_demo(tmp_path: Path, frames: int = SHORT_FRAMES, **sections: dict) -> Path:
    """quiet_demo, `frames` frames long, flown at LOW_M."""
    fleet = {"altitude_m": LOW_M, **sections.pop("fleet", {})}
    return quiet_demo(tmp_path, time={"duration_s": float(frames)}, fleet=fleet, **sections)


def assert_equals_eval(
    sc: Scenario,
    records: list[FrameRecord],
    decisions: list[list[dict[str, Any]]],
    policy: str,
    seed: int,
) -> int:
    """A lockstep mission's per-frame costs (its radio's records) are eval's with the world's
    sub-steps at the physics rate, to 1e-9, and each companion's position at each frame start
    (its decision log) is the world's; returns eval's deliveries."""
    substeps = round(sc.time.physics_hz * sc.time.dt_frame_s)
    ev = run_episodes(sc, policy, 1, seed, progress=False, substeps=substeps)
    assert len(records) == sc.frames
    for name in (*COST_FIELDS, "aoi_mean_s"):
        mission_series = np.array([float(getattr(r.result, name)[0]) for r in records])
        np.testing.assert_allclose(mission_series, ev.per_frame[name][0], rtol=0, atol=1e-9,
                                   err_msg=f"{policy} seed {seed}: {name} per frame")  # fmt: skip
    # the tracks agree too: each companion's position at each frame start (from telemetry)
    for k, lines in enumerate(decisions):
        assert len(lines) == sc.frames
        for d in lines:
            truth = ev.positions_ned_m[0, d["frame"], k]
            assert np.abs(np.asarray(d["position_ned_m"]) - truth).max() < 0.05, (k, d["frame"])
    return int(ev.per_frame["delivered"].sum())


def assert_mission_equals_eval(scen: Path, out: Path, policy: str, seed: int) -> int:
    """`uasnet mission run --lockstep`'s outputs in `out` (assert_equals_eval)."""
    sc = load_scenario(scen)
    decisions = [
        [json.loads(x) for x in (out / "decisions" / f"uav_{k}.jsonl").read_text().splitlines()]
        for k in range(sc.fleet.count)
    ]
    return assert_equals_eval(sc, read_records(out / "records.jsonl"), decisions, policy, seed)


@pytest.mark.slow  # the default suite checks the same equality with the exported policies
@pytest.mark.parametrize(("policy", "seed"), [("lqca", 1), ("chsa", 0)])
def test_lockstep_mission_costs_equal_eval_frame_by_frame(
    tmp_path: Path, policy: str, seed: int
) -> None:
    """Two heuristics on a short copy, the mission flown in one process (tests.harness.bridge:
    the fleet, radios, lockstep hub and runners of `uasnet mission run --lockstep`, threads
    for processes) with the mission's seeds: the radio's world seed is eval's first
    episode's. The CLI flies the policy-file mission below, and the slow test both heuristics
    over the whole demo."""
    sc = load_scenario(short_demo(tmp_path))
    radio = FleetRadioConfig(base_port=0, lockstep=True, start="offboard",
                             seed=episode_seeds(seed, 1)[0])  # fmt: skip
    run = fly_lockstep(sc, policy, tmp_path, radio=radio)
    assert not run.errors, run.errors
    assert all(rep.ended == "completed" for rep in run.reports.values())
    decisions = [run.decisions(k) for k in range(sc.fleet.count)]
    assert assert_equals_eval(sc, run.records, decisions, policy, seed) > 100  # data collected


@pytest.mark.slow
@pytest.mark.slow  # the default suite checks the same equality with the exported policies
@pytest.mark.parametrize(("policy", "seed"), [("lqca", 1), ("chsa", 0)])
def test_lockstep_demo_mission_costs_equal_eval_in_all_120_frames(
    tmp_path: Path, policy: str, seed: int
) -> None:
    scen = quiet_demo(tmp_path)
    out = tmp_path / "out"
    run = run_mission(scen, out, "--policy", policy, "--seed", str(seed))
    assert run.returncode == 0, run.stdout + run.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["lockstep"] is True and m["mission"]["failed_companions"] == []
    assert load_scenario(scen).frames == 120
    assert assert_mission_equals_eval(scen, out, policy, seed) > 500  # it did collect data


@pytest.mark.slow  # test_mission_run.py kills a companion mid-mission in the default suite
def test_lockstep_mission_goes_on_when_a_companion_dies(tmp_path: Path) -> None:
    """A companion killed mid-mission is dropped from the lockstep at once: time and the
    radio stop waiting for it, the others fly every frame, its vehicle's failsafe acts."""
    import os
    import signal

    scen = short_demo(tmp_path, frames=15, fleet={"altitude_m": LOWER_M})
    out = tmp_path / "out"
    proc, radio = start_mission(scen, out, uav=1, frames=5)
    victims = pids_matching("companion", f"udpout://127.0.0.1:{radio + 1}")
    assert len(victims) == 1
    os.kill(victims[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1, stdout + stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["failed_companions"] == [1]
    assert m["mission"]["frames_recorded"] == 15
    records = read_records(out / "records.jsonl")
    assert all(r.beaconed[0] and r.beaconed[2] for r in records)
    assert not records[-1].beaconed[1]
    fleet_log = (out / "logs" / "fleet.log").read_text()
    assert "companion of UAV 1 dropped by the mission" in fleet_log
    texts = statustexts(out / "tlogs" / "vehicle_2.tlog")
    assert any("offboard setpoints lost" in t for t in texts), texts


def test_lockstep_mission_with_its_control_port_taken_fails_clearly(tmp_path: Path) -> None:
    import socket

    scen = short_demo(tmp_path, frames=5, fleet={"altitude_m": LOWER_M})
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as squatter:
        squatter.bind(("127.0.0.1", 0))
        port = squatter.getsockname()[1]
        taken = {port}
        api, radio = free_api_block(3, taken), free_udp_block(3, taken)
        run = subprocess.run(
            [sys.executable, "-m", "uasnet", "mission", "run", str(scen), "--lockstep",
             "--out", str(tmp_path / "out"), "--api-base-port", str(api),
             "--gcs-port", str(free_gcs_port(3, taken)), "--radio-base-port", str(radio),
             "--control-port", str(port), "--quiet"],
            capture_output=True, text=True, timeout=120, cwd=ROOT,
        )  # fmt: skip
    assert run.returncode != 0
    assert "Traceback" not in run.stderr
    assert f"lockstep control port to 127.0.0.1:{port}" in run.stdout + run.stderr


def test_lockstep_mission_flies_an_exported_policy_file_as_eval_does(tmp_path: Path) -> None:
    """`uasnet mission run --lockstep` on a short signed copy: a MADRL-SA policy trained by
    `uasnet train` and written by `uasnet export` (a real ONNX file with one network per UAV,
    run by onnxruntime in every companion process) decides exactly as it does in `uasnet
    eval` (the companion's Observation, telemetry + radio, encodes like the world's own),
    every frame's cost is eval's. Signed: network.signing_key_hex set, the fleet refuses
    unsigned messages, the companions sign with the scenario's key, and the mission still
    flies."""
    from tests.learn.conftest import write_config
    from uasnet.cli import main

    scen = short_demo(tmp_path, frames=20, network={"signing_key_hex": "ab" * 32})
    run_dir = tmp_path / "run"
    assert main(["train", str(scen), "--algo", "madrl_sa", "--episodes", "2", "--seed", "2",
                 "--config", str(write_config(tmp_path, share_parameters=False)),
                 "--out", str(run_dir),
                 "--device", "cpu", "--quiet"]) == 0  # fmt: skip
    policy = tmp_path / "exported.onnx"
    assert main(["export", str(run_dir), "--out", str(policy)]) == 0
    out = tmp_path / "out"
    run = run_mission(scen, out, "--policy", str(policy), "--seed", "3")
    assert run.returncode == 0, run.stdout + run.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["lockstep"] is True and m["mission"]["failed_companions"] == []
    assert m["mission"]["frames_recorded"] == 20
    assert assert_mission_equals_eval(scen, out, str(policy), 3) > 0
    records = read_records(out / "records.jsonl")
    sensors = np.array([r.action.sensor[0] for r in records])
    assert (sensors >= 0).any()  # it did schedule sensors


@pytest.mark.slow  # tests/bridge/test_mission_run.py checks SIGTERM in the default suite
def test_sigterm_stops_a_lockstep_mission_and_keeps_partial_results(tmp_path: Path) -> None:
    scen = short_demo(tmp_path, frames=60, fleet={"altitude_m": LOWER_M})
    out = tmp_path / "out"
    proc, _ = start_mission(scen, out, uav=0, frames=3)
    proc.terminate()
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["interrupted"] is True and m["mission"]["lockstep"] is True
    assert 3 <= m["mission"]["frames_recorded"] < 60


def test_lockstep_mission_flies_a_recurrent_mf_hppo_file_as_eval_does(tmp_path: Path) -> None:
    """An MF-HPPO policy (LSTM state as explicit ONNX inputs and outputs) trained by `uasnet
    train` and written by `uasnet export`: each companion's OnnxPolicy carries its UAV's
    state from frame to frame, and the mission's per-frame AoI and tracks are eval's."""
    from tests.bridge.test_mission_stochastic import short_mission_scenario
    from tests.learn.conftest import write_hppo_config
    from uasnet.cli import main

    scen = short_mission_scenario(tmp_path, "aoi")
    run_dir = tmp_path / "run"
    cfg = write_hppo_config(tmp_path, sequence_length=4)
    assert main(["train", str(scen), "--algo", "mf_hppo", "--episodes", "2", "--seed", "2",
                 "--config", str(cfg), "--out", str(run_dir), "--device", "cpu",
                 "--quiet"]) == 0  # fmt: skip
    policy = tmp_path / "mf_hppo.onnx"
    assert main(["export", str(run_dir), "--out", str(policy)]) == 0
    out = tmp_path / "out"
    run = run_mission(scen, out, "--policy", str(policy), "--seed", "3")
    assert run.returncode == 0, run.stdout + run.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["lockstep"] is True and m["mission"]["failed_companions"] == []
    assert_mission_equals_eval(scen, out, str(policy), 3)
    records = read_records(out / "records.jsonl")
    sensors = np.concatenate([np.ravel(r.action.sensor) for r in records])
    assert np.unique(sensors).size > 1  # it chose among sensors
