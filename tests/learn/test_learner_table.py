"""experiments/learner_table.py: bad input, and a `uasnet` step that fails, are one clear
error and exit status 2, not a traceback."""

from __future__ import annotations

import json
import runpy
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.harness.paths import ROOT
from tests.learn.conftest import aoi_copy

SCRIPT = ROOT / "experiments" / "learner_table.py"


@pytest.fixture
def main() -> Callable[[list[str]], int]:
    return runpy.run_path(str(SCRIPT))["main"]


def test_bad_arguments_are_one_clear_error(
    tmp_path: Path, main: Callable[[list[str]], int], capsys: pytest.CaptureFixture[str]
) -> None:
    scen = str(aoi_copy(tmp_path, 10))
    out = str(tmp_path / "table")
    assert main([str(tmp_path / "nowhere.yaml"), "--out", out]) == 2
    assert "nowhere.yaml" in capsys.readouterr().err
    assert main([scen, "--seeds", "0,one", "--out", out]) == 2
    assert "--seeds '0,one': expected comma-separated integers" in capsys.readouterr().err
    assert main([scen, "--config", str(tmp_path / "missing.yaml"), "--out", out]) == 2
    assert "missing.yaml: config file not found" in capsys.readouterr().err
    listed = tmp_path / "listed.yaml"
    listed.write_text("- clip\n")
    assert main([scen, "--config", str(listed), "--out", out]) == 2
    assert "expected a mapping of config fields" in capsys.readouterr().err
    assert main([scen, "--variant", "lonely", "--out", out]) == 2
    assert "--variant needs NAME ALGO" in capsys.readouterr().err
    assert main([scen, "--variant", "v", "mf_hppo", "clip", "--out", out]) == 2
    assert "--variant v: expected FIELD=VALUE, got 'clip'" in capsys.readouterr().err


def test_a_failing_uasnet_step_is_named(
    tmp_path: Path, main: Callable[[list[str]], int], capsys: pytest.CaptureFixture[str]
) -> None:
    scen = str(aoi_copy(tmp_path, 10))
    args = [scen, "--algos", "no_such_algo", "--seeds", "0", "--no-heuristics"]
    assert main([*args, "--out", str(tmp_path / "table")]) == 2
    err = capsys.readouterr().err
    assert "learner_table: `uasnet train" in err
    assert "--algo no_such_algo" in err and "exit status 2" in err
    assert not (tmp_path / "table" / "results.json").exists()


def test_an_unreadable_metrics_file_in_its_own_run_is_named(
    tmp_path: Path, main: Callable[[list[str]], int], capsys: pytest.CaptureFixture[str]
) -> None:
    scen = str(aoi_copy(tmp_path, 10))
    out = tmp_path / "table"
    run = out / "runs" / "mf_hppo_s0"
    run.mkdir(parents=True)
    (run / "policy.onnx").write_bytes(b"finished")  # a finished run is not retrained
    (run / "metrics.csv").write_bytes(b"episode,wall_s\n\xff\xfe\x00\n")
    (out / "eval" / "mf_hppo_s0").mkdir(parents=True)
    (out / "eval" / "mf_hppo_s0" / "metrics.json").write_text(json.dumps({"per_episode": []}))
    args = [scen, "--algos", "mf_hppo", "--seeds", "0", "--no-heuristics", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"learner_table: {run / 'metrics.csv'}: cannot read the run's metrics" in err


def test_a_variant_trains_with_its_fields_in_a_file_beside_its_run(
    tmp_path: Path, main: Callable[[list[str]], int], capfd: pytest.CaptureFixture[str]
) -> None:
    scen = str(aoi_copy(tmp_path, 10))
    out = tmp_path / "table"
    args = [scen, "--variant", "wide_clip", "mf_hppo", "clip=-0.5", "--seeds", "0"]
    assert main([*args, "--no-heuristics", "--out", str(out)]) == 2
    config_file = out / "runs" / "wide_clip_s0.config.yaml"
    assert config_file.read_text() == "clip: -0.5\n"
    err = capfd.readouterr().err
    assert f"uasnet: {config_file}: clip must be in (0, 1)" in err  # uasnet train's own
    assert f"--config {config_file}` ended with exit status 2" in err
