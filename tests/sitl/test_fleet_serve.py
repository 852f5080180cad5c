"""The fleet process: ten vehicles on their own ports, `serve` CLI, tlogs, signals, lockstep."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from itertools import pairwise
from pathlib import Path

import pytest
import yaml
from pymavlink import mavutil

from tests.harness.paths import ROOT
from tests.harness.ports import free_api_block, free_gcs_port, free_udp_block, free_udp_port
from tests.harness.sitl import M, make_scenario

pytestmark = pytest.mark.timeout(90)


@pytest.mark.realtime
def test_ten_vehicles_each_on_its_own_port(realtime) -> None:
    gcs_port = free_udp_port()
    gcs = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{gcs_port}", source_system=254, dialect="common"
    )
    rt = realtime(make_scenario(count=10), 1.0, gcs_port=gcs_port)
    conns = [
        mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{rt.api_port + k}", source_system=255, dialect="common"
        )
        for k in range(10)
    ]
    try:
        for k, c in enumerate(conns):
            hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
            assert hb is not None and hb.get_srcSystem() == 1 + k
        for k, c in enumerate(conns):
            c.mav.command_long_send(
                1 + k, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
            )
            ack = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
            assert ack is not None and ack.get_srcSystem() == 1 + k and ack.result == 0
        assert [ap.armed for ap in rt.fleet.autopilots] == [True] * 10
        seen: set[int] = set()
        t_end = time.monotonic() + 5
        while len(seen) < 10 and time.monotonic() < t_end:
            m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if m is not None:
                seen.add(m.get_srcSystem())
        assert seen == set(range(1, 11))  # every vehicle's GCS link reaches the GCS port
    finally:
        for c in conns:
            c.close()
        gcs.close()


@pytest.mark.realtime
def test_udpout_client_gets_answers_on_the_vehicle_port(realtime) -> None:
    rt = realtime(make_scenario(), 1.0)
    local = rt.fleet.endpoints[0].links[0].local
    c = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{local[1]}", source_system=255, dialect="common"
    )
    try:
        c.mav.heartbeat_send(6, 8, 0, 0, 0)
        c.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        av = c.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=5)
        assert av is not None
    finally:
        c.close()


def write_scenario(tmp_path: Path, count: int = 2, **network: object) -> Path:
    data = {
        "name": "serve_test",
        "problem": "aoi",
        "fleet": {"count": count, "wind_sigma_m_sqrt_s": 0.0, "start": "home"},
        "network": network,
        "run": {"output_dir": str(tmp_path / "out")},
    }
    p = tmp_path / "scenario.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def serve(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "uasnet", "sitl", "serve", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_serve_bad_scenario_is_one_clear_message(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nproblem: aoi\nfleet: {count: -3}\n")
    for path in (str(bad), str(tmp_path / "missing.yaml")):
        p = serve(path)
        _out, err = p.communicate(timeout=30)
        assert p.returncode == 2
        assert err.startswith("uasnet: ") and "Traceback" not in err
    assert (
        "fleet.count"
        in subprocess.run(
            [sys.executable, "-m", "uasnet", "sitl", "serve", str(bad)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=30,
        ).stderr
    )


@pytest.mark.realtime
def test_serve_link_loss_drops_datagrams_and_refuses_nonsense(tmp_path: Path) -> None:
    taken: set[int] = set()
    api = free_api_block(1, taken)
    sc = write_scenario(tmp_path, 1, api_base_port=api, gcs_port=free_gcs_port(1, taken))
    for bad in ("1.5", "-0.1"):
        p = serve(str(sc), "--no-tlog", "--link-loss", bad)
        _out, err = p.communicate(timeout=30)
        assert p.returncode == 2 and "--link-loss must be a probability" in err
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api}", source_system=255)
    p = serve(str(sc), "--no-tlog", "--speedup", "5", "--link-loss", "0.5")
    try:
        seqs: list[int] = []
        t0 = time.monotonic()
        while len(seqs) < 300 and time.monotonic() - t0 < 30:
            m = conn.recv_match(blocking=True, timeout=0.5)
            if m is not None and m.get_srcSystem() == 1:
                seqs.append(m.get_seq())
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=15)
    finally:
        conn.close()
    assert p.returncode == 0, err
    assert "losing 50% of the datagrams" in out
    # the link's sequence numbers count what the vehicle sent; the gaps are what was lost
    sent = 1 + sum((b - a) % 256 for a, b in pairwise(seqs))
    assert len(seqs) >= 100, len(seqs)
    assert 0.35 < 1 - len(seqs) / sent < 0.65, (len(seqs), sent)


@pytest.mark.realtime
def test_serve_control_port_cuts_a_link_in_real_time(tmp_path: Path) -> None:
    """A harness outside the process blacks out vehicle 0's links over the control port;
    its client sees the heartbeats stop for the blackout, then come back."""
    taken: set[int] = set()
    api = free_api_block(1, taken)
    sc = write_scenario(tmp_path, 1, api_base_port=api, gcs_port=free_gcs_port(1, taken))
    ctl_port = free_udp_block(1, taken)
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api}", source_system=255)
    p = serve(str(sc), "--no-tlog", "--speedup", "5", "--control-port", str(ctl_port))
    ctl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ctl.settimeout(3.0)

    def control(cmd: str) -> str:
        ctl.sendto(cmd.encode(), ("127.0.0.1", ctl_port))
        return ctl.recvfrom(200)[0].decode()

    try:
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=20) is not None
        assert control("fault 7 blackout 1").startswith("error vehicle index 7")
        assert control("fault 0 loss 2").startswith("error loss must be a probability")
        assert control("fault 0 wobble").startswith("error usage")
        assert control("step 1").startswith("error real time")
        reply = control("fault 0 blackout 4 API")
        assert reply.startswith("ok ")
        t_cut = float(reply.split()[1])  # the fleet's simulated time: dropped until t_cut + 4
        stamps: list[float] = []  # simulated send times of what got through (time_boot_ms)
        heartbeats_after = 0
        deadline = time.monotonic() + 30.0  # 4 + 2 simulated seconds are 1.2 s at x5
        while heartbeats_after < 2 and time.monotonic() < deadline:
            m = conn.recv_match(blocking=True, timeout=0.5)
            if m is None:
                continue
            if hasattr(m, "time_boot_ms"):
                stamps.append(m.time_boot_ms / 1000.0)
            elif m.get_type() == "HEARTBEAT" and stamps and stamps[-1] >= t_cut + 4.0:
                heartbeats_after += 1  # sent after a message from after the blackout
        assert control("quit") == "bye"
        out, err = p.communicate(timeout=15)
    finally:
        ctl.close()
        conn.close()
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert "control on udp" in out
    # nothing the vehicle sent during the 4 simulated seconds got through, then it did again
    ms = 1e-3  # time_boot_ms is whole milliseconds
    during = [t for t in stamps if t_cut + ms < t < t_cut + 4.0 - ms]
    assert not during, (t_cut, during[:5])
    assert any(t >= t_cut + 4.0 for t in stamps) and heartbeats_after == 2, (t_cut, stamps[-5:])


def test_serve_port_in_use_is_one_clear_message(tmp_path: Path) -> None:
    taken: set[int] = set()
    base = free_api_block(1, taken)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as blocker:
        blocker.bind(("127.0.0.1", base + 40))  # the vehicle's own API port
        sc = write_scenario(tmp_path, 1, api_base_port=base, gcs_port=free_gcs_port(1, taken))
        p = serve(str(sc), "--no-tlog")
        _out, err = p.communicate(timeout=30)
    assert p.returncode == 2 and "Traceback" not in err
    assert "cannot bind" in err and str(base + 40) in err


@pytest.mark.realtime
def test_serve_sigterm_closes_cleanly_with_readable_tlogs(tmp_path: Path) -> None:
    base = free_udp_block(2)
    gcs = free_udp_port()
    sc = write_scenario(tmp_path, 2, api_base_port=base, gcs_port=gcs)
    tl = tmp_path / "tlogs"
    # the PX4 local ports (base + 40 + k, gcs + 4020 + k) may be taken: let the OS choose
    p = serve(str(sc), "--tlog-dir", str(tl), "--speedup", "5")
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{base}", source_system=255, dialect="common"
    )
    try:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=15)
        if hb is None:
            p.kill()
            pytest.fail(f"no heartbeat from serve: {p.communicate()[1]}")
        conn.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5) is not None
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=15)
    finally:
        conn.close()
    assert p.returncode == 0, err
    assert "stopped" in out and "Traceback" not in err
    for sysid in (1, 2):
        f = tl / f"vehicle_{sysid}.tlog"
        assert f.exists() and f.stat().st_size > 0
    dump = subprocess.run(
        [
            sys.executable,
            str(Path(sys.executable).parent / "mavlogdump.py"),
            "--types",
            "HEARTBEAT,COMMAND_LONG,COMMAND_ACK",
            str(tl / "vehicle_1.tlog"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert dump.returncode == 0, dump.stderr
    assert "HEARTBEAT" in dump.stdout and "COMMAND_ACK" in dump.stdout
    assert "COMMAND_LONG" in dump.stdout  # incoming traffic is logged too


def test_serve_lockstep_time_moves_only_when_told(tmp_path: Path) -> None:
    taken: set[int] = set()
    base = free_api_block(1, taken)
    ctl_port = free_udp_block(1, taken)
    sc = write_scenario(tmp_path, 1, api_base_port=base, gcs_port=free_gcs_port(1, taken))
    p = serve(str(sc), "--lockstep", "--control-port", str(ctl_port), "--no-tlog")
    ctl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ctl.settimeout(1.0)
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{base}", source_system=255, dialect="common"
    )
    try:
        reply = ""
        for _ in range(30):  # wait for the server to come up
            ctl.sendto(b"time", ("127.0.0.1", ctl_port))
            try:
                reply = ctl.recvfrom(100)[0].decode()
                break
            except TimeoutError:
                continue
        assert reply == "ok 0.000000"
        time.sleep(0.5)
        ctl.sendto(b"time", ("127.0.0.1", ctl_port))
        assert ctl.recvfrom(100)[0].decode() == "ok 0.000000"  # wall time passing: nothing
        ctl.sendto(b"step 2.5", ("127.0.0.1", ctl_port))
        assert ctl.recvfrom(100)[0].decode() == "ok 2.500000"
        hbs = 0
        while conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is not None:
            hbs += 1
        assert hbs == 3  # t = 0.01 .. 2.5 s: heartbeats at 0.01, 1.01, 2.01
        ctl.sendto(b"step -1", ("127.0.0.1", ctl_port))
        assert ctl.recvfrom(100)[0].decode().startswith("error")
        ctl.sendto(b"quit", ("127.0.0.1", ctl_port))
        assert ctl.recvfrom(100)[0].decode() == "bye"
        _out, err = p.communicate(timeout=15)
        assert p.returncode == 0, err
    finally:
        if p.poll() is None:
            p.kill()
        ctl.close()
        conn.close()


@pytest.mark.realtime
def test_realtime_loop_slips_instead_of_bursting_after_a_stall() -> None:
    """A fleet stalled for 0.5 s of wall time at x10 (5 s simulated) must not then run those
    5 s with no input in between: its clock slips, so clients see no setpoint gap."""
    import time as _time

    from sitl.clock import ScaledClock
    from sitl.fleet import MAX_CATCH_UP_S, Fleet, FleetConfig

    fleet = Fleet(make_scenario(), FleetConfig(api_base_port=free_udp_port(), api_local_base=0,
                                               gcs_link=False))  # fmt: skip
    stalled = {"done": False}

    def on_tick(f: Fleet) -> None:
        if not stalled["done"] and f.time_s > 1.0:
            stalled["done"] = True
            _time.sleep(0.5)  # the machine stops serving the fleet for a moment

    try:
        clock = ScaledClock(10.0)
        w0 = _time.monotonic()
        fleet.run_realtime(clock, lambda: _time.monotonic() - w0 > 1.0, on_tick=on_tick)
    finally:
        fleet.close()
    assert fleet.stats.slipped_s > 4.0  # the stall's 5 simulated seconds were let go
    assert fleet.time_s < 10.0 - 4.0  # ... instead of being run in a burst
    assert fleet.stats.max_lag_s > MAX_CATCH_UP_S
