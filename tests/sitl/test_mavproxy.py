"""MAVProxy (unmodified, from the registry) connects, reads mode and position, changes mode."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from tests.harness.sitl import M, make_scenario

pytestmark = [pytest.mark.conformance, pytest.mark.realtime, pytest.mark.timeout(90)]
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
if not MAVPROXY.exists() and shutil.which("mavproxy.py") is None:
    pytest.skip("MAVProxy is not installed", allow_module_level=True)


class Proxy:
    def __init__(self, port: int, cwd: Path, *extra: str) -> None:
        exe = str(MAVPROXY if MAVPROXY.exists() else shutil.which("mavproxy.py"))
        self.p = subprocess.Popen(
            [sys.executable, exe, f"--master=udpin:127.0.0.1:{port}", "--nowait", *extra],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append(line)

    def wait_for(self, text: str, timeout_s: float = 20.0) -> str:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            for line in list(self.lines):
                if text in line:
                    return line
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {text!r}:\n{''.join(self.lines)[-3000:]}")

    def send(self, cmd: str) -> None:
        assert self.p.stdin is not None
        self.p.stdin.write(cmd + "\n")
        self.p.stdin.flush()

    def close(self) -> None:
        if self.p.poll() is None:
            assert self.p.stdin is not None
            self.p.stdin.close()  # the console's input loop ends at EOF (SIGTERM alone waits)
            self.p.terminate()
            try:
                self.p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(timeout=5)


def test_mavproxy_non_interactive_reads_mode_and_params(realtime, tmp_path: Path) -> None:
    rt = realtime(make_scenario(), 1.0)
    proxy = Proxy(rt.api_port, tmp_path, "--non-interactive")
    try:
        proxy.wait_for("Detected vehicle 1:1")
        proxy.wait_for("Mode LOITER")
        t0 = time.monotonic()
        line = proxy.wait_for("parameters", 15)  # MAVLink-FTP is NAKed: fast fallback
        assert "Received" in line and time.monotonic() - t0 < 8
        # a mode change made by another client shows up in MAVProxy
        ap = rt.fleet.autopilots[0]
        c = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{rt.fleet.endpoints[0].links[0].local[1]}",
            source_system=250,
            dialect="common",
        )
        try:
            c.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0, 0)
            proxy.wait_for("Mode POSCTL")
            assert ap.mode.name == "POSCTL"
        finally:
            c.close()
    finally:
        proxy.close()


def test_mavproxy_console_reads_position_and_changes_mode(realtime, tmp_path: Path) -> None:
    rt = realtime(make_scenario(), 1.0)
    ap = rt.fleet.autopilots[0]
    proxy = Proxy(rt.api_port, tmp_path)
    try:
        proxy.wait_for("Detected vehicle 1:1")
        proxy.wait_for("parameters", 15)
        proxy.send("status GLOBAL_POSITION_INT")
        line = proxy.wait_for("GLOBAL_POSITION_INT {")
        lat = int(line.split("lat : ")[1].split(",")[0])
        assert abs(lat / 1e7 - ap.global_position()[0]) < 1e-5
        proxy.send("long DO_SET_MODE 1 3 0")  # MAVProxy's `mode NAME` is broken for PX4 (1.8.75)
        proxy.wait_for("DO_SET_MODE: ACCEPTED")
        proxy.wait_for("Mode POSCTL")
        assert ap.mode.name == "POSCTL"
        proxy.send("arm throttle")
        proxy.wait_for("ARM_DISARM: ACCEPTED")
        assert ap.armed
    finally:
        proxy.close()


def test_mavproxy_signing_passphrase(realtime, tmp_path: Path) -> None:
    import hashlib

    key = hashlib.sha256(b"uasnet-test").digest()  # MAVProxy's passphrase -> key
    rt = realtime(make_scenario(), 1.0, signing_key=key)
    ap = rt.fleet.autopilots[0]
    proxy = Proxy(rt.api_port, tmp_path)
    try:
        proxy.wait_for("Detected vehicle 1:1")
        proxy.send("long DO_SET_MODE 1 3 0")  # unsigned: refused, no ACK
        time.sleep(1.0)  # what must not happen has had time to (no event says it did not)
        assert ap.mode.name == "AUTO_LOITER"
        assert rt.fleet.endpoints[0].status.rejected_signing > 0
        proxy.send("signing key uasnet-test")  # MAVProxy runs its input lines in order
        proxy.send("long DO_SET_MODE 1 3 0")
        proxy.wait_for("DO_SET_MODE: ACCEPTED")
        assert ap.mode.name == "POSCTL"
    finally:
        proxy.close()
