"""A training run killed with SIGKILL mid-way and resumed with --resume ends with the same
weights, bit for bit, as the same run uninterrupted: checkpoints hold the networks, target
networks, optimiser, replay memory, counters and every RNG state, and the envs' episodes
follow from the run seed and the episode count."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from policies.learners import runs
from tests.harness.paths import ROOT
from tests.learn.conftest import demo_copy, write_config

pytestmark = pytest.mark.timeout(240)
EPISODES = 24
"""12 rounds of 2 worlds, a checkpoint after each: the kill comes after the first."""


def command(scen: Path, cfg: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "uasnet", "train", str(scen), "--algo", "madrl_sa",
            "--episodes", str(EPISODES), "--seed", "5", "--config", str(cfg), "--out", str(out),
            "--device", "cpu", "--quiet", *extra]  # fmt: skip


def final_state(out: Path) -> dict:
    return torch.load(out / "checkpoints" / f"episode_{EPISODES:06d}.pt", weights_only=True)


def costs(out: Path) -> list[tuple[str, str, str]]:
    rows = csv.DictReader((out / "metrics.csv").open())
    return [(r["episode"], r["cost"], r["loss"]) for r in rows]


def test_a_killed_run_resumes_to_the_uninterrupted_runs_weights(tmp_path: Path) -> None:
    scen = demo_copy(tmp_path, 25)
    cfg = write_config(tmp_path, checkpoint_every=2, sensor_hidden=[32, 32])
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    # the uninterrupted run in this process (one run at a time: two torch processes on two
    # cores slow each other down several times over)
    runs.train(str(scen), "madrl_sa", whole, str(cfg), episodes=EPISODES, seed=5,
               device="cpu", progress=False)  # fmt: skip
    quiet = {"cwd": ROOT, "stdout": subprocess.DEVNULL, "stderr": subprocess.PIPE, "text": True}
    proc = subprocess.Popen(command(scen, cfg, killed), **quiet)
    first = killed / "checkpoints" / "episode_000002.pt"
    deadline = time.monotonic() + 120
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run ended before it could be killed"
    assert not (killed / "policy.onnx").exists()
    left = sorted(p.name for p in (killed / "checkpoints").glob("episode_*.pt"))
    assert left and f"episode_{EPISODES:06d}.pt" not in left

    resumed = subprocess.run(command(scen, cfg, killed, "--resume"), cwd=ROOT,
                             capture_output=True, text=True)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    a, b = final_state(whole), final_state(killed)
    for net in ("q", "q_target"):
        assert a[net].keys() == b[net].keys()
        for key in a[net]:
            assert torch.equal(a[net][key], b[net][key]), f"{net}.{key} differs"
    assert a["updates"] == b["updates"] > 0 and a["rng"] == b["rng"]
    assert costs(whole) == costs(killed)
    assert (whole / "policy.onnx").read_bytes() == (killed / "policy.onnx").read_bytes()
