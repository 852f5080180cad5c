"""`uasnet mission run`: a SITL mission wired at the process level, as on real hardware.

One process serves the fleet and its sensor radios (`uasnet sitl serve --radio`), one
companion process per UAV flies its vehicle with its policy (`uasnet companion`), all
talking MAVLink over loopback UDP. The fleet's frame records (every frame's actions and
costs, from the very world model `uasnet eval` steps) and the companions' decision logs
become the same metrics.json and plots as `uasnet eval`, plus the tlogs.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from autopilot_bridge.companion_cli import PHASE_PREFIX
from autopilot_bridge.runner import PHASE_AT_ALTITUDE, PHASE_CLIMBING
from policies.evaluate import SUM_FIELDS, EpisodeLog, summarise
from scenarios.errors import UserError
from scenarios.schema import Scenario
from sitl.model.field import sensor_positions
from sitl.model.trajectories import waypoints

CLI = [sys.executable, "-m", "uasnet"]
PR_SET_PDEATHSIG = 1  # linux/prctl.h


@dataclass(frozen=True)
class MissionPorts:
    api_base: int = 14540
    gcs: int = 14550
    radio_base: int = 24600
    control: int | None = None
    """Lockstep control port (None: api_base - 1, as `uasnet sitl serve`)."""

    @property
    def control_port(self) -> int:
        return self.control if self.control is not None else self.api_base - 1


@dataclass
class CompanionProcess:
    uav: int
    proc: subprocess.Popen[bytes]
    log_path: Path
    decisions_path: Path
    exit_code: int | None = None


@dataclass
class MissionOutcome:
    records: list[Any] = field(default_factory=list)
    companions: list[dict[str, Any]] = field(default_factory=list)
    interrupted: bool = False
    fleet_exit_code: int | None = None
    world_seed: int = 0
    wall_s: float = 0.0
    lockstep: bool = False


def _die_with_parent(parent_pid: int) -> Callable[[], None]:
    """In the child, before exec: SIGTERM when the mission's process dies, even by SIGKILL
    (Linux's parent-death signal), so that no fleet or companion outlives its mission."""

    def arm() -> None:
        if sys.platform.startswith("linux"):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
            if os.getppid() != parent_pid:  # the parent died before prctl took effect
                os._exit(1)

    return arm


def _spawn(cmd: list[str], log: Path) -> subprocess.Popen[bytes]:
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("wb") as fh:
        return subprocess.Popen(
            cmd,
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            preexec_fn=_die_with_parent(os.getpid()),
        )


def takeoff_status(companions: list[CompanionProcess]) -> str:
    """What the fleet is doing before frame 0, from the companions' phase lines, e.g.
    "taking off: 2/3 at altitude"."""
    up = climbing = 0
    for c in companions:
        text = _tail(c.log_path, 20)
        if f"{PHASE_PREFIX}{c.uav}: {PHASE_AT_ALTITUDE}" in text:
            up += 1
        elif f"{PHASE_PREFIX}{c.uav}: {PHASE_CLIMBING}" in text:
            climbing += 1
    if not up and not climbing:
        return "connecting to the vehicles"
    return f"taking off: {up}/{len(companions)} at altitude"


def _tail(path: Path, n: int = 6) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


def _signal(proc: subprocess.Popen[bytes], sig: int) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)


def _reap(proc: subprocess.Popen[bytes], wait_s: float) -> int:
    try:
        proc.wait(timeout=wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5)
    return int(proc.returncode)


def _count_lines(path: Path) -> int:
    for p in (path, path.with_name(path.name + ".partial")):
        try:
            return sum(1 for _ in p.open("rb"))
        except OSError:
            continue
    return 0


def fly_mission(
    scenario_path: str,
    scenario: Scenario,
    out: Path,
    speedup: float,
    policy: str | None,
    ports: MissionPorts,
    progress: bool = True,
    seed: int | None = None,
    lockstep: bool = False,
) -> MissionOutcome:
    """Start the fleet and the companions, wait for the mission, stop everything cleanly.

    The world's seed is `uasnet eval`'s for its first episode with the same run seed
    (episode_seeds(seed, 1)[0]), so a mission and `eval --episodes 1 --seed S` draw the same
    arrivals, fading and harvests; each companion gets the run seed too, so its policy draws
    what eval's policy draws for its UAV (sitl.model.seeds). Lockstep: the fleet's time moves
    only while every companion waits (sitl.lockstep), and a companion that exits is dropped
    from it at once."""
    from sitl.model.seeds import episode_seeds
    from sitl.records import read_records

    run_seed = scenario.run.seed if seed is None else seed
    world_seed = episode_seeds(run_seed, 1)[0]

    n = scenario.fleet.count
    records_path = out / "records.jsonl"
    records_path.unlink(missing_ok=True)
    fleet_log = out / "logs" / "fleet.log"
    timing = (
        ["--lockstep", "--companions", str(n), "--control-port", str(ports.control_port)]
        if lockstep
        else ["--speedup", str(speedup)]
    )
    fleet = _spawn(
        [*CLI, "sitl", "serve", scenario_path, "--radio", *timing,
         "--api-base-port", str(ports.api_base), "--gcs-port", str(ports.gcs),
         "--radio-base-port", str(ports.radio_base), "--tlog-dir", str(out / "tlogs"),
         "--records", str(records_path), "--radio-seed", str(world_seed),
         "--radio-start", "offboard"],
        fleet_log,
    )  # fmt: skip
    control = ("127.0.0.1", ports.control_port)
    ctl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    outcome = MissionOutcome(world_seed=world_seed, lockstep=lockstep)
    started = time.monotonic()
    companions: list[CompanionProcess] = []

    def terminate(signum: int, frame: object) -> None:  # SIGTERM: the same path as Ctrl-C
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        deadline = time.monotonic() + 30.0
        ready = "lockstep control on" if lockstep else "sensor radio ports"
        while ready not in _tail(fleet_log, 50):
            if fleet.poll() is not None:
                raise UserError(f"the SITL fleet did not start:\n{_tail(fleet_log)}")
            if time.monotonic() > deadline:
                raise UserError(f"the SITL fleet did not come up in 30 s:\n{_tail(fleet_log)}")
            time.sleep(0.05)
        for k in range(n):
            log = out / "logs" / f"companion_{k}.log"
            decisions = out / "decisions" / f"uav_{k}.jsonl"
            cmd = [*CLI, "companion", "--connect", f"udpin://127.0.0.1:{ports.api_base + k}",
                   "--radio", f"udpout://127.0.0.1:{ports.radio_base + k}",
                   "--scenario", scenario_path, "--uav", str(k),
                   "--log", str(decisions), "--seed", str(run_seed)]  # fmt: skip
            cmd += (
                ["--lockstep", f"{control[0]}:{control[1]}"]
                if lockstep
                else ["--speedup", str(speedup)]
            )
            if policy is not None:
                cmd += ["--policy", policy]
            companions.append(CompanionProcess(k, _spawn(cmd, log), log, decisions))
        climb_s = scenario.fleet.altitude_m / scenario.fleet.limits.v_up_max_m_s
        sim_s = climb_s + scenario.time.duration_s + 60.0
        # lockstep runs as fast as the companions and the fleet can go (x4-x7 on a 2-CPU
        # machine); the budget only assumes real time
        budget = (sim_s if lockstep else sim_s / speedup) + 60.0
        deadline = time.monotonic() + budget
        dropped: set[int] = set()
        bar = tqdm(total=scenario.frames, desc=f"mission {scenario.name}", unit="frame",
                   disable=not progress, leave=False)  # fmt: skip
        with bar:
            while any(c.proc.poll() is None for c in companions):
                for c in companions:  # lockstep: time must not wait for a dead companion
                    if lockstep and c.uav not in dropped and c.proc.poll() is not None:
                        dropped.add(c.uav)
                        try:
                            ctl.sendto(f"drop {c.uav}".encode(), control)
                        except OSError:
                            pass
                done = max(_count_lines(c.decisions_path) for c in companions)
                bar.update(max(0, done - bar.n))
                if progress:
                    status = takeoff_status(companions) if done == 0 else ""
                    title = f"mission {scenario.name}" + (f" ({status})" if status else "")
                    if title != bar.desc:
                        bar.set_description_str(title)
                if fleet.poll() is not None:
                    raise UserError(f"the SITL fleet stopped mid-mission:\n{_tail(fleet_log)}")
                if time.monotonic() > deadline:
                    raise UserError(f"the mission did not end within {budget:.0f} s")
                time.sleep(0.1)
    except KeyboardInterrupt:
        outcome.interrupted = True
    finally:
        ctl.close()
        signal.signal(signal.SIGTERM, previous)
        # Ctrl-C: every process is told at once (the fleet's time and its radio frames stop
        # now, not after the companions have wound down), then each is waited for
        for c in companions:
            _signal(c.proc, signal.SIGINT)
        _signal(fleet, signal.SIGTERM)
        for c in companions:
            c.exit_code = _reap(c.proc, 5.0)
        outcome.fleet_exit_code = _reap(fleet, 15.0)
        outcome.wall_s = time.monotonic() - started
    for c in companions:
        outcome.companions.append(
            {"uav": c.uav, "exit_code": c.exit_code, "log": str(c.log_path),
             "decisions": str(c.decisions_path), "error": _tail(c.log_path, 2)
             if c.exit_code else ""}
        )  # fmt: skip
    if records_path.exists():
        outcome.records = read_records(records_path)
    return outcome


def episode_log(scenario: Scenario, outcome: MissionOutcome, out: Path, policy: str) -> EpisodeLog:
    """The mission as one episode of `uasnet eval` (per-frame costs from the fleet's records,
    tracks from the companions' decision logs)."""
    import json

    recs = outcome.records
    frames = len(recs)
    names = (*SUM_FIELDS, "aoi_mean_s", "aoi_max_s")
    per_frame = {
        nm: np.array([[float(np.asarray(getattr(r.result, nm))[0]) for r in recs]]).reshape(
            1, frames
        )
        for nm in names
    }
    if frames:
        first, last = recs[0].result, recs[-1].result
        initial = int(first.queued[0] - first.generated[0] + first.delivered[0] + first.overflow[0])
        final = int(last.queued[0])
    else:
        initial = final = 0
    n = scenario.fleet.count
    pos = np.full((1, scenario.frames + 1, n, 3), np.nan)
    for c in outcome.companions:
        path = Path(c["decisions"])
        if not path.exists():
            continue
        for line in path.read_text().splitlines():
            d = json.loads(line)
            if 0 <= d["frame"] <= scenario.frames:
                pos[0, d["frame"], c["uav"]] = d["position_ned_m"]
    return EpisodeLog(
        policy=policy,
        seeds=[outcome.world_seed],
        per_frame=per_frame,
        initial_queued=np.array([initial]),
        queued_at_end=np.array([final]),
        positions_ned_m=pos,
        sensor_ne_m=sensor_positions(scenario),
        waypoints_ne_m=waypoints(scenario),
    )


def mission_metrics(log: EpisodeLog, outcome: MissionOutcome, speedup: float) -> dict[str, Any]:
    metrics = summarise(log) if log.per_frame["generated"].shape[1] else {"episodes": 0}
    metrics["mission"] = {
        "lockstep": outcome.lockstep,
        "speedup": None if outcome.lockstep else speedup,
        "wall_s": round(outcome.wall_s, 3),
        "frames_recorded": int(log.per_frame["generated"].shape[1]),
        "interrupted": outcome.interrupted,
        "fleet_exit_code": outcome.fleet_exit_code,
        "companions": outcome.companions,
        "failed_companions": [c["uav"] for c in outcome.companions if c["exit_code"]],
    }
    return metrics
