"""A policy trained by `uasnet train` and written by `uasnet export` flies a lockstep SITL
mission (`uasnet mission run --policy FILE.onnx --lockstep`) exactly as `uasnet eval`
scores it: the same cost in every frame (issue 10, part 4)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.bridge.test_mission_lockstep import assert_mission_equals_eval, short_demo
from tests.harness.mission import run_mission
from tests.learn.conftest import write_config
from uasnet.cli import main

pytestmark = pytest.mark.timeout(420)


def test_an_exported_madrl_sa_policy_flies_the_lockstep_mission_as_eval_scores_it(
    tmp_path: Path,
) -> None:
    scen = short_demo(tmp_path, frames=20)
    run_dir = tmp_path / "run"
    assert main(["train", str(scen), "--algo", "madrl_sa", "--episodes", "4", "--seed", "2",
                 "--config", str(write_config(tmp_path)), "--out", str(run_dir),
                 "--device", "cpu", "--quiet"]) == 0  # fmt: skip
    policy = tmp_path / "exported.onnx"
    assert main(["export", str(run_dir), "--out", str(policy)]) == 0
    out = tmp_path / "out"
    run = run_mission(scen, out, "--policy", str(policy), "--seed", "4")
    assert run.returncode == 0, run.stdout + run.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["lockstep"] is True and m["mission"]["failed_companions"] == []
    assert m["mission"]["frames_recorded"] == 20
    assert assert_mission_equals_eval(scen, out, str(policy), 4) >= 0
