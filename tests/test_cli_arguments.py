"""The `uasnet` command line's checks before any work: seed options refuse what numpy cannot
seed with (one argparse line, exit 2), `mission run` refuses a policy its companions could
not load before it starts a process, an --out folder that cannot be written is refused before
the episodes, flights or trials whose results go there, and the parser's copies of the SITL's
defaults are the SITL's."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from scenarios.errors import UserError
from scenarios.files import output_folder
from uasnet.cli import build_parser, main
from uasnet.commands import SEED_MAX, seed_arg
from uasnet.commands import sitl as sitl_command

MF_HPPO_DEMO = (
    Path(__file__).resolve().parents[1] / "policies" / "trained" / "mf_hppo_aoi_demo.onnx"
)
EXPERIMENT_FILE = Path(__file__).resolve().parents[1] / "experiments" / "demo_learning_rates.yaml"

SEED_OPTIONS = [
    (["eval", "demo"], "--seed"),
    (["sweep", "demo"], "--seed"),
    (["train", "demo", "--algo", "madrl_sa", "--out", "r"], "--seed"),
    (["mission", "run", "demo"], "--seed"),
    (
        [
            "companion",
            "--scenario",
            "demo",
            "--uav",
            "0",
            "--connect",
            "udpin://127.0.0.1:14540",
            "--radio",
            "udpout://127.0.0.1:24600",
        ],
        "--seed",
    ),
    (["radio", "serve", "demo", "--vehicles", "udpin://127.0.0.1:14550"], "--seed"),
    (["sitl", "serve", "demo"], "--radio-seed"),
]


@pytest.mark.parametrize(("command", "option"), SEED_OPTIONS)
@pytest.mark.parametrize("value", ["-1", str(SEED_MAX + 1), "seven", "1.5"])
def test_a_seed_option_refuses_what_is_no_seed(
    command: list[str], option: str, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        main([*command, option, value])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}: expected an integer in 0..{SEED_MAX}, got {value!r}" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(("command", "option"), SEED_OPTIONS)
def test_a_seed_option_takes_the_whole_range(command: list[str], option: str) -> None:
    for value in (0, SEED_MAX):
        args = build_parser().parse_args([*command, option, str(value)])
        assert getattr(args, option.removeprefix("--").replace("-", "_")) == value


def test_seed_arg_parses_plain_integers() -> None:
    assert seed_arg("42") == 42 and seed_arg(" 7 ") == 7


def test_the_parser_defaults_are_the_sitl_defaults() -> None:
    from sitl.lockstep import DEFAULT_RADIO_WAIT_S, DEFAULT_SILENCE_S
    from sitl.radio.endpoint import DEFAULT_BASE_PORT

    assert sitl_command.DEFAULT_SILENCE_S == DEFAULT_SILENCE_S
    assert sitl_command.RADIO_WAIT_S == DEFAULT_RADIO_WAIT_S
    assert sitl_command.DEFAULT_BASE_PORT == DEFAULT_BASE_PORT


@pytest.mark.parametrize(
    ("policy", "message"),
    [
        ("nosuch", "unknown policy 'nosuch'"),
        ("junk.onnx", "policy file junk.onnx is not a usable ONNX model"),
        ("mf_hppo_policy", "does not fit scenario 'demo': the problem is 'aoi' in the file"),
    ],
)
def test_a_policy_the_companions_cannot_fly_is_refused_before_the_mission_starts(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    policy: str,
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "junk.onnx").write_bytes(b"\x08\x01not a model")
    if policy == "mf_hppo_policy":
        policy = str(MF_HPPO_DEMO)
    out = tmp_path / "out"
    assert main(["mission", "run", "demo", "--policy", policy, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()  # nothing started, nothing written


@pytest.mark.parametrize(
    ("command", "message"),
    [
        (
            ["mission", "run", "demo", "--speedup", "inf"],
            "--speedup must be in (0, 10000], got inf",
        ),
        (["mission", "run", "demo", "--speedup", "0"], "--speedup must be in (0, 10000], got 0.0"),
        (["sitl", "serve", "demo", "--speedup", "nan"], "--speedup must be in (0, 10000], got nan"),
        (["sitl", "serve", "demo", "--duration", "-5"], "--duration must be positive"),
        (
            ["radio", "serve", "demo", "--vehicles", "udpin://127.0.0.1:14550", "--speedup", "inf"],
            "--speedup must be in (0, 10000], got inf",
        ),
    ],
)
def test_speed_ups_and_durations_out_of_range_are_refused(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    command: list[str],
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(command) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def _must_not_run(*args: object, **kwargs: object) -> None:
    raise AssertionError("the work started before its --out folder was checked")


@pytest.mark.parametrize(
    ("command", "work"),
    [
        (["eval", "demo", "--episodes", "1"], ("policies.evaluate", "run_episodes")),
        (["sweep", "demo"], ("policies.sweep", "sweep_speed_modulation")),
        (["mission", "run", "demo", "--lockstep"], ("uasnet.mission", "fly_mission")),
        (
            ["experiment", "run", str(EXPERIMENT_FILE)],
            ("uasnet.experiment.driver", "run_trials"),
        ),
    ],
)
def test_an_out_folder_that_cannot_be_written_is_refused_before_the_work(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    command: list[str],
    work: tuple[str, str],
) -> None:
    module, name = work
    monkeypatch.setattr(importlib.import_module(module), name, _must_not_run)
    (tmp_path / "a_file").write_text("")
    out = tmp_path / "a_file" / "results"
    assert main([*command, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--out {out}: cannot write there (Not a directory)" in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_eval_refuses_a_bad_policy_before_it_makes_the_out_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "results"
    assert main(["eval", "demo", "--policy", "nosuch", "--out", str(out)]) == 2
    assert "unknown policy 'nosuch'" in capsys.readouterr().err
    assert not out.exists()


def test_output_folder_makes_the_folder_and_leaves_no_probe(tmp_path: Path) -> None:
    folder = output_folder(tmp_path / "a" / "b")
    assert folder.is_dir() and list(folder.iterdir()) == []
    (tmp_path / "f").write_text("")
    with pytest.raises(UserError, match=r"--store .*f: exists and is not a folder"):
        output_folder(tmp_path / "f", "--store")
