"""`uasnet experiment run` through real local Ray: a 2-variant x 2-policy x 1-seed grid at a
tiny budget. Its driver is SIGKILLed while a training trial is between checkpoints; the same
command resumes it, and the worker training a trial then is SIGKILLed too (Tune retries the
trial); the finished trials are kept, the interrupted training resumes from its checkpoints
and ends with the result of an uninterrupted run; a last run reuses every trial (no Ray).

The kills wait on files the trials write (a result, a checkpoint that is not the last),
never on a wall-clock guess; the worker is stopped (SIGSTOP) before the check that it is
still mid-training, so that it cannot finish in between."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import pytest

from tests.experiment.conftest import tiny_experiment, write_experiment
from tests.harness.paths import ROOT

WAIT_S = 240.0
"""Bound of a wait for the driver to reach a state (a hang fails the test, not the suite)."""
TRAIN_EPISODES = 16
"""The learners' training episodes at the test's budget scale (32 x 0.5)."""
T = TypeVar("T")


def command(path: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "uasnet", "experiment", "run", str(path), "--out", str(out),
            "--cpus", "2", "--budget-scale", "0.5"]  # fmt: skip


def run(path: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(command(path, out), cwd=ROOT, capture_output=True, text=True,
                          timeout=WAIT_S, check=False)  # fmt: skip


def start(path: Path, out: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(command(path, out), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip


def trial_dirs(out: Path) -> list[Path]:
    return (
        [d for d in (out / "trials").iterdir() if d.is_dir()] if (out / "trials").is_dir() else []
    )


def newest_checkpoint(trial: Path) -> int:
    names = (trial / "run" / "checkpoints").glob("episode_*.pt")
    return max((int(p.stem.split("_")[1]) for p in names), default=0)


def mid_training(out: Path, after: dict[Path, int] | None = None) -> Path | None:
    """A learner's trial folder between two checkpoints (one written, not the last), past
    its checkpoint in `after` where it has one there."""
    for d in trial_dirs(out):
        newest = newest_checkpoint(d)
        past = (after or {}).get(d, 0)
        if not (d / "result.json").is_file() and max(past, 0) < newest < TRAIN_EPISODES:
            return d
    return None


def session_processes(session: int, marker: bytes = b"") -> list[int]:
    """The processes of a driver started in its own session (Ray's raylet, agents and workers
    stay in it) whose command line holds `marker`."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            if os.getsid(int(proc.name)) == session and marker in (proc / "cmdline").read_bytes():
                pids.append(int(proc.name))
        except (OSError, ProcessLookupError):
            continue
    return pids


def trial_workers(session: int) -> list[int]:
    """The Ray workers running trials: Tune's function-trainable actors."""
    return session_processes(session, b"ray::ImplicitFunc")


def wait_for(driver: subprocess.Popen[str], state: Callable[[], T | None], what: str) -> T:
    deadline = time.monotonic() + WAIT_S
    while (found := state()) is None:
        assert driver.poll() is None, f"the driver ended before {what}"
        assert time.monotonic() < deadline, f"no {what} within {WAIT_S} s"
        time.sleep(0.02)
    return found


def kill_session(driver: subprocess.Popen[str]) -> None:
    """What Ray started for a driver (its agents, its workers) goes with it."""
    for pid in session_processes(driver.pid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.fixture(scope="module")
def killed_and_resumed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp("experiment")
    path = write_experiment(folder, tiny_experiment())
    out = folder / "out"
    driver = start(path, out)
    try:
        killed_in = wait_for(driver, lambda: mid_training(out), "trial between checkpoints")
        os.kill(driver.pid, signal.SIGKILL)
        driver.communicate(timeout=30)
    finally:
        kill_session(driver)
    done_before = {d.name: (d / "result.json").read_bytes() for d in trial_dirs(out)
                   if (d / "result.json").is_file()}  # fmt: skip
    checkpoints = {p.name: p.stat().st_mtime_ns
                   for p in (killed_in / "run" / "checkpoints").glob("episode_*")}  # fmt: skip
    progress = {d: newest_checkpoint(d) for d in trial_dirs(out)}

    def stopped_mid_training() -> list[int] | None:
        if mid_training(out, progress) is None:
            return None
        workers = trial_workers(driver.pid)
        for pid in workers:
            os.kill(pid, signal.SIGSTOP)
        if not workers or mid_training(out, progress) is None:  # it finished meanwhile
            for pid in workers:
                os.kill(pid, signal.SIGCONT)
            return None
        return workers

    driver = start(path, out)
    try:
        workers = wait_for(driver, stopped_mid_training, "resumed trial between checkpoints")
        for pid in workers:
            os.kill(pid, signal.SIGKILL)
        stdout, stderr = driver.communicate(timeout=WAIT_S)
    finally:
        kill_session(driver)
    resumed = subprocess.CompletedProcess(driver.args, driver.returncode, stdout, stderr)
    return {"path": path, "out": out, "killed_in": killed_in, "done_before": done_before,
            "checkpoints": checkpoints, "workers_killed": workers, "resumed": resumed}  # fmt: skip


def test_a_killed_worker_is_retried(killed_and_resumed: dict[str, Any]) -> None:
    assert killed_and_resumed["workers_killed"]
    log = (killed_and_resumed["out"] / "ray.log").read_text(errors="replace")
    assert "ActorDiedError" in log  # Tune saw the worker die, and retried its trial


def test_the_resumed_run_writes_results_summary_and_figure(
    killed_and_resumed: dict[str, Any],
) -> None:
    r, out = killed_and_resumed["resumed"], killed_and_resumed["out"]
    assert r.returncode == 0, r.stderr
    before = len(killed_and_resumed["done_before"])
    assert f"tiny: 4 trials, {before} finished before, {4 - before} to run (budget scale 0.5)" in (
        r.stdout
    )
    assert r.stdout.count("\ntrial ") + r.stdout.startswith("trial ") == 4 - before
    for noise in ("View detailed results", "Trial status", "ray.tune", "INFO"):
        assert noise not in r.stdout + r.stderr
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 4
    assert {(row["sensors.count"], row["policy"]) for row in rows} == {
        ("10", "madrl_sa"), ("20", "madrl_sa"), ("10", "chsa"), ("20", "chsa"),
    }  # fmt: skip
    assert {row["budget_scale"] for row in rows} == {"0.5"}
    assert {row["train_episodes"] for row in rows if row["policy"] == "madrl_sa"} == {"16"}
    assert {row["eval_episodes"] for row in rows} == {"4"}
    for row in rows:
        assert float(row["packet_loss"]) == pytest.approx(
            float(row["fading"]) + float(row["overflow"])
        )
        assert float(row["trial_wall_s"]) >= float(row["eval_wall_s"]) > 0  # it holds the eval
    summary = (out / "summary.md").read_text()
    assert "Reduced budget: x0.5" in summary and "| sensors.count | policy | seeds |" in summary
    assert "| MADRL-SA against CHSA at J=20 | packet_loss | -40.0 % |" in summary
    assert (out / "tiny.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    checks = json.loads((out / "summary.json").read_text())["checks"]
    csv_mean = {(row["sensors.count"], row["policy"]): float(row["packet_loss"]) for row in rows}
    assert checks[0]["of"] == pytest.approx(csv_mean[("20", "madrl_sa")])
    assert checks[0]["against"] == pytest.approx(csv_mean[("20", "chsa")])


def test_trials_finished_before_the_kill_are_kept(killed_and_resumed: dict[str, Any]) -> None:
    out = killed_and_resumed["out"]
    assert killed_and_resumed["done_before"]
    for key, content in killed_and_resumed["done_before"].items():
        assert (out / "trials" / key / "result.json").read_bytes() == content


def test_the_killed_training_resumed_from_its_checkpoint(
    killed_and_resumed: dict[str, Any],
) -> None:
    """Its checkpoints from before the kill are untouched (no restart), every episode is in
    its metrics once, and its result equals that of the same trial run uninterrupted."""
    import torch

    from uasnet.experiment.trial import run_trial

    trial = killed_and_resumed["killed_in"]
    for name, mtime in killed_and_resumed["checkpoints"].items():
        assert (trial / "run" / "checkpoints" / name).stat().st_mtime_ns == mtime
    episodes = [int(r["episode"]) for r in csv.DictReader((trial / "run" / "metrics.csv").open())]
    assert episodes == list(range(TRAIN_EPISODES))
    fresh = trial.parent.parent.parent / "uninterrupted" / trial.name
    fresh.mkdir(parents=True)
    shutil.copy(trial / "trial.json", fresh / "trial.json")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as in a Ray worker of one CPU
    try:
        again = run_trial(fresh)
    finally:
        torch.set_num_threads(threads)
    resumed = json.loads((trial / "result.json").read_text())
    assert resumed["per_episode"] == again["per_episode"]
    assert resumed["curve"] == again["curve"]


def test_a_finished_experiment_is_reused_without_ray(
    killed_and_resumed: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    from uasnet.cli import main

    out = killed_and_resumed["out"]
    results = {d.name: (d / "result.json").read_bytes() for d in trial_dirs(out)}
    tune_runs = sorted(p.name for p in (out / "ray_results").iterdir())
    (out / "results.csv").unlink()
    assert main(command(killed_and_resumed["path"], out)[3:]) == 0
    assert "tiny: 4 trials, 4 finished before, 0 to run" in capsys.readouterr().out
    assert {d.name: (d / "result.json").read_bytes() for d in trial_dirs(out)} == results
    assert sorted(p.name for p in (out / "ray_results").iterdir()) == tune_runs
    assert len(list(csv.DictReader((out / "results.csv").open()))) == 4
    assert "ray" not in sys.modules  # nothing left to run: Ray is not even imported


def test_the_claims_table_rows_state_thesis_measured_and_budget(
    killed_and_resumed: dict[str, Any],
) -> None:
    import runpy

    claims = runpy.run_path(str(ROOT / "experiments" / "claims_table.py"))
    summary = json.loads((killed_and_resumed["out"] / "summary.json").read_text())
    change = summary["checks"][0]["measured_change_pct"]
    (row,) = claims["rows"](killed_and_resumed["out"])
    assert row.startswith("| tiny | MADRL-SA against CHSA at J=20 | -40 % | ")
    assert f"| {change:+.0f} % |" in row and row.endswith("| x0.5 |")
