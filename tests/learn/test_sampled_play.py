"""experiments/sampled_play.py: its greedy way is `uasnet eval`'s figure for the run's
exported policy, its sampled ways differ, and it refuses runs it cannot sample."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import numpy as np
import pytest

from policies.evaluate import run_episodes
from policies.learners import runs
from scenarios import load_scenario
from tests.harness.paths import ROOT
from tests.learn.conftest import aoi_copy, demo_copy, write_config, write_hppo_config

SCRIPT = ROOT / "experiments" / "sampled_play.py"


def test_the_greedy_way_is_what_uasnet_eval_measures_and_sampling_changes_the_play(
    tmp_path: Path,
) -> None:
    scen = aoi_copy(tmp_path, 20)
    run = tmp_path / "run"
    policy = runs.train(str(scen), "mf_hppo", run, str(write_hppo_config(tmp_path)),
                        episodes=2, seed=3, device="cpu", progress=False)  # fmt: skip
    out = tmp_path / "play.json"
    main = runpy.run_path(str(SCRIPT))["main"]
    assert main([str(run), "--episodes", "3", "--seed", "11", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["algo"] == "mf_hppo" and report["checkpoint_episodes"] == 2
    log = run_episodes(load_scenario(scen), str(policy), 3, 11, progress=False)
    evaluated = log.per_frame["aoi_mean_s"].mean(axis=1)
    assert report["greedy"]["mean_aoi_s"] == pytest.approx(float(evaluated.mean()), abs=1e-9)
    assert report["greedy"]["delivered_per_episode"] == pytest.approx(
        float(log.per_frame["delivered"].sum()) / 3
    )
    sampled = {w: report[w]["mean_aoi_s"] for w in ("sampled", "sensor_sampled")}
    assert all(v != report["greedy"]["mean_aoi_s"] for v in sampled.values())
    # the LSTM state zeroed before every frame plays another policy than the state carried
    assert report["greedy_state_zeroed"]["mean_aoi_s"] != report["greedy"]["mean_aoi_s"]
    ways = ("greedy", "sampled", "sensor_sampled", "velocity_sampled", "greedy_state_zeroed")
    for way in ways:
        figures = report[way]
        for share in (
            "nobody_share",
            "same_sensor_as_last_frame_share",
            "uav_frames_at_edge_share",
        ):
            assert 0.0 <= figures[share] <= 1.0
        assert np.isfinite(figures["mean_aoi_s"]) and figures["mean_aoi_s"] > 0


def test_a_run_without_a_gaussian_or_a_missing_checkpoint_is_one_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scen = demo_copy(tmp_path, 10)
    run = tmp_path / "dqn"
    runs.train(str(scen), "drl_sa", run, str(write_config(tmp_path)), episodes=2, seed=0,
               device="cpu", progress=False)  # fmt: skip
    main = runpy.run_path(str(SCRIPT))["main"]
    assert main([str(run)]) == 2
    assert "drl_sa run has no Gaussian velocity" in capsys.readouterr().err
    assert main([str(run), "--checkpoint", "7"]) == 2
    assert "no checkpoint at episode 7" in capsys.readouterr().err
    assert main([str(tmp_path / "nowhere")]) == 2
    assert "not a training run folder" in capsys.readouterr().err
