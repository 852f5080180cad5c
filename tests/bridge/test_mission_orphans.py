"""`kill -9` of `uasnet mission run` (issue 9): its fleet and companion processes get the
parent-death signal and exit, so nothing keeps the mission's UDP ports bound."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from tests.harness.mission import quiet_demo, start_mission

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
    proc, _ = start_mission(scen, tmp_path / "out", uav=0, frames=2)
    kids = children_of(proc.pid)
    assert len(kids) == 4, kids  # the fleet and three companions
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    deadline = time.monotonic() + 10.0
    while any(alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.05)
    survivors = [k for k in kids if alive(k)]
    for k in survivors:  # clean up before failing
        os.kill(k, signal.SIGKILL)
    assert not survivors, f"{len(survivors)} of the mission's processes outlived it by 10 s"
