"""`kill -9` of `uasnet mission run` (issue 9): its fleet and companion processes get the
parent-death signal and exit, so nothing keeps the mission's UDP ports bound."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.harness.mission import mission_command, quiet_demo
from tests.harness.paths import ROOT

pytestmark = [
    pytest.mark.timeout(180),
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux parent-death signal"),
]


def children_of(pid: int) -> list[int]:
    kids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            stat = (proc / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            kids.append(int(proc.name))
    return kids


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_no_child_outlives_a_killed_mission(tmp_path: Path) -> None:
    scen = quiet_demo(tmp_path, time={"duration_s": 60.0})
    proc = subprocess.Popen(mission_command(scen, tmp_path / "out"), cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 60.0
    while len(kids := children_of(proc.pid)) < 4:  # the fleet and three companions
        assert proc.poll() is None and time.monotonic() < deadline, "the mission never started"
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    deadline = time.monotonic() + 10.0
    while any(alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.05)
    survivors = [k for k in kids if alive(k)]
    for k in survivors:  # clean up before failing
        os.kill(k, signal.SIGKILL)
    assert not survivors, f"{len(survivors)} of the mission's processes outlived it by 10 s"
