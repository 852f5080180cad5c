"""The companion runner end to end: one companion per UAV (threads here, processes in a
mission) flies a short demo mission against the SITL fleet hosting the sensor radios, over
loopback UDP.

In lockstep (the fleet driven by a LockstepHub, each companion on the bridge's
LockstepClock) a mission is deterministic: every companion decides and beacons in every
frame, and the tests say so exactly. In real time (x10, the link-loss test) how late a
companion wakes up is the machine's business, so that test counts on no beacon making its
window; it checks what the mechanism guarantees instead (tests.harness.radio: every beacon
sent early enough for the fleet's burst bound was counted, every skipped frame had gone
when its scan was asked for), from the fleet's simulated time noted by the companion's
radio client right after each scan request and beacon.
"""

from __future__ import annotations

import json
import math
import re
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from autopilot_bridge.clock import ScaledClock as BridgeClock
from autopilot_bridge.runner import CompanionRunner, DecisionLog, RunnerError, RunnerOptions
from autopilot_bridge.vehicle import Vehicle
from mavproto.px4_modes import Px4Mode
from policies.runtime.loader import load_policy
from scenarios import Scenario, load_scenario, scenario_from_dict
from sitl.clock import ScaledClock
from sitl.fleet import Fleet, FleetConfig
from sitl.fleet_radio import FleetRadioConfig
from sitl.mavlink.params import REAL32
from sitl.model.world import OUTCOME_NAMES, SUCCESS
from tests.harness.bridge import fly_lockstep
from tests.harness.paths import SCENARIO_DIR
from tests.harness.ports import free_udp_block
from tests.harness.radio import TimedRadio, assert_real_time_frames_explained

SPEEDUP = 10.0
pytestmark = pytest.mark.timeout(120)


def short_demo(problem: str = "packet_loss") -> Scenario:
    name = "demo.yaml" if problem == "packet_loss" else "mfhppo_paper.yaml"
    data = load_scenario(SCENARIO_DIR / name).model_dump(mode="json")
    data["time"]["duration_s"] = 12.0
    data["fleet"]["altitude_m"] = 10.0
    data["fleet"]["count"] = 3
    if problem == "aoi":
        data["sensors"]["count"] = 30
        data["fleet"]["start"] = "grid"
    return scenario_from_dict(data)


@pytest.mark.parametrize(
    ("problem", "policy"),
    # the AoI problem's lockstep companions fly in the default suite in
    # tests/bridge/test_mission_lockstep.py (the recurrent MF-HPPO file)
    [
        # the default suite flies the same runner loop in tests/bridge/test_mission_run.py
        pytest.param("packet_loss", "lqca", marks=pytest.mark.slow),
        pytest.param("aoi", "max_aoi", marks=pytest.mark.slow),
    ],
)
def test_companions_fly_a_short_mission(tmp_path: Path, problem: str, policy: str) -> None:
    sc = short_demo(problem)
    run = fly_lockstep(sc, policy, tmp_path, FleetConfig(seed=3))
    assert not run.errors, run.errors
    physics_hz = sc.time.physics_hz
    # lockstep: LOCAL_POSITION_NED at twice the physics rate, so that every step sends one
    assert run.intervals == [round(1e6 / (2 * physics_hz))] * 3
    assert sorted(run.reports) == [0, 1, 2]
    assert [r.frame for r in run.records] == list(range(sc.frames))
    for k, rep in run.reports.items():
        assert rep.frames == sc.frames and rep.missed == 0, (k, rep)
        assert rep.ended == "completed"
        lines = run.decisions(k)
        assert [d["frame"] for d in lines] == list(range(sc.frames))
        assert all(d["uav"] == k for d in lines)
        # it really flew the mission altitude and the decisions reached the radio
        assert all(abs(d["position_ned_m"][2] + sc.fleet.altitude_m) < 3.0 for d in lines)
        for d, r in zip(lines, run.records, strict=True):
            assert r.beaconed[k]
            assert d["sensor"] == int(r.action.sensor[0, k])
            assert d["outcome"] == OUTCOME_NAMES[int(r.result.outcome[0, k])]
            assert d["packets"] == int(r.result.packets[0, k])
    delivered = sum(rep.deliveries for rep in run.reports.values())
    assert delivered > 0
    assert delivered == sum(int((r.result.outcome == SUCCESS).sum()) for r in run.records)


def test_a_radio_for_another_scenario_is_refused(tmp_path: Path) -> None:
    sc = short_demo()
    other = scenario_from_dict({**sc.model_dump(mode="json"), "sensors": {
        **sc.model_dump(mode="json")["sensors"], "count": 12}})  # fmt: skip
    run = fly_lockstep(sc, "chsa", tmp_path, FleetConfig(seed=3), radio_sc=other)
    assert sorted(run.errors) == [0, 1, 2] and not run.reports
    for exc in run.errors.values():
        assert isinstance(exc, RunnerError)
        assert "sensors: radio 12, scenario 30" in str(exc)


def fault_at_first_setpoint(
    blackout_s: float, seen: dict[str, float | Px4Mode]
) -> Callable[[Fleet], None]:
    """An on_tick that blacks out both directions of UAV 0's autopilot link for blackout_s
    from the step in which its first setpoint arrived: the companion has just begun the
    OFFBOARD switch after take-off (it streams for warmup_s before DO_SET_MODE)."""

    def on_tick(f: Fleet) -> None:
        ap = f.autopilots[0]
        if "fault_s" not in seen and math.isfinite(ap.setpoint_time_s):
            f.set_link_fault(0, blackout_s=blackout_s)
            seen["fault_s"], seen["mode"] = f.time_s, ap.mode

    return on_tick


def one_uav_demo() -> Scenario:
    data = short_demo().model_dump(mode="json")
    data["fleet"]["count"] = 1
    return scenario_from_dict(data)


def test_a_climb_longer_than_the_takeoff_timeout_goes_on_while_it_climbs(tmp_path: Path) -> None:
    """takeoff_timeout_s bounds a wait without climbing, not the climb: 8.5 m at PX4's
    MPC_TKO_SPEED of 1.5 m/s take 5.7 s, against a timeout of 3 s (as a SITL that runs behind
    its speed-up climbs slower on the companion's clock)."""
    sc = one_uav_demo()
    run = fly_lockstep(sc, "lqca", tmp_path, FleetConfig(seed=3),
                       options=RunnerOptions(takeoff_timeout_s=3.0))  # fmt: skip
    assert not run.errors, run.errors
    assert run.reports[0].ended == "completed" and run.reports[0].frames == sc.frames


def test_a_climb_that_stalls_is_reported(tmp_path: Path) -> None:
    """At 0.1 m/s the take-off gains 0.5 m in 5 s: more than the 3 s allowed."""
    sc = one_uav_demo()

    def slow_climb(f: Fleet) -> None:
        if f.autopilots[0].p("MPC_TKO_SPEED") != 0.1:
            f.autopilots[0].params.set("MPC_TKO_SPEED", 0.1, REAL32)

    options = RunnerOptions(takeoff_timeout_s=3.0)
    run = fly_lockstep(sc, "lqca", tmp_path, FleetConfig(seed=3), join_s=60.0, options=options,
                       on_tick=slow_climb)  # fmt: skip
    assert not run.reports and isinstance(run.errors[0], RunnerError)
    assert re.fullmatch(
        r"UAV 0 did not reach 10 m after takeoff: it climbed less than 0\.5 m in 3 s, at "
        r"[0-9.]+ m",
        str(run.errors[0]),
    ), run.errors[0]


def test_link_loss_during_the_offboard_switch_is_waited_out(tmp_path: Path) -> None:
    """Lockstep: the link drops for 5 s as the companion starts the OFFBOARD switch after
    take-off. It waits for the heartbeat (link_recovery_s), switches again, and flies every
    frame; the loss is counted as one recovered from."""
    sc = one_uav_demo()
    seen: dict[str, float | Px4Mode] = {}
    run = fly_lockstep(sc, "lqca", tmp_path, FleetConfig(seed=3),
                       on_tick=fault_at_first_setpoint(5.0, seen))  # fmt: skip
    assert not run.errors, run.errors
    # the takeoff's last metres: the companion switches once within 1.5 m of the altitude
    assert seen["mode"] in (Px4Mode.AUTO_TAKEOFF, Px4Mode.AUTO_LOITER)
    rep = run.reports[0]
    assert rep.ended == "completed" and rep.link_losses == 1
    assert rep.frames == sc.frames and rep.missed == 0
    assert [r.frame for r in run.records] == list(range(sc.frames))


def test_a_link_that_stays_lost_during_the_offboard_switch_is_reported(tmp_path: Path) -> None:
    sc = one_uav_demo()
    seen: dict[str, float | Px4Mode] = {}
    run = fly_lockstep(sc, "lqca", tmp_path, FleetConfig(seed=3), join_s=60.0,
                       options=RunnerOptions(link_recovery_s=2.0),
                       on_tick=fault_at_first_setpoint(30.0, seen))  # fmt: skip
    assert not run.reports and isinstance(run.errors[0], RunnerError)
    assert str(run.errors[0]) == (
        "UAV 0: the link to the vehicle was lost while switching it to OFFBOARD after "
        "take-off and did not come back within 2 s; the vehicle is left to its failsafe"
    )


def test_a_link_that_keeps_dropping_during_the_offboard_switch_is_given_up(
    tmp_path: Path,
) -> None:
    """Every new setpoint stream (each try of the switch) meets another 5 s blackout: the
    companion gives up once takeoff_timeout_s has gone since the switch began."""
    sc = one_uav_demo()
    faults: list[float] = []

    def on_tick(f: Fleet) -> None:
        start_s = f.autopilots[0].setpoint_stream_start_s
        if math.isfinite(start_s) and (not faults or start_s > faults[-1]):
            f.set_link_fault(0, blackout_s=5.0)
            faults.append(f.time_s)

    run = fly_lockstep(sc, "lqca", tmp_path, FleetConfig(seed=3), join_s=60.0,
                       options=RunnerOptions(takeoff_timeout_s=20.0), on_tick=on_tick)  # fmt: skip
    assert not run.reports and isinstance(run.errors[0], RunnerError)
    losses = len(faults)  # each came back; after the last, the time was up
    assert losses >= 2
    assert str(run.errors[0]) == (
        "UAV 0: the link to the vehicle kept dropping while switching it to OFFBOARD after "
        f"take-off ({losses} losses in more than 20 s); the vehicle is left to its failsafe"
    )


@pytest.mark.realtime
def test_link_loss_mid_mission_is_survived(tmp_path: Path) -> None:
    """Real time x10: both directions of UAV 0's autopilot link drop for 4 simulated seconds
    from radio frame 5 on: the vehicle's failsafe holds, the companion sees the link go and
    come back, resumes OFFBOARD and flies the rest of the mission."""
    data = short_demo().model_dump(mode="json")
    data["time"]["duration_s"] = 16.0
    data["fleet"]["count"] = 1
    sc = scenario_from_dict(data)
    base = free_udp_block(1)
    cfg = FleetConfig(api_base_port=base, api_local_base=0, gcs_link=False, seed=3)
    fleet = Fleet(sc, cfg, radio=FleetRadioConfig(base_port=0, lockstep=False))
    assert fleet.radio is not None
    blackout_s, probe_s = 4.0, 3.5
    seen: dict[str, float | Px4Mode] = {}

    def on_tick(f: Fleet) -> None:  # the fleet's thread, after every physics step
        assert f.radio is not None
        if "fault_s" not in seen and f.radio.started and f.radio.frame >= 5:
            f.set_link_fault(0, blackout_s=blackout_s)  # the SITL's fault injection, both ways
            seen["fault_s"] = f.time_s
        elif "mode" not in seen and "fault_s" in seen and f.time_s >= seen["fault_s"] + probe_s:
            seen["mode"] = f.autopilots[0].mode

    stop = threading.Event()
    th = threading.Thread(
        target=fleet.run_realtime,
        args=(ScaledClock(SPEEDUP), stop.is_set),
        kwargs={"on_tick": on_tick},
        daemon=True,
    )
    result: dict[str, object] = {}
    host, port = fleet.radio.addresses[0]
    clock = BridgeClock(SPEEDUP)
    radio = TimedRadio(lambda: fleet.time_s, f"udpout://{host}:{port}", sysid=1, clock=clock)

    def companion() -> None:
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
        w.join(timeout=90)
        dropped = fleet.endpoints[0].links[0].stats
        interval_us = fleet.endpoints[0].streams[id(fleet.endpoints[0].links[0])].interval_us(32)
    finally:
        stop.set()
        th.join(timeout=10)
        fleet.close()
    assert "error" not in result, result
    rep = result["report"]
    assert interval_us == 20_000  # real time: the runner's position_hz, 50 Hz
    assert seen["mode"] is Px4Mode.AUTO_LOITER  # the vehicle's own failsafe held it
    assert dropped.dropped_in > 20 and dropped.dropped_out > 50  # 4 s of setpoints, telemetry
    assert rep.link_losses == 1 and rep.ended == "completed"
    assert rep.frames + rep.missed == sc.frames
    lines = [json.loads(x) for x in (tmp_path / "uav0.jsonl").read_text().splitlines()]
    assert [d["frame"] for d in lines] == sorted({d["frame"] for d in lines})
    assert len(lines) == rep.frames
    assert [r.frame for r in fleet.radio.records] == list(range(sc.frames))
    assert_real_time_frames_explained(fleet.radio, 0, radio)
    for d in lines:  # what it logged is what the radio resolved
        r = fleet.radio.records[d["frame"]]
        if r.beaconed[0]:
            assert d["sensor"] == int(r.action.sensor[0, 0]), d
        if d["outcome"] != "no_reply":  # no reply: it waited less than the radio took
            assert d["outcome"] == OUTCOME_NAMES[int(r.result.outcome[0, 0])], d
            assert d["packets"] == int(r.result.packets[0, 0]), d
