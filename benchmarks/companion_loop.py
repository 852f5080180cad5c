"""Companion loop performance (issue 4, "Performance"), JSON out.

1. Per-frame latency on the companion from the last telemetry message received to the
   frame's setpoint sent (target p99 < 5 ms). A real-time SITL fleet with its radios
   (`uasnet sitl serve --radio`, a subprocess) and one companion process per UAV, as in
   `uasnet mission run`; each companion is this script in --worker mode: the stock
   CompanionRunner, subclassed here only to timestamp (autopilot_bridge is not edited):
     t_tel   the last message from the vehicle handed to the link's listeners (wall clock,
             time.perf_counter) before the frame's decision (policy.act) starts;
     t_send  the first SET_POSITION_TARGET_LOCAL_NED written to the socket after the
             frame's decision set it (OffboardSession sends a changed setpoint at once).
   latency = t_send - t_tel; also its parts (telemetry -> decision start, policy.act, act ->
   setpoint set, set -> written), radio scan received -> setpoint written, the last input
   (telemetry or scan, whichever came later) -> setpoint written, and the spacing of the
   vehicle's messages as the companion receives them. The runner asks for LOCAL_POSITION_NED
   at 50 Hz and, once a frame's radio scan is in, decides on the next one
   (RunnerOptions.position_hz, fresh_state), so the latency is the loop's own work.
2. Kalman filter update cost (autopilot_bridge/estimator.py PositionVelocityFilter): a
   position update, a horizontal-velocity update, both including the predict step.
3. A full demo mission's wall time at x10 (`uasnet mission run`, a subprocess).

    .venv/bin/python benchmarks/companion_loop.py [--scenario scenarios/demo.yaml]
        [--speedup 10] [--policy lqca] [--skip-mission] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from mission_common import mission_command  # noqa: E402

from tests.harness.ports import free_api_block, free_gcs_port, free_udp_block  # noqa: E402

CLI = [sys.executable, "-m", "uasnet"]
SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"


def stats_ms(values: list[float]) -> dict[str, float | int]:
    a = np.asarray(values, dtype=float) * 1e3
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "median_ms": round(float(np.median(a)), 4),
        "p90_ms": round(float(np.percentile(a, 90)), 4),
        "p99_ms": round(float(np.percentile(a, 99)), 4),
        "max_ms": round(float(a.max()), 4),
        "mean_ms": round(float(a.mean()), 4),
    }


# ---------------------------------------------------------------- the worker (one companion)
def worker(args: argparse.Namespace) -> int:
    from autopilot_bridge.radio import RadioClient
    from autopilot_bridge.runner import CompanionRunner, DecisionLog, speedup_clock
    from autopilot_bridge.vehicle import Vehicle
    from policies.runtime.loader import load_policy
    from scenarios.loader import load_scenario

    sc = load_scenario(args.scenario)
    policy = load_policy(args.policy, sc)
    clock = speedup_clock(args.speedup)
    lock = threading.Lock()
    last_tel = [float("nan")]
    arrivals: list[float] = []
    samples: list[dict[str, float]] = []

    class TimedPolicy:
        """The policy, timestamped: the frame's decision starts and ends here."""

        def __init__(self, inner: Any, runner_ref: list[Any]) -> None:
            self.inner = inner
            self.name = getattr(inner, "name", args.policy)
            self.ref = runner_ref

        def reset(self, seeds: Any) -> None:
            self.inner.reset(seeds)

        def act(self, obs: Any) -> Any:
            r = self.ref[0]
            t0 = time.perf_counter()
            with lock:
                tel = last_tel[0]
            out = self.inner.act(obs)
            t1 = time.perf_counter()
            if r is not None and r.flying:
                r.pending = {"t_tel": tel, "t_act0": t0, "t_act1": t1, "t_scan": r.t_scan}
            return out

    class TimedRunner(CompanionRunner):
        pending: dict[str, float] | None = None
        flying = False
        t_scan = float("nan")

        def take_off(self) -> None:
            super().take_off()
            stream = self.session.stream
            inner_set = stream.set

            def timed_set(sp: Any) -> None:  # called under the link's lock
                inner_set(sp)
                p = self.pending
                if p is not None and "t_set" not in p:
                    p["t_set"] = time.perf_counter()

            stream.set = timed_set  # type: ignore[method-assign]
            self.flying = True

        def wait_scan(self, frame: int) -> Any:
            scan = super().wait_scan(frame)
            self.t_scan = time.perf_counter()
            return scan

    with Vehicle.connect(args.connect, timeout_s=10.0, clock=clock) as vehicle:
        conn = vehicle.conn

        def on_msg(msg: Any, now: float) -> None:
            with lock:
                last_tel[0] = time.perf_counter()
                arrivals.append(last_tel[0])

        conn.add_listener(on_msg)
        inner_send = conn.send
        ref: list[Any] = [None]

        def timed_send(msg: Any) -> None:
            inner_send(msg)
            r = ref[0]
            if r is None or msg.get_type() != SETPOINT:
                return
            p = r.pending
            if p is not None and "t_set" in p:
                p["t_send"] = time.perf_counter()
                samples.append(p)
                r.pending = None

        conn.send = timed_send  # type: ignore[method-assign]
        radio = RadioClient(args.radio, sysid=1 + args.uav, clock=clock)
        try:
            runner = TimedRunner(
                sc, args.uav, vehicle, radio, TimedPolicy(policy, ref), clock, DecisionLog(args.log)
            )
            ref[0] = runner
            report = runner.run()
        finally:
            radio.close()
    Path(args.samples).write_text(
        json.dumps(
            {
                "uav": args.uav,
                "frames": report.frames,
                "missed": report.missed,
                "samples": samples,
                "telemetry_interarrival_s": np.diff(arrivals).tolist(),
            }
        )
    )
    return 0


# ------------------------------------------------------------------------------ the parts
def latency(scenario: str, speedup: float, policy: str, tmp: Path) -> dict[str, Any]:
    from scenarios.loader import load_scenario
    from sitl.model.seeds import episode_seeds

    sc = load_scenario(scenario)
    n = sc.fleet.count
    taken: set[int] = set()
    api, gcs, radio = free_api_block(n, taken), free_gcs_port(n, taken), free_udp_block(n, taken)
    # start the episode once every companion is in control, where the fleet offers that
    from sitl.episode_start import EPISODE_STARTS

    start = ["--radio-start", "offboard"] if "offboard" in EPISODE_STARTS else []
    fleet_log = (tmp / "fleet.log").open("wb")
    fleet = subprocess.Popen(
        [
            *CLI,
            "sitl",
            "serve",
            scenario,
            "--radio",
            "--speedup",
            str(speedup),
            "--api-base-port",
            str(api),
            "--gcs-port",
            str(gcs),
            "--radio-base-port",
            str(radio),
            "--no-tlog",
            "--radio-seed",
            str(episode_seeds(sc.run.seed, 1)[0]),
            *start,
        ],
        stdout=fleet_log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        cwd=ROOT,
    )
    workers = []
    try:
        deadline = time.monotonic() + 30
        while "sensor radio ports" not in (tmp / "fleet.log").read_text(errors="replace"):
            if fleet.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("fleet did not start: " + (tmp / "fleet.log").read_text())
            time.sleep(0.05)
        for k in range(n):
            cmd = [
                sys.executable,
                __file__,
                "--worker",
                "--scenario",
                scenario,
                "--speedup",
                str(speedup),
                "--policy",
                policy,
                "--uav",
                str(k),
                "--connect",
                f"udpin://127.0.0.1:{api + k}",
                "--radio",
                f"udpout://127.0.0.1:{radio + k}",
                "--samples",
                str(tmp / f"samples_{k}.json"),
                "--log",
                str(tmp / f"decisions_{k}.jsonl"),
            ]
            log = (tmp / f"worker_{k}.log").open("wb")
            workers.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT))
        budget = (
            sc.fleet.altitude_m / sc.fleet.limits.v_up_max_m_s + sc.time.duration_s + 60
        ) / speedup + 90
        for w in workers:
            w.wait(timeout=budget)
    finally:
        for w in workers:
            if w.poll() is None:
                w.kill()
                w.wait()
        fleet.terminate()
        try:
            fleet.wait(15)
        except subprocess.TimeoutExpired:
            fleet.kill()
            fleet.wait()
        fleet_log.close()
    per_uav, rows, gaps = [], [], []
    for k, w in enumerate(workers):
        path = tmp / f"samples_{k}.json"
        if w.returncode != 0 or not path.exists():
            tail = (tmp / f"worker_{k}.log").read_text(errors="replace")[-1500:]
            raise RuntimeError(f"companion worker {k} exited {w.returncode}:\n{tail}")
        d = json.loads(path.read_text())
        per_uav.append(
            {"uav": k, "frames": d["frames"], "missed": d["missed"], "samples": len(d["samples"])}
        )
        rows += d["samples"]
        gaps += d["telemetry_interarrival_s"]

    def col(f: str, t: str) -> list[float]:
        return [r[t] - r[f] for r in rows if np.isfinite(r[f]) and np.isfinite(r[t])]

    total = col("t_tel", "t_send")
    p99 = stats_ms(total).get("p99_ms", float("inf"))
    return {
        "scenario": sc.name,
        "speedup": speedup,
        "policy": policy,
        "uavs": per_uav,
        "telemetry_to_setpoint": stats_ms(total),
        "target_p99_ms": 5.0,
        "p99_within_target": bool(p99 < 5.0),
        "parts": {
            "telemetry_to_decision_start": stats_ms(col("t_tel", "t_act0")),
            "policy_act": stats_ms(col("t_act0", "t_act1")),
            "decision_to_setpoint_set": stats_ms(col("t_act1", "t_set")),
            "setpoint_set_to_written": stats_ms(col("t_set", "t_send")),
        },
        "radio_scan_to_setpoint": stats_ms(col("t_scan", "t_send")),
        "last_input_to_setpoint": stats_ms(
            [r["t_send"] - max(r["t_tel"], r["t_scan"]) for r in rows if np.isfinite(r["t_tel"])]
        ),
        "telemetry_interarrival": stats_ms(gaps),
        "python_switch_interval_ms": sys.getswitchinterval() * 1e3,
        "radio_start": start[1] if start else "airborne",
    }


def kalman(n: int = 20000) -> dict[str, Any]:
    from autopilot_bridge.estimator import PositionVelocityFilter

    rng = np.random.default_rng(0)
    kf = PositionVelocityFilter()
    kf.update_position(0.0, (0.0, 0.0, -100.0), (2.0, 2.0, 3.0))
    pos = rng.normal(0.0, 2.0, (n, 3)).tolist()
    vel = rng.normal(0.0, 0.3, (n, 2)).tolist()
    tp, tv = [], []
    for i in range(n):
        t = 0.1 * (i + 1)
        p = (pos[i][0] + 5 * t, pos[i][1], pos[i][2] - 100)
        a = time.perf_counter()
        kf.update_position(t, p, (2.0, 2.0, 3.0))
        b = time.perf_counter()
        kf.update_horizontal_velocity(t + 0.05, (5 + vel[i][0], vel[i][1]), 0.3)
        c = time.perf_counter()
        tp.append(b - a)
        tv.append(c - b)

    def us(x: list[float]) -> dict[str, float]:
        a = np.asarray(x[100:]) * 1e6  # first updates warm caches
        return {
            "median_us": round(float(np.median(a)), 2),
            "p99_us": round(float(np.percentile(a, 99)), 2),
            "mean_us": round(float(a.mean()), 2),
        }

    return {
        "updates": n,
        "position_update_with_predict": us(tp),
        "horizontal_velocity_update_with_predict": us(tv),
    }


def mission_wall(scenario: str, speedup: float, tmp: Path) -> dict[str, Any]:
    from scenarios.loader import load_scenario

    n = load_scenario(scenario).fleet.count
    out = tmp / "mission"
    t0 = time.monotonic()
    proc = subprocess.run(
        mission_command(scenario, out, n, "--speedup", str(speedup)),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=900,
    )
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"mission exited {proc.returncode}: {proc.stderr[-1500:]}")
    m = json.loads((out / "metrics.json").read_text())
    sc = load_scenario(scenario)
    climb = sc.fleet.altitude_m / sc.fleet.limits.v_up_max_m_s
    return {
        "wall_s": round(wall, 2),
        "speedup": speedup,
        "frames_recorded": m["mission"]["frames_recorded"],
        "failed_companions": m["mission"]["failed_companions"],
        "episode_sim_s": sc.time.duration_s,
        "ideal_episode_wall_s": sc.time.duration_s / speedup,
        "climb_sim_s_at_v_up_max": round(climb, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "demo.yaml"))
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--policy", default="lqca")
    ap.add_argument("--skip-mission", action="store_true", help="no full-mission wall time")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    for a in ("--uav", "--connect", "--radio", "--samples", "--log"):
        ap.add_argument(a, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        args.uav = int(args.uav)
        return worker(args)
    scenario = str(Path(args.scenario).resolve())
    with tempfile.TemporaryDirectory(prefix="companion_loop_") as d:
        tmp = Path(d)
        result: dict[str, Any] = {
            "benchmark": "companion_loop",
            "environment": {
                "python": sys.version.split()[0],
                "platform": platform.platform(),
                "cpu_count": os.cpu_count(),
            },
            "latency": latency(scenario, args.speedup, args.policy, tmp),
            "kalman": kalman(),
        }
        if not args.skip_mission:
            result["mission"] = mission_wall(scenario, args.speedup, tmp)
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
