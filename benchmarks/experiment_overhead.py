"""The experiment runner's overhead (issue 12), all in one run on the same machine:

- back_to_back_s: the grid's trials (training + evaluation) run one after another in one
  process with the threads a Ray worker of one CPU gets (one torch thread, OMP_NUM_THREADS=1,
  which Ray sets in its workers): the baseline;
- ray_1cpu_s: `uasnet experiment run` of the same grid on a local Ray instance of 1 CPU,
  from a fresh store (Ray start, scheduling, the trials, aggregation, figure);
- ray_2cpu_s: the same on 2 CPUs.

overhead = ray_1cpu_s / back_to_back_s - 1 (target: at most 0.05 on a 16-trial grid);
speedup_2cpu = ray_1cpu_s / ray_2cpu_s (target: near 2).

This machine's speed drifts by tens of percent over the minutes between the parts, so each
part's trial work is also summed from the trials' own result.json (`trial_wall_s`, timed
inside the process that ran the trial). Within one part that cancels the drift:
runner_overhead_1cpu = ray_1cpu_s / (its trials' sum) - 1 is the runner's own share (Ray
start, scheduling, aggregation, figure); trial_speed_ray_vs_back_to_back = (back-to-back
trials' sum) / (1-CPU trials' sum) shows how fast the same work ran in each part (1: as fast);
busy_2cpu = (2-CPU trials' sum) / (2 x ray_2cpu_s) is the share of the two CPUs' time spent
in trials.

The grid: a demo scenario cut to `--frames` frames, `--sensors` sensor counts x 2 learners
(MADRL-SA, DRL-SA) x 2 seeds = 16 trials of `--episodes` training episodes each.

    python benchmarks/experiment_overhead.py [--episodes 32] [--frames 40] [--out out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl_common import emit, environment  # noqa: E402


def grid(folder: Path, episodes: int, frames: int) -> Path:
    data = {
        "name": "overhead",
        "claim": "none: the runner's overhead",
        "thesis": "none",
        "scenario": "demo",
        "overrides": {"time.duration_s": frames},
        "sweep": {"sensors.count": [10, 20, 30, 40]},
        "policies": [
            {"name": "madrl_sa", "algo": "madrl_sa", "episodes": episodes,
             "config": {"num_envs": 4, "checkpoint_every": 16}},
            {"name": "drl_sa", "algo": "drl_sa", "episodes": episodes,
             "config": {"num_envs": 4, "checkpoint_every": 16}},
        ],
        "seeds": [0, 1],
        "evaluation": {"episodes": 4},
        "figure": {"kind": "line", "x": "sensors.count", "y": "packet_loss"},
    }  # fmt: skip
    path = folder / "overhead.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def back_to_back(path: Path, store: Path) -> float:
    """The grid's trials one after another in a child process with a Ray worker's threads."""
    child = subprocess.run(
        [sys.executable, __file__, "--back-to-back", str(path), str(store)],
        cwd=ROOT, check=True, capture_output=True, text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )  # fmt: skip
    return float(child.stdout.strip().splitlines()[-1])


def _run_back_to_back(path: Path, store: Path) -> float:
    import torch

    from uasnet.experiment.grid import plan
    from uasnet.experiment.trial import run_trial, write_trial

    torch.set_num_threads(1)
    p = plan(path)
    t0 = time.perf_counter()
    for t in p.trials:
        write_trial(store / t.key, t.record)
        run_trial(store / t.key)
    return time.perf_counter() - t0


def trials_s(store: Path) -> float:
    """The trials' own wall times (result.json's trial_wall_s), summed."""
    return sum(
        json.loads(r.read_text(encoding="utf-8"))["trial_wall_s"]
        for r in store.glob("*/result.json")
    )


def on_ray(path: Path, out: Path, cpus: int) -> float:
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "uasnet", "experiment", "run", str(path), "--out", str(out),
         "--cpus", str(cpus)],
        cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--out")
    ap.add_argument("--back-to-back", nargs=2, metavar=("GRID", "STORE"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.back_to_back:
        print(_run_back_to_back(Path(args.back_to_back[0]), Path(args.back_to_back[1])))
        return
    folder = Path(tempfile.mkdtemp(prefix="uasnet-overhead-"))
    try:
        path = grid(folder, args.episodes, args.frames)
        seq = back_to_back(path, folder / "sequential")
        print(f"back to back: {seq:.1f} s", file=sys.stderr, flush=True)
        ray1 = on_ray(path, folder / "ray1", 1)
        print(f"ray, 1 CPU: {ray1:.1f} s", file=sys.stderr, flush=True)
        ray2 = on_ray(path, folder / "ray2", 2)
        print(f"ray, 2 CPUs: {ray2:.1f} s", file=sys.stderr, flush=True)
        seq_trials = trials_s(folder / "sequential")
        ray1_trials = trials_s(folder / "ray1" / "trials")
        ray2_trials = trials_s(folder / "ray2" / "trials")
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    emit(
        {
            "benchmark": "experiment_overhead",
            "trials": 16,
            "train_episodes": args.episodes,
            "frames": args.frames,
            "back_to_back_s": round(seq, 2),
            "ray_1cpu_s": round(ray1, 2),
            "ray_2cpu_s": round(ray2, 2),
            "overhead": round(ray1 / seq - 1, 4),
            "overhead_target": 0.05,
            "speedup_2cpu": round(ray1 / ray2, 3),
            "back_to_back_trials_s": round(seq_trials, 2),
            "ray_1cpu_trials_s": round(ray1_trials, 2),
            "ray_2cpu_trials_s": round(ray2_trials, 2),
            "runner_overhead_1cpu": round(ray1 / ray1_trials - 1, 4),
            "runner_fixed_s": round(ray1 - ray1_trials, 2),
            "trial_speed_ray_vs_back_to_back": round(seq_trials / ray1_trials, 3),
            "busy_2cpu": round(ray2_trials / (2 * ray2), 3),
            "environment": environment(),
        },
        args.out,
    )


if __name__ == "__main__":
    main()
