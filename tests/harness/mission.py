"""`uasnet mission run` as a subprocess on free loopback ports, and what its outputs hold."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml
from pymavlink import mavutil

from tests.harness.paths import ROOT
from tests.harness.ports import free_api_block, free_gcs_port, free_udp_block

COST_FIELDS = ("fading_loss", "overflow", "delivered", "transmissions", "collisions")
"""The per-frame costs a mission's records and `uasnet eval` are compared on."""


def quiet_demo(tmp_path: Path, name: str = "demo_quiet", **sections: dict[str, Any]) -> Path:
    """demo.yaml with GPS noise and wind off (the SITL's wind is not the world's draws), each
    of `sections` (e.g. time={"duration_s": 30.0}) merged into its section; the file's path."""
    data = yaml.safe_load((ROOT / "scenarios" / "demo.yaml").read_text())
    data["fleet"].update(gps_noise_m=0.0, wind_sigma_m_sqrt_s=0.0)
    for key, values in sections.items():
        data.setdefault(key, {}).update(values)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def mission_command(scen: Path, out: Path, *extra: str, lockstep: bool = True) -> list[str]:
    """The command line of a 3-UAV mission on free ports (lockstep, or `extra` says the
    speed-up)."""
    taken: set[int] = set()
    api, radio = free_api_block(3, taken), free_udp_block(3, taken)
    gcs, control = free_gcs_port(3, taken), free_udp_block(1, taken)
    cmd = [sys.executable, "-m", "uasnet", "mission", "run", str(scen), "--out", str(out),
           "--api-base-port", str(api), "--gcs-port", str(gcs), "--radio-base-port",
           str(radio), "--quiet"]  # fmt: skip
    if lockstep:
        cmd += ["--lockstep", "--control-port", str(control)]
    return [*cmd, *extra]


def radio_base_port(cmd: list[str]) -> int:
    return int(cmd[cmd.index("--radio-base-port") + 1])


def run_mission(
    scen: Path, out: Path, *extra: str, lockstep: bool = True, timeout: float = 400
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        mission_command(scen, out, *extra, lockstep=lockstep),
        capture_output=True, text=True, timeout=timeout, cwd=ROOT,
    )  # fmt: skip


def start_mission(
    scen: Path, out: Path, uav: int, frames: int, *extra: str, lockstep: bool = True
) -> tuple[subprocess.Popen[str], int]:
    """A mission in the background, returned once UAV `uav` has decided `frames` frames
    (its decision log says so); also the radio base port (companion k talks to base + k)."""
    cmd = mission_command(scen, out, *extra, lockstep=lockstep)
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )
    partial = out / "decisions" / f"uav_{uav}.jsonl.partial"
    t0 = time.monotonic()
    while not (partial.exists() and len(partial.read_text().splitlines()) >= frames):
        if time.monotonic() - t0 > 90 or proc.poll() is not None:
            proc.kill()
            stdout, stderr = proc.communicate()
            logs = "".join(
                f"\n--- {p.name}:\n{p.read_text(errors='replace')[-2000:]}"
                for p in sorted((out / "logs").glob("*.log"))
            )
            raise AssertionError(f"the mission never got going:\n{stdout}{stderr}{logs}")
        time.sleep(0.05)
    return proc, radio_base_port(cmd)


def statustexts(tlog: Path) -> list[str]:
    """Every STATUSTEXT a vehicle sent, from its tlog (pymavlink reads it)."""
    log = mavutil.mavlink_connection(str(tlog))
    texts = []
    while (msg := log.recv_match(type="STATUSTEXT")) is not None:
        texts.append(msg.text)
    return texts


def pids_matching(*needles: str) -> list[int]:
    """The processes whose command line holds every one of `needles`."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if all(n in cmd for n in needles):
            pids.append(int(proc.name))
    return pids
