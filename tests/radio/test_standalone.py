"""The sensor radio on its own (`uasnet radio serve`), fed by vehicles simulated elsewhere:
here our SITL without --radio stands in for PX4 SITL, every part a separate process talking
MAVLink over loopback UDP, exactly as one would run it against PX4."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from scenarios import load_scenario
from sitl.model.geodesy import ned_to_geodetic
from sitl.radio.standalone import TelemetryPositions, pymavlink_url
from sitl.records import read_records
from tests.harness.paths import ROOT
from tests.harness.ports import free_api_block, free_gcs_port, free_udp_block

SHORT = """
name: radio_standalone
problem: packet_loss
area: {size_m: [600, 600]}
time: {duration_s: 10}
sensors: {count: 30, seed: 7}
fleet: {count: 2, altitude_m: 10, trajectory: {kind: lawnmower, waypoints: 20},
        start: trajectory}
policy: {default: lqca}
run: {seed: 1}
"""
CLI = [sys.executable, "-m", "uasnet"]


def _spawn(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    fh = log.open("wb")
    return subprocess.Popen([*CLI, *args], stdout=fh, stderr=subprocess.STDOUT, cwd=ROOT)


def _wait_for(log: Path, text: str, proc: subprocess.Popen[bytes], limit_s: float = 30) -> None:
    t0 = time.monotonic()
    while text not in log.read_text(errors="replace"):
        assert proc.poll() is None, log.read_text()
        assert time.monotonic() - t0 < limit_s, log.read_text()
        time.sleep(0.05)


@pytest.mark.realtime
@pytest.mark.timeout(120)
def test_companions_fly_against_an_external_sitl_with_the_standalone_radio(
    tmp_path: Path,
) -> None:
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    taken: set[int] = set()
    api, gcs, radio = free_api_block(2, taken), free_gcs_port(2, taken), free_udp_block(2, taken)
    # x2, not faster: COM_OF_LOSS_T (1 s simulated) is then 0.5 s of wall time, which a
    # companion descheduled on a loaded machine does not miss (at x5 it once did: 0.2 s)
    speed = "2"
    fleet_log, radio_log = tmp_path / "fleet.log", tmp_path / "radio.log"
    fleet = _spawn(["sitl", "serve", str(scen), "--speedup", speed, "--api-base-port",
                    str(api), "--gcs-port", str(gcs), "--no-tlog"], fleet_log)  # fmt: skip
    records = tmp_path / "records.jsonl"
    radio_proc = _spawn(["radio", "serve", str(scen), "--vehicles", f"udpin://127.0.0.1:{gcs}",
                         "--speedup", speed, "--radio-base-port", str(radio),
                         "--records", str(records)], radio_log)  # fmt: skip
    companions = []
    try:
        _wait_for(fleet_log, "API link", fleet)
        _wait_for(radio_log, "sensor radio ports", radio_proc)
        for k in range(2):
            companions.append(subprocess.Popen(
                [*CLI, "companion", "--connect", f"udpin://127.0.0.1:{api + k}",
                 "--radio", f"udpout://127.0.0.1:{radio + k}", "--scenario", str(scen),
                 "--uav", str(k), "--speedup", speed, "--log", str(tmp_path / f"uav{k}.jsonl")],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
            ))  # fmt: skip
        outs = [c.communicate(timeout=90) for c in companions]
        flown = []
        for c, (out, err) in zip(companions, outs, strict=True):
            assert c.returncode == 0, out + err
            flown.append(int(out.split(" flew ")[1].split()[0]))
    finally:
        for p in (*companions, radio_proc, fleet):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in (radio_proc, fleet):
            p.wait(timeout=15)
    assert radio_proc.returncode == 0, radio_log.read_text()
    got = read_records(records)
    assert [r.frame for r in got] == list(range(10))
    # real time: a companion that falls behind skips a frame, a late beacon misses its window
    # (how often is the machine's business; tests/bridge/test_runner_mission.py holds the
    # timing to the mechanism). What the radio counted is what the companions decided:
    for k in range(2):
        lines = [json.loads(x) for x in (tmp_path / f"uav{k}.jsonl").read_text().splitlines()]
        decided = {d["frame"]: d for d in lines}
        assert len(decided) == len(lines) == flown[k] and set(decided) <= set(range(10))
        for r in got:
            if r.beaconed[k]:
                assert r.frame in decided, (k, r.frame)
                assert int(r.action.sensor[0, k]) == decided[r.frame]["sensor"], (k, r.frame)
    assert any(any(r.beaconed) for r in got)  # smoke: the mission ran at all
    assert "frame(s) resolved" in radio_log.read_text()


def test_positions_come_from_global_position_int_and_are_extrapolated(tmp_path: Path) -> None:
    sc = load_scenario_text(tmp_path)
    port = free_udp_block(1)
    t = [100.0]
    view = TelemetryPositions(sc, [f"udpin:127.0.0.1:{port}"], lambda: t[0])
    tx = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=2,
                                    source_component=1, dialect="common")  # fmt: skip
    try:
        lat, lon, alt = ned_to_geodetic(120.0, 340.0, -20.0, sc.area.home)
        tx.mav.global_position_int_send(
            0, round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 20000, 300, -400, 0, 0
        )
        t0 = time.monotonic()
        while view.views[1].time_s is None:
            view.poll()
            assert time.monotonic() - t0 < 5
        assert not view.all_seen  # UAV 0 has not reported
        t[0] += 0.5
        pos, vel = view.provider()
        np.testing.assert_allclose(vel[1], [3.0, -4.0, 0.0])
        np.testing.assert_allclose(pos[1], [121.5, 338.0, -20.0], atol=0.02)
    finally:
        tx.close()
        view.close()


def load_scenario_text(tmp_path: Path):  # type: ignore[no-untyped-def]
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    return load_scenario(scen)


def test_bad_vehicle_urls_and_scenarios_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="expected udpin://HOST:PORT"):
        pymavlink_url("tcp://127.0.0.1:5760")
    sc = load_scenario_text(tmp_path)
    with pytest.raises(ValueError, match=r"need ids in 1\.\.254"):
        TelemetryPositions(sc, [], lambda: 0.0, first_sysid=254)
    run = subprocess.run([*CLI, "radio", "serve", str(tmp_path / "none.yaml"), "--vehicles",
                          "udpin://127.0.0.1:0"], capture_output=True, text=True, timeout=60,
                         cwd=ROOT)  # fmt: skip
    assert run.returncode == 2 and "Traceback" not in run.stderr
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    run = subprocess.run([*CLI, "radio", "serve", str(scen), "--vehicles", "serial:nowhere"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)  # fmt: skip
    assert run.returncode == 2 and "uasnet: vehicle link 'serial:nowhere'" in (run.stderr)
