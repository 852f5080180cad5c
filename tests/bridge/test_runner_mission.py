"""The companion runner end to end: one companion per UAV (threads here, processes in a
mission) flies a short demo mission against the SITL fleet hosting the sensor radios, in
real time x10, over loopback UDP."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from autopilot_bridge.clock import ScaledClock as BridgeClock
from autopilot_bridge.radio import RadioClient
from autopilot_bridge.runner import CompanionRunner, DecisionLog, RunnerError, RunnerOptions
from autopilot_bridge.vehicle import Vehicle
from policies.runtime.loader import load_policy
from scenarios import load_scenario, scenario_from_dict
from sitl.clock import ScaledClock
from sitl.fleet import Fleet, FleetConfig
from sitl.fleet_radio import FleetRadioConfig
from tests.harness.paths import SCENARIO_DIR
from tests.harness.ports import free_udp_block

SPEEDUP = 10.0
POSITION_HZ = 20.0
"""Below the runner's 50 Hz default: here the fleet and three companions share one process
(threads) and so one GIL, where a mission gives each its own process."""
pytestmark = pytest.mark.timeout(120)


def short_demo(problem: str = "packet_loss"):
    name = "demo.yaml" if problem == "packet_loss" else "mfhppo_paper.yaml"
    data = load_scenario(SCENARIO_DIR / name).model_dump(mode="json")
    data["time"]["duration_s"] = 12.0
    data["fleet"]["altitude_m"] = 20.0
    data["fleet"]["count"] = 3
    if problem == "aoi":
        data["sensors"]["count"] = 30
        data["fleet"]["start"] = "grid"
    return scenario_from_dict(data)


def fly(sc, policy: str, tmp_path: Path, radio_sc=None):
    base = free_udp_block(sc.fleet.count)
    cfg = FleetConfig(api_base_port=base, api_local_base=0, gcs_link=False, seed=3)
    fleet = Fleet(radio_sc or sc, cfg, radio=FleetRadioConfig(base_port=0, lockstep=False))
    stop = threading.Event()
    th = threading.Thread(
        target=fleet.run_realtime, args=(ScaledClock(SPEEDUP), stop.is_set), daemon=True
    )
    reports, errors = {}, {}

    def companion(k: int) -> None:
        clock = BridgeClock(SPEEDUP)
        host, port = fleet.radio.addresses[k]
        radio = RadioClient(f"udpout://{host}:{port}", sysid=1 + k, clock=clock)
        try:
            with Vehicle.connect(f"udpin://127.0.0.1:{base + k}", timeout_s=20, clock=clock) as v:
                runner = CompanionRunner(
                    sc, k, v, radio, load_policy(policy, sc), clock,
                    DecisionLog(tmp_path / f"uav{k}.jsonl"),
                    RunnerOptions(position_hz=POSITION_HZ),
                )  # fmt: skip
                reports[k] = runner.run()
        except Exception as exc:  # reported by the test below
            errors[k] = exc
        finally:
            radio.close()

    th.start()
    workers = [threading.Thread(target=companion, args=(k,)) for k in range(sc.fleet.count)]
    try:
        for w in workers:
            w.start()
        for w in workers:
            w.join(timeout=90)
    finally:
        stop.set()
        th.join(timeout=10)
        records = list(fleet.radio.records)
        # what each vehicle's API link streams LOCAL_POSITION_NED (32) at, in microseconds
        intervals = [ep.streams[id(ep.links[0])].interval_us(32) for ep in fleet.endpoints]
        fleet.close()
    return reports, errors, records, intervals


@pytest.mark.parametrize(("problem", "policy"), [("packet_loss", "lqca"), ("aoi", "max_aoi")])
def test_companions_fly_a_short_mission(tmp_path: Path, problem: str, policy: str) -> None:
    sc = short_demo(problem)
    reports, errors, records, intervals = fly(sc, policy, tmp_path)
    assert not errors, errors
    assert intervals == [50_000] * 3  # the runner asked for its position at POSITION_HZ
    assert sorted(reports) == [0, 1, 2]
    for k, rep in reports.items():
        # real time: a companion that falls behind skips a frame rather than deciding late
        assert rep.frames + rep.missed == sc.frames and rep.missed <= 2, (k, rep)
        assert rep.ended == "completed"
        lines = [json.loads(x) for x in (tmp_path / f"uav{k}.jsonl").read_text().splitlines()]
        frames = [d["frame"] for d in lines]
        assert len(frames) == rep.frames and frames == sorted(set(frames))
        assert frames[-1] == sc.frames - 1
        assert all(d["uav"] == k for d in lines)
        # it really flew the mission altitude and the decisions reached the radio
        assert all(abs(d["position_ned_m"][2] + sc.fleet.altitude_m) < 3.0 for d in lines)
    assert len(records) == sc.frames
    beaconed = sum(int(sum(r.beaconed)) for r in records)
    assert beaconed >= 0.8 * sc.frames * sc.fleet.count  # real time: a late beacon may miss
    delivered = sum(rep.deliveries for rep in reports.values())
    assert delivered > 0
    assert delivered == sum(int((r.result.outcome == 1).sum()) for r in records)


def test_a_radio_for_another_scenario_is_refused(tmp_path: Path) -> None:
    sc = short_demo()
    other = scenario_from_dict({**sc.model_dump(mode="json"), "sensors": {
        **sc.model_dump(mode="json")["sensors"], "count": 12}})  # fmt: skip
    reports, errors, _, _ = fly(sc, "chsa", tmp_path, radio_sc=other)
    assert sorted(errors) == [0, 1, 2] and not reports
    for exc in errors.values():
        assert isinstance(exc, RunnerError)
        assert "sensors: radio 12, scenario 30" in str(exc)


def test_link_loss_mid_mission_is_survived(tmp_path: Path) -> None:
    """Both directions of UAV 0's autopilot link drop for 4 simulated seconds: the vehicle's
    failsafe holds, the companion sees the link go and come back, resumes OFFBOARD and flies
    the rest of the mission."""
    import time

    data = short_demo().model_dump(mode="json")
    data["time"]["duration_s"] = 25.0
    data["fleet"]["count"] = 1
    sc = scenario_from_dict(data)
    base = free_udp_block(1)
    cfg = FleetConfig(api_base_port=base, api_local_base=0, gcs_link=False, seed=3)
    fleet = Fleet(sc, cfg, radio=FleetRadioConfig(base_port=0, lockstep=False))
    stop = threading.Event()
    th = threading.Thread(
        target=fleet.run_realtime, args=(ScaledClock(SPEEDUP), stop.is_set), daemon=True
    )
    result: dict[str, object] = {}

    def companion() -> None:
        clock = BridgeClock(SPEEDUP)
        host, port = fleet.radio.addresses[0]
        radio = RadioClient(f"udpout://{host}:{port}", sysid=1, clock=clock)
        try:
            with Vehicle.connect(f"udpin://127.0.0.1:{base}", timeout_s=20, clock=clock) as v:
                runner = CompanionRunner(sc, 0, v, radio, load_policy("lqca", sc), clock,
                                         DecisionLog(tmp_path / "uav0.jsonl"))  # fmt: skip
                result["report"] = runner.run()
        except Exception as exc:
            result["error"] = exc
        finally:
            radio.close()

    th.start()
    w = threading.Thread(target=companion)
    w.start()
    try:
        partial = tmp_path / "uav0.jsonl.partial"
        t0 = time.monotonic()
        while not (partial.exists() and len(partial.read_text().splitlines()) >= 5):
            assert time.monotonic() - t0 < 60, "the mission never got going"
            time.sleep(0.02)
        fleet.set_link_fault(0, blackout_s=4.0)  # the SITL's fault injection, both ways
        time.sleep(3.5 / SPEEDUP)
        mode_during = fleet.autopilots[0].mode.name
        w.join(timeout=90)
        dropped = fleet.endpoints[0].links[0].stats
    finally:
        stop.set()
        th.join(timeout=10)
        fleet.close()
    assert "error" not in result, result
    rep = result["report"]
    assert mode_during == "AUTO_LOITER"  # the vehicle's own failsafe held it
    assert dropped.dropped_in > 20 and dropped.dropped_out > 50  # 4 s of setpoints, telemetry
    assert rep.link_losses == 1 and rep.ended == "completed"
    assert rep.frames + rep.missed == sc.frames
