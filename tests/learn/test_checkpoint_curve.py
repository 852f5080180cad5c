"""experiments/checkpoint_curve.py: each point is `uasnet eval`'s figure for that
checkpoint's exported file, a rerun keeps what its output holds, and bad input is one
clear error."""

from __future__ import annotations

import json
import runpy
import shutil
from pathlib import Path

import pytest

from policies.evaluate import run_episodes, summarise
from policies.learners import runs
from scenarios import load_scenario
from tests.harness.paths import ROOT
from tests.learn.conftest import aoi_copy, demo_copy, write_config, write_hppo_config

SCRIPT = ROOT / "experiments" / "checkpoint_curve.py"


def eval_mean(scen: Path, policy: str, episodes: int, seed: int, key: str) -> float:
    s = summarise(run_episodes(load_scenario(scen), policy, episodes, seed, progress=False))
    return float(s["aoi"]["mean_s"] if key == "aoi" else s["packet_loss"]["total"])


@pytest.fixture
def hppo_run(tmp_path: Path) -> tuple[Path, Path]:
    scen = aoi_copy(tmp_path, 20)
    run = tmp_path / "run"
    runs.train(str(scen), "mf_hppo", run, str(write_hppo_config(tmp_path)),
               episodes=4, seed=3, device="cpu", progress=False)  # fmt: skip
    return scen, run


def test_each_point_is_what_uasnet_eval_measures_for_that_checkpoint(
    tmp_path: Path, hppo_run: tuple[Path, Path]
) -> None:
    scen, run = hppo_run
    out, png = tmp_path / "curve.json", tmp_path / "curve.png"
    main = runpy.run_path(str(SCRIPT))["main"]
    args = [str(run), "--out", str(out), "--png", str(png), "--baseline", "rstd",
            "--episodes", "3", "--seed", "11", "--quiet"]  # fmt: skip
    assert main(args) == 0
    report = json.loads(out.read_text())
    entry = report["scenarios"]["aoi_short"]
    assert sorted(entry["checkpoints"], key=int) == ["2", "4"]
    first = runs.export(run, tmp_path / "first.onnx", 2)
    assert entry["checkpoints"]["2"]["mean"] == eval_mean(scen, str(first), 3, 11, "aoi")
    final = eval_mean(scen, str(run / "policy.onnx"), 3, 11, "aoi")
    assert entry["checkpoints"]["4"]["mean"] == final
    assert entry["checkpoints"]["2"]["mean"] != final
    assert entry["baselines"]["rstd"]["mean"] == eval_mean(scen, "rstd", 3, 11, "aoi")
    assert report["training_cost_per_episode"] == pytest.approx(
        [float(r.split(",")[2]) for r in (run / "metrics.csv").read_text().splitlines()[1:]]
    )
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_rerun_plays_only_what_is_missing_and_other_settings_start_afresh(
    tmp_path: Path, hppo_run: tuple[Path, Path]
) -> None:
    _, run = hppo_run
    out = tmp_path / "curve.json"
    main = runpy.run_path(str(SCRIPT))["main"]
    base = [str(run), "--out", str(out), "--episodes", "2", "--seed", "5", "--quiet"]
    assert main([*base, "--every", "4"]) == 0
    report = json.loads(out.read_text())
    assert list(report["scenarios"]["aoi_short"]["checkpoints"]) == ["4"]
    report["scenarios"]["aoi_short"]["checkpoints"]["4"]["mean"] = 99.0
    out.write_text(json.dumps(report))
    assert main(base) == 0
    points = json.loads(out.read_text())["scenarios"]["aoi_short"]["checkpoints"]
    assert sorted(points, key=int) == ["2", "4"] and points["4"]["mean"] == 99.0
    assert main([str(run), "--out", str(out), "--episodes", "2", "--seed", "6", "--quiet"]) == 0
    points = json.loads(out.read_text())["scenarios"]["aoi_short"]["checkpoints"]
    assert sorted(points, key=int) == ["2", "4"] and points["4"]["mean"] != 99.0


def test_export_best_writes_the_checkpoint_with_the_lowest_metric(
    tmp_path: Path, hppo_run: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    scen, run = hppo_run
    out, best = tmp_path / "curve.json", tmp_path / "best.onnx"
    main = runpy.run_path(str(SCRIPT))["main"]
    args = [str(run), "--out", str(out), "--episodes", "2", "--seed", "7", "--quiet"]
    assert main([*args, "--export-best", str(best)]) == 0
    report = json.loads(out.read_text())
    points = {int(k): f["mean"] for k, f in report["scenarios"]["aoi_short"]["checkpoints"].items()}
    assert sorted(points) == [2, 4] and points[2] != points[4]
    chosen = min(points, key=lambda k: points[k])
    assert report["best"] == {"checkpoint": chosen, "mean": points[chosen], "policy": str(best)}
    assert f"best: checkpoint {chosen} " in capsys.readouterr().out
    assert eval_mean(scen, str(best), 2, 7, "aoi") == points[chosen]
    # the other checkpoint wins once its figure is the lower (a kept entry edited by hand)
    other = 4 if chosen == 2 else 2
    report["scenarios"]["aoi_short"]["checkpoints"][str(other)]["mean"] = -1.0
    out.write_text(json.dumps(report))
    assert main([*args, "--export-best", str(best)]) == 0
    assert json.loads(out.read_text())["best"]["checkpoint"] == other
    assert eval_mean(scen, str(best), 2, 7, "aoi") != points[chosen]
    # equal figures: the earliest
    report["scenarios"]["aoi_short"]["checkpoints"]["2"]["mean"] = -2.0
    report["scenarios"]["aoi_short"]["checkpoints"]["4"]["mean"] = -2.0
    out.write_text(json.dumps(report))
    assert main([*args, "--export-best", str(best)]) == 0
    assert json.loads(out.read_text())["best"]["checkpoint"] == 2


def test_a_packet_loss_run_is_measured_in_packets(tmp_path: Path) -> None:
    scen = demo_copy(tmp_path, 10)
    run = tmp_path / "dqn"
    runs.train(str(scen), "drl_sa", run, str(write_config(tmp_path)), episodes=2, seed=0,
               device="cpu", progress=False)  # fmt: skip
    out = tmp_path / "curve.json"
    main = runpy.run_path(str(SCRIPT))["main"]
    assert main([str(run), "--out", str(out), "--episodes", "2", "--seed", "4", "--quiet"]) == 0
    entry = json.loads(out.read_text())["scenarios"]["demo_short"]
    assert entry["problem"] == "packet_loss"
    want = eval_mean(scen, str(run / "policy.onnx"), 2, 4, "packet_loss")
    assert entry["checkpoints"]["2"]["mean"] == want


def test_bad_input_is_one_clear_error(
    tmp_path: Path, hppo_run: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    scen, run = hppo_run
    out = str(tmp_path / "curve.json")
    main = runpy.run_path(str(SCRIPT))["main"]
    assert main([str(run), "--out", out, "--episodes", "0"]) == 2
    assert "--episodes 0: expected at least 1" in capsys.readouterr().err
    assert main([str(run), "--out", out, "--every", "0"]) == 2
    assert "--every 0: expected at least 1" in capsys.readouterr().err
    assert main([str(tmp_path / "nowhere"), "--out", out]) == 2
    assert "not a training run folder" in capsys.readouterr().err
    assert main([str(run), "--out", out, "--baseline", "no_such_policy", "--quiet"]) == 2
    assert "no_such_policy" in capsys.readouterr().err
    other = demo_copy(tmp_path, 10)
    assert main([str(run), "--out", out, "--scenario", str(other), "--quiet"]) == 2
    assert "checkpoint_curve: " in capsys.readouterr().err
    Path(out).write_text("[1, 2]")  # JSON, but not a report: replaced, not a traceback
    assert main([str(run), "--out", out, "--episodes", "2", "--every", "4", "--quiet"]) == 0
    assert list(json.loads(Path(out).read_text())["scenarios"]["aoi_short"]["checkpoints"]) == ["4"]
    assert main([str(run), "--out", out, "--export-best", str(tmp_path), "--quiet"]) == 2
    assert "is a folder; give a file path" in capsys.readouterr().err
    args = [str(run), "--out", out, "--scenario", str(scen), "--scenario", str(scen)]
    assert main([*args, "--export-best", str(tmp_path / "b.onnx"), "--quiet"]) == 2
    assert "--export-best: chooses on one scenario, got 2" in capsys.readouterr().err
    shutil.rmtree(run / "checkpoints")
    assert main([str(run), "--out", out]) == 2
    assert "no checkpoints yet" in capsys.readouterr().err
