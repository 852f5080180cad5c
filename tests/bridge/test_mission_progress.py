"""`uasnet mission run` says what the fleet does before frame 0 (issue 9: `make run`'s
first seconds were a silent "0/120"), from the phase lines each companion prints."""

from __future__ import annotations

import subprocess
from pathlib import Path

from autopilot_bridge.companion_cli import PHASE_PREFIX
from autopilot_bridge.runner import PHASE_AT_ALTITUDE, PHASE_CLIMBING
from uasnet.mission import CompanionProcess, takeoff_status


def companion(tmp_path: Path, uav: int, *lines: str) -> CompanionProcess:
    log = tmp_path / f"companion_{uav}.log"
    log.write_text("".join(f"{line}\n" for line in lines))
    proc = subprocess.Popen(["true"])
    proc.wait()
    return CompanionProcess(uav, proc, log, tmp_path / f"uav_{uav}.jsonl")


def test_takeoff_status_counts_the_vehicles_at_altitude(tmp_path: Path) -> None:
    quiet = [companion(tmp_path, k) for k in range(3)]
    assert takeoff_status(quiet) == "connecting to the vehicles"
    climbing = [f"{PHASE_PREFIX}{k}: {PHASE_CLIMBING}" for k in range(3)]
    up = [f"{PHASE_PREFIX}{k}: {PHASE_AT_ALTITUDE}" for k in range(3)]
    fleet = [
        companion(tmp_path, 0, climbing[0], up[0]),
        companion(tmp_path, 1, climbing[1]),
        companion(tmp_path, 2, climbing[2], up[2]),
    ]
    assert takeoff_status(fleet) == "taking off: 2/3 at altitude"
