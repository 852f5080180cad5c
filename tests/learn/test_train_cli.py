"""`uasnet train` and `uasnet export`: the run folder, bad input (one clear line, exit 2),
and checkpoints refused when they are of another scenario or configuration."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import torch

from policies.learners import runs
from scenarios.errors import UserError
from tests.learn.conftest import demo_copy, write_config
from uasnet.cli import main


def train_cli(*args: str) -> int:
    return main(["train", *args, "--quiet"])


def test_a_run_folder_holds_config_metrics_curve_checkpoints_and_policy(
    tmp_path: Path, short_demo: Path
) -> None:
    out = tmp_path / "run"
    cfg = write_config(tmp_path)
    assert train_cli(str(short_demo), "--algo", "madrl_sa", "--episodes", "4", "--seed", "3",
                     "--config", str(cfg), "--out", str(out)) == 0  # fmt: skip
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == "madrl_sa" and config["seed"] == 3 and config["episodes"] == 4
    assert config["config"]["hidden"] == [64, 64] and config["config"]["head"] == "additive"
    assert config["config"]["architecture"] == "per_sensor"
    assert config["scenario"]["name"] == "demo_short"
    assert "uasnet train" in config["command"] and config["config_docs"]["n_step"]
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert [int(r["episode"]) for r in rows] == [0, 1, 2, 3]
    assert runs.read_metrics(out) == rows and runs.read_metrics(out, upto=2) == rows[:2]
    for r in rows:
        assert float(r["cost"]) == float(r["fading_loss"]) + float(r["overflow"])
        assert 0 <= float(r["epsilon"]) <= 1 and float(r["wall_s"]) >= 0
    assert (out / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "episode_000002.pt", "episode_000004.pt", "replay_000004.pt",
    ]  # fmt: skip
    state = torch.load(out / "checkpoints" / "episode_000004.pt", weights_only=True)
    assert state["format"] == runs.CHECKPOINT_FORMAT and state["episodes_done"] == 4
    assert {"q", "q_target", "optimizer", "rng", "torch_rng"} <= set(state)
    assert (out / "policy.onnx").stat().st_size > 0
    # export of an earlier checkpoint
    assert main(["export", str(out), "--checkpoint", "2", "--out", str(tmp_path / "p2.onnx")]) == 0
    assert (tmp_path / "p2.onnx").is_file()


def test_a_budget_is_rounded_up_to_whole_rounds(tmp_path: Path, short_demo: Path) -> None:
    out = tmp_path / "run"
    runs.train(str(short_demo), "madrl_sa", out, str(write_config(tmp_path)), episodes=3,
               device="cpu", progress=False)  # fmt: skip
    # two worlds side by side (num_envs 2): 3 asked, 4 trained, the 3 kept as asked
    assert json.loads((out / "config.json").read_text())["episodes"] == 3
    assert [int(r["episode"]) for r in runs.read_metrics(out)] == [0, 1, 2, 3]


def test_read_metrics_is_empty_before_a_first_episode_and_names_an_unreadable_file(
    tmp_path: Path,
) -> None:
    assert runs.read_metrics(tmp_path) == []
    (tmp_path / "metrics.csv").write_bytes(b"episode,cost\n0,\xff\xfe\n")
    with pytest.raises(UserError, match=r"metrics\.csv: cannot read the run.s metrics"):
        runs.read_metrics(tmp_path)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--algo", "a2c"], "unknown algorithm 'a2c'"),
        (["--algo", "madrl_sa", "--episodes", "0"], "--episodes must be in 1..1000000"),
        (["--algo", "madrl_sa", "--device", "tpu"], "--device must be auto, cpu or cuda"),
    ],
)
def test_bad_train_arguments_get_one_clear_line(
    tmp_path: Path, short_demo: Path, capsys: pytest.CaptureFixture[str], args: list[str],
    message: str,
) -> None:  # fmt: skip
    assert train_cli(str(short_demo), *args, "--out", str(tmp_path / "r")) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_a_negative_seed_is_refused_before_the_run_folder_is_made(
    tmp_path: Path, short_demo: Path
) -> None:
    """train() as experiments call it, past the CLI's own check of --seed."""
    out = tmp_path / "r"
    with pytest.raises(UserError, match=r"^--seed must be in 0\.\.9223372036854775807, got -1$"):
        runs.train(str(short_demo), "madrl_sa", out, episodes=2, seed=-1, progress=False)
    assert not out.exists()


def test_an_algorithm_of_the_other_problem_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert train_cli("mfhppo_paper", "--algo", "madrl_sa", "--out", str(tmp_path / "r")) == 2
    err = capsys.readouterr().err
    assert "solves the packet_loss problem" in err and "poses aoi" in err


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("n_stepp: 3\n", "unknown field 'n_stepp'"),
        ("n_step: three\n", "field 'n_step': expected an integer"),
        ("head: wide\n", "head must be 'flat', 'branching' or 'additive'"),
        ("head: additive\narchitecture: mlp\n", "head 'additive' needs architecture 'per_sensor'"),
        ("architecture: mlp\n", "(with 'mlp': head 'flat' or 'branching')"),
        ("learning_rate: .nan\n", "expected a finite number"),
        ("hidden: [64, true]\n", "expected a list of integers"),
        ("motion_speeds: [0.5, fast]\n", "field 'motion_speeds': expected a list of numbers"),
        ("motion_speeds: [0.5, 2]\n", "motion_speeds must be 1 to 16 fractions of v_max"),
        ("- 1\n", "expected a mapping of config fields"),
        ("a: [\n", "not valid YAML"),
        ("a: &x [1, 2]\nb: *x\n", "aliases (*x) are not allowed"),
        ("n_step: " + "[" * 40 + "]" * 40 + "\n", "nested deeper than 32 levels"),
        ("#" * (300 << 10) + "\n", "larger than 256 KiB"),
    ],
)
def test_bad_config_files_name_file_field_and_expectation(
    tmp_path: Path, short_demo: Path, capsys: pytest.CaptureFixture[str], text: str,
    message: str,
) -> None:  # fmt: skip
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    code = train_cli(str(short_demo), "--algo", "madrl_sa", "--config", str(cfg),
                     "--out", str(tmp_path / "r"))  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and message in err and str(cfg) in err, err
    assert not (tmp_path / "r" / "config.json").exists()


def test_resume_refuses_another_scenario_config_or_checkpoint(
    tmp_path: Path, short_demo: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    cfg = write_config(tmp_path)
    base = ["--algo", "madrl_sa", "--episodes", "2", "--config", str(cfg), "--out", str(out)]
    assert train_cli(str(short_demo), *base) == 0
    capsys.readouterr()
    # a second run into the same folder without --resume
    assert train_cli(str(short_demo), *base) == 2
    assert "holds a training run already" in capsys.readouterr().err
    # resume on another scenario
    other = demo_copy(tmp_path, 25, name="demo_other")
    assert train_cli(str(other), *base, "--resume") == 2
    assert "the run was started on scenario 'demo_short'" in capsys.readouterr().err
    # resume with another config
    cfg2 = write_config(tmp_path, "other.yaml", n_step=1)
    assert train_cli(str(short_demo), "--algo", "madrl_sa", "--config", str(cfg2),
                     "--out", str(out), "--resume") == 2  # fmt: skip
    assert "differs from the run's" in capsys.readouterr().err
    # a checkpoint of another configuration dropped into the folder
    run2 = tmp_path / "run2"
    assert train_cli(str(short_demo), "--algo", "drl_sa", "--episodes", "2", "--config",
                     str(cfg), "--out", str(run2)) == 0  # fmt: skip
    capsys.readouterr()
    (out / "checkpoints" / "episode_000009.pt").write_bytes(
        (run2 / "checkpoints" / "episode_000002.pt").read_bytes()
    )
    assert main(["export", str(out), "--out", str(tmp_path / "x.onnx")]) == 2
    assert "checkpoint of another configuration" in capsys.readouterr().err
    (out / "checkpoints" / "episode_000009.pt").write_bytes(b"not a checkpoint")
    assert main(["export", str(out), "--out", str(tmp_path / "x.onnx")]) == 2
    assert "not a readable checkpoint" in capsys.readouterr().err


def test_export_of_a_folder_that_is_no_run_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["export", str(tmp_path), "--out", str(tmp_path / "x.onnx")]) == 2
    assert "not a training run folder" in capsys.readouterr().err
    assert main(["export", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err == (
        f"uasnet: --out {tmp_path}: is a folder; give the path of the ONNX file to write\n"
    )
    out = tmp_path / "r"
    assert main(["export", str(out), "--checkpoint", "5", "--out", "x.onnx"]) == 2


def test_a_run_from_before_a_neutral_field_still_resumes_with_its_hash(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A field added after runs were made (`lstm_skip`, neutral False): a run folder written
    before it, whose config.json lacks it, reads it as the neutral value, keeps its hash and
    resumes; the field at another value is another configuration."""
    from tests.learn.conftest import aoi_copy, write_hppo_config

    scen = aoi_copy(tmp_path, 10)
    out = tmp_path / "run"
    cfg = write_hppo_config(tmp_path)
    runs.train(str(scen), "mf_hppo", out, str(cfg), episodes=4, seed=1, device="cpu",
               progress=False)  # fmt: skip
    last = out / "checkpoints" / "episode_000004.pt"
    last.unlink()  # as if killed after its first checkpoint
    written = json.loads((out / "config.json").read_text())
    assert written["config"]["lstm_skip"] is False  # every field is written
    del written["config"]["lstm_skip"]
    (out / "config.json").write_text(json.dumps(written))
    spec = runs.read_run(out)
    assert spec.config.lstm_skip is False and spec.config_hash == written["config_hash"]
    assert train_cli(str(scen), "--algo", "mf_hppo", "--out", str(out), "--resume") == 0
    assert last.is_file()
    # a preset that turned the field on would not change what the old folder reads as
    algo = runs.algorithm("mf_hppo")
    monkeypatch.setitem(algo.preset, "lstm_skip", True)
    assert runs.read_run(out).config.lstm_skip is False
    assert runs.make_config(algo, {}, "t").lstm_skip is True
    on = runs.make_config(algo, {**written["config"], "lstm_skip": True}, "t")
    assert runs.RunSpec("mf_hppo", on, 1, 4, "cpu", spec.scenario).config_hash != (spec.config_hash)
    monkeypatch.undo()
    skip_cfg = write_hppo_config(tmp_path, lstm_skip=True)
    assert train_cli(str(scen), "--algo", "mf_hppo", "--config", str(skip_cfg), "--out", str(out),
                     "--resume") == 2  # fmt: skip
    assert "differs from the run's" in capsys.readouterr().err
