"""One trial, run where Ray puts it: train (or resume, or reuse) and evaluate, in the trial's
folder of the store, and write its result.json last.

STORE/KEY/
  trial.json      what to run (grid.Plan's record): resolved scenario, algorithm and config
                  or heuristic, seed, budgets
  run/            the training run (`uasnet train`'s folder: checkpoints, metrics.csv,
                  policy.onnx); a killed trial resumes from its newest checkpoint
  trajectory.npz  the first evaluation episode's UAV positions, the sensors and waypoints
  result.json     the evaluation's metrics and the learning curve; its presence marks the
                  trial done, so it is written atomically and last

A trial holds an exclusive lock on STORE/KEY/.lock while it runs: a worker left over from a
killed driver and the resumed experiment never write one folder at once.
"""

from __future__ import annotations

import csv
import fcntl
import json
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.errors import UserError
from scenarios.files import atomic_path, versions, write_json
from scenarios.loader import scenario_from_dict

RESULT = "result.json"
TRIAL = "trial.json"
EPISODE_METRICS = (
    "packet_loss", "fading", "overflow", "overflow_rate", "delivered", "aoi_mean_s",
    "aoi_peak_s", "sensor_energy_j", "uav_energy_j",
)  # fmt: skip


def read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: not readable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: expected a JSON object")
    return data


def write_trial(trial_dir: Path, record: dict[str, Any]) -> None:
    """trial.json, unless the folder holds it already (a damaged one is written anew: the
    key determines what it holds)."""
    path = trial_dir / TRIAL
    try:
        if json.loads(path.read_text(encoding="utf-8")) == json.loads(json.dumps(record)):
            return
    except (OSError, ValueError):
        pass
    write_json(path, record)


def finished(trial_dir: Path) -> dict[str, Any] | None:
    path = trial_dir / RESULT
    return read_json(path) if path.is_file() else None


@contextmanager
def _locked(trial_dir: Path) -> Iterator[None]:
    trial_dir.mkdir(parents=True, exist_ok=True)
    with (trial_dir / ".lock").open("a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _episode_values(per_episode: list[dict[str, Any]]) -> dict[str, list[float]]:
    get = {
        "packet_loss": lambda e: e["packet_loss"]["total"],
        "fading": lambda e: e["packet_loss"]["fading"],
        "overflow": lambda e: e["packet_loss"]["overflow"],
        "overflow_rate": lambda e: e["overflow_rate"],
        "delivered": lambda e: e["delivered"],
        "aoi_mean_s": lambda e: e["aoi"]["mean_s"],
        "aoi_peak_s": lambda e: e["aoi"]["peak_s"],
        "sensor_energy_j": lambda e: e["sensor_energy_j"],
        "uav_energy_j": lambda e: e["uav_energy_j"],
    }
    return {m: [float(get[m](e)) for e in per_episode] for m in EPISODE_METRICS}


def _learning_curve(run_dir: Path) -> list[float]:
    with (run_dir / "metrics.csv").open(encoding="utf-8") as fh:
        return [float(r["cost"]) for r in csv.DictReader(fh)]


def _train(record: dict[str, Any], scenario: Any, run_dir: Path, device: str) -> Path:
    from policies.learners import runs

    algo = runs.algorithm(record["algo"], scenario)
    cfg = runs.make_config(algo, record["config"], f"{run_dir.parent / TRIAL} config")
    spec = runs.RunSpec(
        algo.name, cfg, int(record["seed"]), int(record["train_episodes"]), device, scenario
    )
    command = (
        f"uasnet train SCENARIO --algo {algo.name} --episodes {spec.episodes} "
        f"--seed {spec.seed} (trial {run_dir.parent.name} of an experiment)"
    )
    return runs.train_spec(spec, run_dir, command)


def run_trial(trial_dir: str | Path, device: str = "cpu") -> dict[str, Any]:
    """Run the trial in `trial_dir` (its trial.json) to its result.json; a finished trial's
    result is returned as it is."""
    from policies.evaluate import run_episodes, summarise

    trial_dir = Path(trial_dir)
    with _locked(trial_dir):
        started = time.monotonic()
        done = finished(trial_dir)
        if done is not None:
            return done
        record = read_json(trial_dir / TRIAL)
        scenario_data = dict(record["scenario"])
        source_dir = scenario_data.pop("source_dir", None)
        scenario = scenario_from_dict(
            scenario_data, source=str(trial_dir / TRIAL),
            source_dir=Path(source_dir) if source_dir else None,
        )  # fmt: skip
        t0 = time.monotonic()
        curve: list[float] = []
        if "algo" in record:
            policy = str(_train(record, scenario, trial_dir / "run", device).resolve())
            curve = _learning_curve(trial_dir / "run")
            train_wall_s = _last_wall_s(trial_dir / "run") or time.monotonic() - t0
        else:
            policy = record["heuristic"]
            train_wall_s = 0.0
        t1 = time.monotonic()
        evaluation = record["evaluation"]
        log = run_episodes(
            scenario, policy, int(evaluation["episodes"]), int(evaluation["seed"]),
            progress=False,
        )  # fmt: skip
        summary = summarise(log)
        eval_wall_s = time.monotonic() - t1
        with atomic_path(trial_dir / "trajectory.npz") as tmp, tmp.open("wb") as fh:
            np.savez_compressed(
                fh,
                positions_ned_m=log.positions_ned_m[0].astype(np.float32),
                sensor_ne_m=log.sensor_ne_m,
                waypoints_ne_m=(
                    log.waypoints_ne_m if log.waypoints_ne_m is not None else np.zeros((0, 0, 2))
                ),
            )
        per_episode = _episode_values(summary["per_episode"])
        result = {
            "key": trial_dir.name,
            "policy": log.policy,
            "train_episodes": record.get("train_episodes", 0),
            "eval_episodes": summary["episodes"],
            "eval_seed": evaluation["seed"],
            "metrics": {m: float(np.mean(v)) for m, v in per_episode.items()},
            "per_episode": per_episode,
            "curve": curve,
            "train_wall_s": round(train_wall_s, 3),
            "eval_wall_s": round(eval_wall_s, 3),
            "trial_wall_s": round(time.monotonic() - started, 3),
            "device": device,
            "versions": versions(),
        }
        write_json(trial_dir / RESULT, result)
        return result


def _last_wall_s(run_dir: Path) -> float:
    with (run_dir / "metrics.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return float(rows[-1]["wall_s"]) if rows and rows[-1].get("wall_s") else 0.0
