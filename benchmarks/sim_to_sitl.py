"""Sim-to-SITL agreement (issue 4, part 5): `uasnet eval` vs `uasnet mission run` per seed.

For each policy and seed: one in-process episode (`uasnet eval --episodes 1 --seed S`, the
same code path: run_episodes + summarise) and one real-time SITL mission (`uasnet mission run
--speedup X --seed S`, a subprocess: fleet + radios in one process, one companion per UAV, real
UDP on free loopback ports probed here). Both draw the same world randomness (arrivals, fading,
harvests); the tracks differ (10 Hz companion control over MAVLink, GPS noise, wind).

Prints JSON: per seed and per policy mean packet loss (total, fading, overflow) and mean AoI
for both drivers, the relative difference of the means ((mission - eval) / eval) against the
issue's 10 % target, and diagnostics of where the two diverge (frames a companion missed,
per-frame cost differences: first diverging frame, share of the difference in the first
frames after the start).

    .venv/bin/python benchmarks/sim_to_sitl.py [--scenario scenarios/demo.yaml]
        [--policies lqca,chsa] [--seeds 5] [--speedup 10] [--lockstep] [--out FILE]

A policy of the other problem than the scenario's (e.g. rstd, max_aoi on demo.yaml's
packet-loss field) flies a copy of the scenario posing that problem (`problem_copy`: same
field and fleet; for AoI the UAVs start at home and fly the policy's velocity).

--lockstep: the lockstep half of part 5. The scenario is copied with GPS noise and wind off,
the missions run with `--lockstep` (companions control at the physics rate) and eval with
`--substeps physics_hz * dt_frame_s`; the per-frame costs must then be equal
(`all_frames_equal`; `divergence.*.frames_differing` is 0 for every seed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from mission_common import mission_command  # noqa: E402

TARGET = 0.10
METRICS = ("total", "fading", "overflow")


def run_eval(
    scenario_path: str, policy: str, seed: int, substeps: int | None = None
) -> dict[str, Any]:
    from policies.evaluate import run_episodes, summarise
    from scenarios.loader import load_scenario

    scenario = load_scenario(scenario_path)
    return summarise(run_episodes(scenario, policy, 1, seed, progress=False, substeps=substeps))


def quiet_copy(scenario_path: str, folder: Path) -> str:
    """The scenario with GPS noise and wind off (the lockstep comparison's conditions)."""
    import yaml

    data = yaml.safe_load(Path(scenario_path).read_text())
    data.setdefault("fleet", {}).update(gps_noise_m=0.0, wind_sigma_m_sqrt_s=0.0)
    path = folder / f"{Path(scenario_path).stem}_quiet.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def problem_copy(scenario_path: str, problem: str, folder: Path) -> str:
    """The scenario posing `problem` instead (AoI: no trajectory, start at home)."""
    import yaml

    data = yaml.safe_load(Path(scenario_path).read_text())
    if data.get("problem", "packet_loss") == problem:
        return scenario_path
    data["problem"] = problem
    fleet = data.setdefault("fleet", {})
    if problem == "aoi":
        fleet.pop("trajectory", None)
        fleet["start"] = "home"
    data.pop("policy", None)
    path = folder / f"{Path(scenario_path).stem}_{problem}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def policy_problem(policy: str) -> str | None:
    """The problem a heuristic solves (None for a policy file: the scenario's)."""
    from policies.runtime.catalogue import policy_names
    from scenarios.schema import Problem

    for problem in Problem:
        if policy.strip().lower() in policy_names(problem):
            return problem.value
    return None


def run_mission(
    scenario_path: str,
    policy: str,
    seed: int,
    speedup: float,
    out: Path,
    n_uav: int,
    lockstep: bool = False,
) -> tuple[dict[str, Any], float]:
    cmd = mission_command(
        scenario_path, out, n_uav, *(["--lockstep"] if lockstep else []),
        "--speedup", str(speedup), "--seed", str(seed), "--policy", policy,
    )  # fmt: skip
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=1200)
    wall = time.monotonic() - t0
    metrics = out / "metrics.json"
    if not metrics.exists():  # a mission that wrote nothing cannot be compared
        raise RuntimeError(
            f"mission {policy} seed {seed} exited {proc.returncode} without metrics:\n"
            f"{proc.stdout[-2000:]}{proc.stderr[-2000:]}"
        )
    m = json.loads(metrics.read_text())
    m["mission"]["exit_code"] = proc.returncode
    return m, wall


def decided_frames(out: Path) -> list[int]:
    """Per UAV: how many frames its companion decided in (the rest it missed)."""
    return [
        sum(1 for _ in p.open())
        for p in sorted((out / "decisions").glob("uav_*.jsonl"), key=lambda q: q.name)
    ]


def summary(m: dict[str, Any]) -> dict[str, float]:
    pl = m["packet_loss"]
    return {**{k: float(pl[k]) for k in METRICS}, "aoi_mean_s": float(m["aoi"]["mean_s"])}


def divergence(ev: dict[str, Any], mi: dict[str, Any], head: int) -> dict[str, Any]:
    """Where the per-frame costs differ (both metrics hold one episode's per-frame arrays)."""
    out: dict[str, Any] = {}
    for key in ("packet_loss", "aoi_mean_s"):
        a = np.asarray(ev["per_frame"][key], dtype=float)
        b = np.asarray(mi["per_frame"][key], dtype=float)
        n = min(len(a), len(b))
        d = b[:n] - a[:n]
        diff = np.flatnonzero(np.abs(d) > 1e-9)
        out[key] = {
            "first_diverging_frame": int(diff[0]) if diff.size else None,
            "frames_differing": int(diff.size),
            "sum_diff": float(d.sum()),
            f"sum_diff_first_{head}_frames": float(d[:head].sum()),
        }
    return out


def rel(mission: float, ev: float) -> float | None:
    return None if ev == 0 else (mission - ev) / ev


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="scenarios/demo.yaml")
    ap.add_argument("--policies", default="lqca,chsa")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1")
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--lockstep", action="store_true", help="lockstep missions, noise off")
    ap.add_argument("--keep", help="keep the mission folders here (default: a temp dir)")
    ap.add_argument("--out", help="also write the JSON here")
    args = ap.parse_args()

    from scenarios.loader import load_scenario

    scenario_path = str(Path(args.scenario).resolve())
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    head = 10
    tmp = tempfile.TemporaryDirectory(prefix="sim_to_sitl_") if args.keep is None else None
    base = Path(args.keep) if args.keep else Path(tmp.name)  # type: ignore[union-attr]
    base.mkdir(parents=True, exist_ok=True)
    substeps = None
    if args.lockstep:
        scenario_path = quiet_copy(scenario_path, base)
    sc = load_scenario(scenario_path)
    if args.lockstep:
        substeps = round(sc.time.physics_hz * sc.time.dt_frame_s)
    scenario_of = {
        p: problem_copy(scenario_path, policy_problem(p) or sc.problem.value, base)
        for p in policies
    }
    result: dict[str, Any] = {
        "benchmark": "sim_to_sitl",
        "mode": "lockstep, GPS noise and wind off" if args.lockstep else "real time",
        "eval_substeps": substeps or sc.time.train_substeps,
        "scenario": sc.name,
        "scenario_path": scenario_path,
        "scenario_per_policy": {p: Path(s).name for p, s in scenario_of.items()},
        "frames": sc.frames,
        "uavs": sc.fleet.count,
        "speedup": None if args.lockstep else args.speedup,
        "seeds": seeds,
        "target_rel_diff": TARGET,
        "policies": {},
    }
    try:
        for policy in policies:
            per_seed = []
            path = scenario_of[policy]
            for seed in seeds:
                ev = run_eval(path, policy, seed, substeps)
                out = base / f"{policy}_seed{seed}"
                mi, wall = run_mission(
                    path, policy, seed, args.speedup, out, sc.fleet.count, args.lockstep
                )
                decided = decided_frames(out)
                row = {
                    "seed": seed,
                    "eval": summary(ev),
                    "mission": summary(mi),
                    "mission_wall_s": round(wall, 2),
                    "mission_frames_recorded": mi["mission"]["frames_recorded"],
                    "frames_decided_per_uav": decided,
                    "frames_missed": int(sum(sc.frames - d for d in decided)),
                    "mission_exit_code": mi["mission"]["exit_code"],
                    "failed_companions": mi["mission"]["failed_companions"],
                    "companion_errors": sorted(
                        {c["error"] for c in mi["mission"]["companions"] if c["error"]}
                    ),
                    "divergence": divergence(ev, mi, head),
                }
                per_seed.append(row)
                print(
                    f"{policy} seed {seed}: eval {row['eval']} mission {row['mission']} "
                    f"missed {row['frames_missed']} ({wall:.1f} s)",
                    file=sys.stderr,
                )
            keys = (*METRICS, "aoi_mean_s")
            means = {
                side: {k: float(np.mean([r[side][k] for r in per_seed])) for k in keys}
                for side in ("eval", "mission")
            }
            paired = {
                k: {
                    "mean": float(np.mean([r["mission"][k] - r["eval"][k] for r in per_seed])),
                    "std": float(np.std([r["mission"][k] - r["eval"][k] for r in per_seed], ddof=1))
                    if len(per_seed) > 1
                    else 0.0,
                }
                for k in keys
            }
            rd = {k: rel(means["mission"][k], means["eval"][k]) for k in keys}
            checked = {"packet_loss_total": rd["total"], "aoi_mean_s": rd["aoi_mean_s"]}
            result["policies"][policy] = {
                "per_seed": per_seed,
                "mean": means,
                "rel_diff": rd,
                "paired_diff_mission_minus_eval": paired,
                "frames_missed_total": int(sum(r["frames_missed"] for r in per_seed)),
                "seeds_with_failed_companions": [
                    r["seed"] for r in per_seed if r["failed_companions"]
                ],
                "within_target": {
                    k: (v is not None and abs(v) <= TARGET) for k, v in checked.items()
                },
            }
    finally:
        if tmp is not None:
            tmp.cleanup()
    result["all_within_target"] = all(
        all(p["within_target"].values()) for p in result["policies"].values()
    )
    if args.lockstep:
        result["all_frames_equal"] = all(
            all(
                d["frames_differing"] == 0 and r["mission_frames_recorded"] == sc.frames
                for r in p["per_seed"]
                for d in r["divergence"].values()
            )
            for p in result["policies"].values()
        )
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
