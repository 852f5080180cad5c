"""The SITL fleet hosting the sensor radios: one process, vehicles and radios, over loopback UDP.

Companions are the bridge's RadioClient + Knowledge + a heuristic policy, one thread per UAV;
the vehicles are armed and taken off through the fleet's autopilot API."""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import pytest
import yaml

from autopilot_bridge.knowledge import Knowledge
from autopilot_bridge.radio import BeaconArgs, RadioClient, ScanReport, exchange
from mavproto.px4_modes import Px4Mode
from policies.runtime.loader import load_policy
from scenarios import Scenario, load_scenario
from sitl.clock import ScaledClock
from sitl.fleet import Fleet, FleetConfig, FleetError
from sitl.fleet_radio import FleetRadioConfig
from sitl.model.world import FrameResult
from sitl.radio.frames import FrameRecord
from sitl.records import read_records, record_to_dict, write_records
from tests.harness.paths import ROOT
from tests.harness.ports import free_api_block, free_gcs_port, free_udp_block, free_udp_port
from tests.harness.radio import TimedRadio, assert_real_time_frames_explained

ALTITUDE_M = 12.0
FRAMES = 12
POLICY = "lqca"


def short_demo(frames: int = FRAMES, altitude_m: float = ALTITUDE_M) -> Scenario:
    """demo.yaml (3 UAVs, 30 sensors), `frames` frames, a low mission altitude (quick takeoff)."""
    sc = load_scenario(ROOT / "scenarios" / "demo.yaml")
    return sc.model_copy(
        update={
            "time": sc.time.model_copy(update={"duration_s": frames * sc.time.dt_frame_s}),
            "fleet": sc.fleet.model_copy(update={"altitude_m": altitude_m}),
        }
    )


def make_fleet(sc: Scenario, **radio: object) -> Fleet:
    radio.setdefault("base_port", 0)
    radio.setdefault("strict", True)
    config = FleetConfig.from_scenario(
        sc,
        api_base_port=free_udp_block(sc.fleet.count),
        api_local_base=0,
        gcs_port=free_udp_port(),
        gcs_local_base=0,
        tlog_dir=None,
        strict=True,
    )
    return Fleet(sc, config, radio=FleetRadioConfig(**radio))  # type: ignore[arg-type]


def take_off(fleet: Fleet) -> None:
    """Arm and take off every vehicle to the mission altitude (the autopilot API)."""
    for ap in fleet.autopilots:
        ap.params.set("COM_DISARM_PRFLT", -1.0, 9)
        assert ap.arm(force=True)[0] == 0
        alt = ap.area_home.alt_m + fleet.scenario.fleet.altitude_m
        assert ap.takeoff(alt, math.nan, math.nan)[0] == 0


@dataclass
class Companions:
    """One companion thread per UAV: survey, then per frame scan -> policy -> beacon -> ACK."""

    fleet: Fleet
    seed: int
    frames: int
    timeout_s: float = 2.0
    timed: bool = False
    """Radio clients that note the fleet's time after each send (tests.harness.radio)."""
    failures: list[BaseException] = field(default_factory=list)
    exchanged: list[int] = field(default_factory=list)
    threads: list[threading.Thread] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)
    clients: list[RadioClient] = field(default_factory=list)

    def start(self) -> None:
        assert self.fleet.radio is not None
        fleet = self.fleet
        for i, (h, p) in enumerate(fleet.radio.addresses):
            url = f"udpout://{h}:{p}"
            c = (
                TimedRadio(lambda: fleet.time_s, url, sysid=1 + i, timeout_s=self.timeout_s)
                if self.timed
                else RadioClient(url, sysid=1 + i, timeout_s=self.timeout_s)
            )
            self.clients.append(c)
            th = threading.Thread(target=self._run, args=(i, c), daemon=True)
            self.threads.append(th)
            self.exchanged.append(0)
        for th in self.threads:
            th.start()

    def _run(self, i: int, c: RadioClient) -> None:
        sc = self.fleet.scenario
        try:
            survey = None
            while survey is None and not self.stop.is_set():
                survey = c.survey()
            if survey is None:
                return
            assert survey.uav_index == i
            know = Knowledge(survey)
            pol = load_policy(POLICY, sc)
            pol.reset(self.seed)
            k = 0
            while k < self.frames and not self.stop.is_set():

                def decide(scan: ScanReport) -> BeaconArgs:
                    pos, vel = (
                        self.fleet.position_ned_m[i],
                        self.fleet.velocity_ned_m_s[i],
                    )  # own telemetry: truth
                    obs = know.observation(scan, pos, vel)
                    return BeaconArgs.from_action(pol.act(obs))

                ex = exchange(c, k, decide, know.on_data)
                if ex is None:  # the episode has not started yet (or a lost frame)
                    continue
                k = ex.scan.frame + 1
                self.exchanged[i] += 1
        except BaseException as exc:
            self.failures.append(exc)
        finally:
            c.close()

    def join(self) -> None:
        self.stop.set()
        for th in self.threads:
            th.join(10.0)
        if self.failures:
            raise self.failures[0]


def lockstep_mission(sc: Scenario, seed: int = 5) -> tuple[list[FrameRecord], dict[str, float]]:
    """Take off, let the radio start itself at altitude, fly every frame in lockstep."""
    fleet = make_fleet(sc, lockstep=True, start="airborne", seed=seed)
    comps = Companions(fleet, seed, sc.frames)
    info: dict[str, float] = {}
    try:
        assert fleet.radio is not None
        comps.start()
        take_off(fleet)
        deadline = time.monotonic() + 25.0
        while not fleet.radio.started:  # step by step: stop exactly at the episode start
            assert fleet.tick()
            assert fleet.time_s < 60.0, "the vehicles never reached the mission altitude"
        assert fleet.radio.start_time_s == fleet.time_s
        info["start_s"] = fleet.time_s
        info["start_alt_m"] = float(-fleet.position_ned_m[:, 2].max())
        ticks0 = fleet.stats.ticks
        while not fleet.radio.done:  # each call: wait for the beacons, then one frame of time
            assert time.monotonic() < deadline, "lockstep mission did not finish"
            fleet.run_for(sc.time.dt_frame_s, radio_wait_s=2.0)
        info["ticks"] = fleet.stats.ticks - ticks0
        info["end_s"] = fleet.time_s
        info["missed"] = fleet.radio.endpoint.stats.missed_beacons
        comps.join()
        records = list(fleet.radio.records)
    finally:
        comps.stop.set()
        fleet.close()
    return records, info


@pytest.fixture(scope="module")
def lockstep_runs() -> tuple[list[tuple[list[FrameRecord], dict[str, float]]], Scenario]:
    sc = short_demo()
    return [lockstep_mission(sc), lockstep_mission(sc)], sc


@pytest.mark.timeout(40)
def test_lockstep_fleet_radio_resolves_every_frame(lockstep_runs) -> None:
    runs, sc = lockstep_runs
    records, info = runs[0]
    assert len(records) == sc.frames
    assert [r.frame for r in records] == list(range(sc.frames))
    assert [r.time_s for r in records] == pytest.approx(
        [k * sc.time.dt_frame_s for k in range(sc.frames)]
    )
    assert all(all(r.beaconed) for r in records) and info["missed"] == 0
    # the episode started by itself once every vehicle was up
    assert info["start_s"] > 0 and info["start_alt_m"] >= ALTITUDE_M - 1.0
    # a frame is exactly dt_frame * physics_hz physics steps (boundaries on the nearest step)
    steps = round(sc.time.dt_frame_s * sc.time.physics_hz)
    assert info["ticks"] == steps * sc.frames
    n = sc.fleet.count
    for r in records:
        assert r.action.sensor.shape == (1, n)
        for f in fields(FrameResult):
            v = getattr(r.result, f.name)
            assert v.shape[0] == 1 and np.all(np.isfinite(v)), f.name
        assert r.result.outcome.shape == (1, n) and r.result.packets.shape == (1, n)
    delivered = sum(int(r.result.delivered[0]) for r in records)
    assert delivered > 0  # the policy collects data from the hovering fleet
    assert sum(int(r.result.transmissions[0]) for r in records) > 0


@pytest.mark.timeout(40)
def test_lockstep_fleet_radio_is_deterministic(lockstep_runs) -> None:
    runs, _ = lockstep_runs
    (a, ia), (b, ib) = runs
    assert [record_to_dict(r) for r in a] == [record_to_dict(r) for r in b]
    assert ia["start_s"] == ib["start_s"] and ia["end_s"] == ib["end_s"]


@pytest.mark.timeout(20)
def test_records_file_round_trip(lockstep_runs, tmp_path: Path) -> None:
    records = lockstep_runs[0][0][0]
    path = tmp_path / "sub" / "records.jsonl"
    write_records(path, records)
    lines = path.read_text().splitlines()
    assert len(lines) == len(records)
    first = json.loads(lines[0])
    assert set(first) == {"frame", "time_s", "beaconed", "action", "result"}
    assert set(first["result"]) == {f.name for f in fields(FrameResult)}
    back = read_records(path)
    assert [record_to_dict(r) for r in back] == [record_to_dict(r) for r in records]
    for r, s in zip(back, records, strict=True):
        for f in fields(FrameResult):
            assert getattr(r.result, f.name).dtype == getattr(s.result, f.name).dtype
    assert [p.name for p in path.parent.iterdir()] == ["records.jsonl"]  # no temp file left


@pytest.mark.timeout(20)
def test_lockstep_run_for_returns_early_while_a_frame_is_held(tmp_path: Path) -> None:
    sc = short_demo(frames=3)
    out = tmp_path / "rec.jsonl"
    fleet = make_fleet(sc, lockstep=True, start="manual", records_path=out)
    try:
        radio = fleet.radio
        assert radio is not None and not radio.started
        assert fleet.run_for(0.5) == pytest.approx(0.5)  # no episode yet: time runs freely
        radio.start_episode()
        assert fleet.held
        t = fleet.time_s
        assert fleet.run_for(2.0) == 0.0 and fleet.time_s == t  # frame 0 waits for beacons
        t0 = time.monotonic()
        assert not fleet.await_radio(0.2)  # bounded wait, still held
        assert time.monotonic() - t0 >= 0.2  # it did wait (the test's timeout bounds it)
        # every UAV beacons 'none': the frame resolves, time runs to the next frame start
        cs = [
            RadioClient(f"udpout://{h}:{p}", sysid=1 + i, timeout_s=2.0)
            for i, (h, p) in enumerate(radio.addresses)
        ]
        try:
            for k in range(sc.frames):
                for c in cs:
                    c.beacon(k, -1, 1)
                advanced = fleet.run_for(10.0)  # the beacons are in the sockets already
                if k < sc.frames - 1:
                    assert advanced == pytest.approx(sc.time.dt_frame_s)
                    assert fleet.held and radio.frame == k + 1
            assert radio.done and not fleet.held
            assert fleet.run_for(1.0) == pytest.approx(1.0)  # episode over: free again
        finally:
            for c in cs:
                c.close()
        assert [r.beaconed for r in radio.records] == [(True,) * sc.fleet.count] * sc.frames
        assert out.exists() and len(read_records(out)) == sc.frames  # written at the end
    finally:
        fleet.close()
    assert fleet.radio is not None and len(fleet.radio.records) == sc.frames  # still readable


@pytest.mark.timeout(30)
@pytest.mark.realtime
def test_realtime_fleet_hosts_radio() -> None:
    """Real time x5: the frames resolve by themselves; what the companions beaconed in time
    is counted, a frame is skipped only when it had gone (tests.harness.radio)."""
    sc = short_demo(frames=8, altitude_m=6.0)
    fleet = make_fleet(sc, lockstep=False, start="airborne", seed=3)
    comps = Companions(fleet, 3, sc.frames, timeout_s=1.0, timed=True)
    errors: list[BaseException] = []
    stop = threading.Event()
    assert fleet.radio is not None
    radio = fleet.radio

    def body() -> None:
        try:
            fleet.run_realtime(ScaledClock(5.0, start_s=fleet.time_s), stop.is_set)
        except BaseException as exc:
            errors.append(exc)

    th = threading.Thread(target=body, daemon=True)
    try:
        comps.start()
        take_off(fleet)
        th.start()
        deadline = time.monotonic() + 20.0
        while not radio.done and time.monotonic() < deadline and th.is_alive():
            time.sleep(0.05)
        assert radio.done, f"realtime mission did not finish (t = {fleet.time_s:.1f})"
        comps.join()
    finally:
        comps.stop.set()
        stop.set()
        th.join(10.0)
        fleet.close()
    assert not errors
    assert [r.frame for r in radio.records] == list(range(sc.frames))
    assert radio.start_time_s is not None and radio.start_time_s > 0
    for i, c in enumerate(comps.clients):
        assert isinstance(c, TimedRadio)
        assert_real_time_frames_explained(radio, i, c)
        assert comps.exchanged[i] == len(c.beacon_sent)  # one beacon per frame it flew
        assert sum(r.beaconed[i] for r in radio.records) <= comps.exchanged[i]


@pytest.mark.timeout(20)
def test_fleet_radio_errors() -> None:
    sc = short_demo(frames=2)
    fleet = make_fleet(sc, lockstep=True)
    try:
        with pytest.raises(FleetError, match="real-time radio"):
            fleet.run_realtime(ScaledClock(1.0), lambda: True)
        radio = fleet.radio
        assert radio is not None
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
            with pytest.raises(FleetError, match="cannot bind radio"):
                make_fleet(sc, base_port=port)
        with pytest.raises(FleetError, match="loopback"):
            make_fleet(sc, bind_address="0.0.0.0")
        with pytest.raises(ValueError):
            FleetRadioConfig(start="later")  # type: ignore[arg-type]
    finally:
        fleet.close()
    with pytest.raises(FleetError, match="scenario's fleet"):
        Fleet(
            sc,
            FleetConfig(count=2, api_local_base=0, gcs_local_base=0),
            radio=FleetRadioConfig(base_port=0),
        )


# ------------------------------------------------------------------ serve
def write_scenario(tmp_path: Path, api_base: int, gcs: int) -> Path:
    data = {
        "name": "serve_radio",
        "problem": "packet_loss",
        "area": {"size_m": [600, 600]},
        "time": {"duration_s": 200},
        "sensors": {"count": 20, "layout": "uniform", "seed": 7},
        "fleet": {
            "count": 2,
            "altitude_m": 10,
            "wind_sigma_m_sqrt_s": 0.0,
            "trajectory": {"kind": "lawnmower", "waypoints": 10},
            "start": "trajectory",
        },
        "network": {"api_base_port": api_base, "gcs_port": gcs},
        "run": {"seed": 4, "output_dir": str(tmp_path / "out")},
    }
    p = tmp_path / "scenario.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _read_line(p: subprocess.Popen, needle: str, timeout_s: float) -> str:
    box: list[str] = []

    def reader() -> None:
        assert p.stdout is not None
        for line in p.stdout:
            if needle in line:
                box.append(line)
                return

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    th.join(timeout_s)
    if not box:
        p.kill()
        pytest.fail(f"no {needle!r} line from serve: {p.communicate()[1]}")
    return box[0]


@pytest.mark.timeout(40)
@pytest.mark.realtime
def test_serve_radio_answers_scans_and_sigterm_writes_records(tmp_path: Path) -> None:
    taken: set[int] = set()
    radio_base = free_udp_block(2, taken)
    sc = write_scenario(tmp_path, free_api_block(2, taken), free_gcs_port(2, taken))
    records = tmp_path / "records.jsonl"
    args = ["--no-tlog", "--speedup", "4", "--radio", "--radio-base-port", str(radio_base)]
    args += ["--radio-start", "now", "--records", str(records)]
    p = subprocess.Popen(  # the `uasnet` command (uasnet.cli:main)
        [sys.executable, "-m", "uasnet", "sitl", "serve", str(sc), *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = _read_line(p, "sensor radio ports", 20.0)
        ports = [int(a.rsplit(":", 1)[1]) for a in line.split("ports ")[1].split(" (")[0].split()]
        assert ports == [radio_base, radio_base + 1]
        for k, port in enumerate(ports):
            c = RadioClient(f"udpout://127.0.0.1:{port}", sysid=1 + k, timeout_s=3.0)
            try:
                survey = c.survey()
                assert survey is not None and survey.uav_index == k and survey.n_uav == 2
                scan = c.scan(0)
                assert scan is not None and scan.frame >= 0 and len(scan.mean_gain_db) == 20
                b = c.beacon(scan.frame, -1, 1)
                assert c.await_reply(scan.frame, b) is not None
            finally:
                c.close()
        # the frames resolve by their beacon window (1 s frames at 4x): frame 2 begins once
        # frames 0 and 1 have
        c = RadioClient(f"udpout://127.0.0.1:{ports[0]}", sysid=1, timeout_s=30.0)
        try:
            later = c.scan(2)
            assert later is not None and later.frame >= 2
        finally:
            c.close()
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=15)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    assert "Traceback" not in err and "frame(s) resolved" in out
    got = read_records(records)
    assert len(got) >= 2
    assert [r.frame for r in got] == list(range(len(got)))
    assert all(len(r.beaconed) == 2 for r in got)
    assert [q.name for q in tmp_path.iterdir() if q.name.startswith(".records")] == []


@pytest.mark.timeout(30)
def test_serve_records_needs_radio(tmp_path: Path) -> None:
    taken: set[int] = set()
    sc = write_scenario(tmp_path, free_api_block(2, taken), free_gcs_port(2, taken))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "uasnet",
            "sitl",
            "serve",
            str(sc),
            "--records",
            str(tmp_path / "r.jsonl"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and r.stderr.startswith("uasnet: --records needs --radio")


def test_takeoff_helper_reaches_loiter() -> None:
    """The takeoff used above ends in AUTO.LOITER at the mission altitude."""
    sc = short_demo(frames=2)
    fleet = make_fleet(sc, start="manual")
    try:
        take_off(fleet)
        fleet.run_for(12.0)
        assert all(ap.mode is Px4Mode.AUTO_LOITER and ap.in_air for ap in fleet.autopilots)
        assert np.allclose(-fleet.position_ned_m[:, 2], ALTITUDE_M, atol=1.0)  # demo has wind
    finally:
        fleet.close()


@pytest.mark.timeout(40)
def test_serve_lockstep_radio_holds_time_until_every_uav_beacons(tmp_path: Path) -> None:
    taken: set[int] = set()
    radio_base, ctl_port = free_udp_block(2, taken), free_udp_block(1, taken)
    sc = write_scenario(tmp_path, free_api_block(2, taken), free_gcs_port(2, taken))
    records = tmp_path / "records.jsonl"
    args = ["--no-tlog", "--lockstep", "--control-port", str(ctl_port), "--radio"]
    args += ["--radio-base-port", str(radio_base), "--radio-start", "now", "--radio-wait-s", "0.3"]
    args += ["--records", str(records)]
    p = subprocess.Popen(
        [sys.executable, "-m", "uasnet", "sitl", "serve", str(sc), *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    ctl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ctl.settimeout(3.0)
    cs = [
        RadioClient(f"udpout://127.0.0.1:{radio_base + k}", sysid=1 + k, timeout_s=3.0)
        for k in range(2)
    ]

    def control(cmd: str) -> str:
        ctl.sendto(cmd.encode(), ("127.0.0.1", ctl_port))
        return ctl.recvfrom(100)[0].decode()

    try:
        _read_line(p, "lockstep control", 20.0)
        assert control("step 2") == "held 0.000000"  # frame 0 waits for both beacons
        scans = [c.scan(0) for c in cs]
        assert all(s is not None and s.frame == 0 for s in scans)
        cs[0].beacon(0, -1, 1)
        assert control("step 2") == "held 0.000000"  # one of two is not enough
        cs[1].beacon(0, -1, 1)
        assert control("step 1") == "ok 1.000000"  # resolved: one frame of time passes
        assert control("step 1") == "held 1.000000"  # frame 1 waits
        assert control("quit") == "bye"
        _out, err = p.communicate(timeout=15)
    finally:
        ctl.close()
        for c in cs:
            c.close()
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    got = read_records(records)
    assert len(got) == 1 and got[0].beaconed == (True, True)
