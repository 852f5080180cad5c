"""`uasnet eval`: metrics.json with every promised key, real PNG plots, reproducible results."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from policies.evaluate import run_episodes, summarise
from scenarios import load_scenario
from tests.harness.paths import ROOT, SCENARIO_DIR

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_eval_cli_writes_metrics_and_plots(tmp_path: Path, uasnet_cmd: list[str]) -> None:
    out = tmp_path / "res"
    run = subprocess.run(
        [
            *uasnet_cmd,
            "eval",
            "scenarios/madrl_sa_paper.yaml",
            "--policy",
            "chsa",
            "--episodes",
            "3",
            "--seed",
            "1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr
    m = json.loads((out / "metrics.json").read_text())
    for key in (
        "generated",
        "delivered",
        "dropped",
        "queued_at_end",
        "overflow_rate",
        "per_episode",
        "resolved_scenario",
        "versions",
    ):
        assert key in m
    assert set(m["packet_loss"]) >= {"fading", "overflow", "total"}
    assert set(m["aoi"]) >= {"mean_s", "peak_s"}
    assert len(m["per_episode"]) == 3 and m["episodes"] == 3
    assert m["packet_loss"]["total"] == m["packet_loss"]["fading"] + m["packet_loss"]["overflow"]
    for ep in m["per_episode"]:  # conservation of packets, per episode
        assert ep["initial_queued"] + ep["generated"] == (
            ep["delivered"] + ep["dropped"] + ep["queued_at_end"]
        )
        assert ep["dropped"] == ep["packet_loss"]["overflow"]
    assert m["overflow_rate"] == sum(e["dropped"] for e in m["per_episode"]) / sum(
        e["generated"] for e in m["per_episode"]
    )
    assert m["versions"]["numpy"] == np.__version__
    assert m["resolved_scenario"]["sensors"]["count"] == 100
    assert yaml.safe_load((out / "scenario.yaml").read_text())["name"] == "madrl_sa_paper"
    for png in ("trajectories.png", "cost.png"):
        data = (out / png).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporaries
    assert "packet loss per episode" in run.stdout


def test_results_do_not_depend_on_episode_count_or_batching() -> None:
    sc = load_scenario(SCENARIO_DIR / "demo.yaml")
    a = summarise(run_episodes(sc, "rsa", 3, 42, progress=False))["per_episode"]
    b = summarise(run_episodes(sc, "rsa", 5, 42, progress=False))["per_episode"]
    assert a[:1] == b[:1]  # same seed, same first episode (policy seeded per batch)
    assert [e["seed"] for e in a] == [e["seed"] for e in b[:3]]
    c = summarise(run_episodes(sc, "chsa", 3, 42, progress=False))["per_episode"]
    d = summarise(run_episodes(sc, "chsa", 5, 42, progress=False))["per_episode"]
    assert c == d[:3]  # a deterministic policy: identical episodes whatever the batch
    e = summarise(run_episodes(sc, "chsa", 3, 43, progress=False))["per_episode"]
    assert e != c


def test_eval_rejects_bad_arguments(tmp_path: Path, uasnet_cmd: list[str]) -> None:
    (tmp_path / "file").write_text("x")
    for extra, needle in [
        (["--policy", "nope"], "unknown policy"),
        (["--episodes", "0"], "at least 1"),
        (["--out", str(tmp_path / "file")], "not a folder"),
    ]:
        run = subprocess.run(
            [*uasnet_cmd, "eval", "demo", *extra],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
        )
        assert run.returncode == 2, run.stderr
        assert needle in run.stderr and "Traceback" not in run.stderr


def test_the_trajectory_figure_draws_one_panel_per_scenario(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import runpy

    figure = runpy.run_path(str(ROOT / "experiments" / "trajectory_figure.py"))
    out = tmp_path / "fig.png"
    args = ["aoi_demo", "mfhppo_square", "--policy", "max_aoi", "--out", str(out)]
    assert figure["main"](args) == 0
    data = out.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 20_000
    bad = figure["main"](["aoi_demo", "--policy", "rsa", "--out", str(tmp_path / "x.png")])
    err = capsys.readouterr().err
    assert bad == 2 and "packet_loss problem" in err and not (tmp_path / "x.png").exists()


def test_the_paper_learning_curves_draw_every_run_the_raw_figures_hold(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import runpy

    figure = runpy.run_path(str(ROOT / "experiments" / "paper_learning_curves.py"))
    wc = {
        "config_changes": {"train_every": 2},  # not a run: no curve
        "work_conserving_additive_head": {"training_cost_per_episode": [3.0, 2.0, 1.0]},
        "drl_sa_additive_head_seed_1": {"training_cost_per_episode": [4.0, 3.0]},
    }
    (tmp_path / "madrl_sa_work_conserving.json").write_text(json.dumps({"madrl_sa_paper": wc}))
    paper = {"training_cost_per_episode": {"madrl_sa": [5.0] * 30}}
    (tmp_path / "madrl_sa_paper_results.json").write_text(json.dumps(paper))
    out = tmp_path / "curves.png"
    assert figure["main"](["--figures", str(tmp_path), "--out", str(out)]) == 0
    assert "3 runs drawn" in capsys.readouterr().out
    assert out.read_bytes()[:8] == PNG_MAGIC
    mean = figure["moving_average"]([float(k) for k in range(30)], figure["WINDOW"]["reduced"])
    assert mean[0] == 0 and mean[4] == 2 and mean[29] == sum(range(10, 30)) / 20
    wc |= {
        "thesis_budget_seed_0": {"training_cost_per_episode": [9.0] * 50},
        "thesis_budget_seed_2": {"training_cost_per_episode": [8.0] * 50},
        "drl_sa_thesis_budget_seed_0": {"training_cost_per_episode": [7.0] * 50},
    }
    (tmp_path / "madrl_sa_work_conserving.json").write_text(json.dumps({"madrl_sa_paper": wc}))
    thesis = tmp_path / "thesis.png"
    args = ["--figures", str(tmp_path), "--budget", "thesis", "--out", str(thesis)]
    assert figure["main"](args) == 0
    assert "3 runs drawn" in capsys.readouterr().out
    assert thesis.read_bytes()[:8] == PNG_MAGIC
    assert figure["main"](["--figures", str(tmp_path), "--out", str(out)]) == 0
    assert "3 runs drawn" in capsys.readouterr().out  # the reduced budget's runs alone
    (tmp_path / "madrl_sa_paper_results.json").unlink()
    assert figure["main"](["--figures", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    assert "cannot read the raw figures" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_the_aoi_settings_figure_groups_each_settings_seeds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import runpy

    figure = runpy.run_path(str(ROOT / "experiments" / "aoi_settings_curves.py"))

    def run(setting: str, seed: int, curve: list[float], greedy_s: float) -> dict:
        return {"thesis_setting": setting, "seed": seed, "training_aoi_per_episode_s": curve,
                "greedy_mfhppo_paper": {"mean_aoi_s": greedy_s}}  # fmt: skip

    runs = {
        "team_s1": run("team reward", 1, [4.0, 4.0, 4.0], 12.0),
        "base": run("nothing", 0, [3.0, 1.0], 7.0),
        "team": run("team reward", 0, [2.0, 2.0], 10.0),
    }
    evaluation = {"mfhppo_paper": {"rstd": {"mean_aoi_s": 14.0}, "max_aoi": {"mean_aoi_s": 5.0}}}
    results = {figure["BLOCK"]: {"runs": runs}, "evaluation": evaluation}
    found = figure["settings"](results)
    assert [s.label for s in found] == ["team reward", "nothing"]
    assert found[0].seeds == [0, 1] and found[0].greedy_aoi_s == [10.0, 12.0]
    # the seeds' trailing means over the episodes both have: (2, 2) and (4, 4)
    assert figure["mean_curve"](found[0].training_aoi_s).tolist() == [3.0, 3.0]
    assert figure["mean_curve"](found[1].training_aoi_s).tolist() == [3.0, 2.0]
    (tmp_path / "aoi_paper_results.json").write_text(json.dumps(results))
    out = tmp_path / "settings.png"
    assert figure["main"](["--figures", str(tmp_path), "--out", str(out)]) == 0
    assert "3 runs drawn" in capsys.readouterr().out
    assert out.read_bytes()[:8] == PNG_MAGIC
    del runs["base"]["seed"]
    (tmp_path / "aoi_paper_results.json").write_text(json.dumps(results))
    assert figure["main"](["--figures", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    assert "cannot read the raw figures" in capsys.readouterr().err
    (tmp_path / "aoi_paper_results.json").write_text(json.dumps({figure["BLOCK"]: {"runs": {}}}))
    assert figure["main"](["--figures", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    assert "no runs under" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_the_budget_figure_averages_each_algorithms_seeds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import runpy

    figure = runpy.run_path(str(ROOT / "experiments" / "aoi_budget_curves.py"))

    def run(algo: str, seed: int, curve: list[float], greedy_s: float) -> dict:
        greedy = {f"greedy_{lay}": {"mean_aoi_s": greedy_s + k} for k, lay in
                  enumerate(figure["LAYOUTS"])}  # fmt: skip
        return {"algo": algo, "seed": seed, "training_aoi_per_episode_s": curve, **greedy}

    runs = {
        "ppo_s1": run("ppo", 1, [6.0, 6.0, 6.0], 5.0),
        "mf": run("mf_hppo", 0, [3.0, 1.0], 7.0),
        "ppo": run("ppo", 0, [2.0, 2.0], 4.0),
    }
    evaluation = {lay: {"max_aoi": {"mean_aoi_s": 4.5}} for lay in figure["LAYOUTS"]}
    results = {figure["BLOCK"]: {"runs": runs}, "evaluation": evaluation}
    found = figure["learners"](results)
    assert [ln.algo for ln in found] == ["ppo", "mf_hppo"]
    assert found[0].seeds == [0, 1]
    assert found[0].greedy_aoi_s["mfhppo_square"] == [6.0, 7.0]
    raw, smooth = figure["mean_curves"](found[0].training_aoi_s)  # the 2 episodes both have
    assert raw.tolist() == [4.0, 4.0] and smooth.tolist() == [4.0, 4.0]
    raw, smooth = figure["mean_curves"](found[1].training_aoi_s)
    assert raw.tolist() == [3.0, 1.0] and smooth.tolist() == [3.0, 2.0]
    (tmp_path / "aoi_paper_results.json").write_text(json.dumps(results))
    out = tmp_path / "budget.png"
    assert figure["main"](["--figures", str(tmp_path), "--out", str(out)]) == 0
    assert "3 runs drawn" in capsys.readouterr().out
    assert out.read_bytes()[:8] == PNG_MAGIC
    del runs["mf"]["algo"]
    (tmp_path / "aoi_paper_results.json").write_text(json.dumps(results))
    assert figure["main"](["--figures", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    assert "cannot read the raw figures" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
