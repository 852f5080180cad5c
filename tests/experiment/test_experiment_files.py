"""Experiment files: the schema's errors (one clear line naming file and field, exit 2), the
grid's expansion and its trial keys, and every shipped experiment file (no Ray here)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import torch

from tests.experiment.conftest import tiny_experiment, write_experiment
from tests.harness.paths import ROOT
from uasnet.cli import main
from uasnet.experiment.grid import plan


def check(path: Path, *extra: str) -> int:
    return main(["experiment", "check", str(path), *extra])


def test_check_lists_every_trial(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert check(write_experiment(tmp_path, tiny_experiment())) == 0
    out = capsys.readouterr().out
    assert "2 variant(s) x 2 policies, 4 trials (4 distinct)" in out
    assert "sensors.count=20, policy=madrl_sa, seed 0  (32 training episodes)" in out
    assert "sensors.count=10, policy=chsa  (heuristic)" in out


def _policies(**first: Any) -> list[dict[str, Any]]:
    return [{"name": "madrl_sa", "algo": "madrl_sa", "episodes": 8, **first}]


BAD: list[tuple[dict[str, Any], str]] = [
    ({"colour": "red"}, "colour: unknown field"),
    ({"claim": ""}, "claim: String should have at least 1 character"),
    ({"scenario": "nowhere"}, "nowhere: scenario file not found"),
    ({"sweep": {"sensors.count": [0]}}, "variant sensors.count=0: invalid scenario"),
    ({"sweep": {"sensors.count": [10], "sensors.colour": [1]}},
     "'sensors.colour' is not a scenario field"),
    ({"sweep": {"sensors.count": [10], "fleet.count.x": [1]}},
     "'fleet.count' is not a section of the scenario"),
    ({"sweep": {"sensors.count": []}}, "sweep.sensors.count: List should have at least 1 item"),
    ({"overrides": {"problem": "aoi"}}, "the sweep cannot change the problem"),
    ({"policies": _policies(algo="mf_hppo")}, "algorithm 'mf_hppo' solves the aoi problem"),
    ({"policies": _policies(algo="a2c")}, "unknown algorithm 'a2c'"),
    ({"policies": _policies(config={"learning_rate": "fast"})},
     "policies[0] (madrl_sa) config: field 'learning_rate'"),
    ({"policies": _policies(config={"colour": 1})}, "unknown field 'colour' for madrl_sa"),
    ({"policies": _policies(episodes=None)}, "a learner needs 'episodes'"),
    ({"policies": [{"name": "h", "heuristic": "max_aoi"}]}, "solves the aoi problem"),
    ({"policies": [{"name": "h", "heuristic": "x.onnx"}]}, "expected a heuristic name"),
    ({"policies": [{"name": "h", "heuristic": "rsa", "algo": "drl_sa"}]}, "exactly one of"),
    ({"policies": _policies() + _policies()}, "policy names must differ"),
    ({"seeds": [1, 1]}, "seeds must differ"),
    ({"figure": {"kind": "line", "x": "fleet.count"}}, "figure.x 'fleet.count' is not a sweep"),
    ({"figure": {"kind": "line"}}, "a line figure needs 'x'"),
    ({"figure": {"kind": "curve", "y": "packet_loss"}}, "set y: cost"),
    ({"figure": {"kind": "line", "x": "sensors.count", "series": ["fleet.count"]}},
     "figure.series 'fleet.count'"),
    ({"figure": {"kind": "line", "x": "sensors.count", "y": "joy"}}, "figure.y: Input should be"),
    ({"checks": [{"text": "t", "metric": "packet_loss", "of": {"fleet.count": 3},
                  "against": {}, "thesis_change_pct": 1}]}, "checks[0].of: 'fleet.count'"),
    ({"checks": [{"text": "t", "metric": "packet_loss", "of": {"policy": "madrl_sa"},
                  "against": {"policy": "lqca"}, "expect": "lower"}]},
     "checks[0].against.policy: 'lqca' is not in the grid (expected one of 'madrl_sa', 'chsa')"),
    ({"checks": [{"text": "t", "metric": "packet_loss", "of": {"sensors.count": 30},
                  "against": {"sensors.count": 10}, "expect": "lower"}]},
     "checks[0].of.sensors.count: 30 is not in the grid (expected one of 10, 20)"),
]  # fmt: skip


@pytest.mark.parametrize(("changes", "message"), BAD, ids=[m for _, m in BAD])
def test_a_bad_experiment_file_is_one_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], changes: dict[str, Any], message: str
) -> None:
    # the tiny grid's check names its policies and sweep values: only the cases about checks
    # keep one, so that each case meets its own error first
    path = write_experiment(tmp_path, tiny_experiment(**{"checks": [], **changes}))
    assert check(path) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"uasnet: {path}"), err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name: [unclosed", "not valid YAML at line 1"),
        ("- a list", "expected a mapping of experiment fields, got list"),
        ("a: &x 1\nb: *x\n", "aliases (*x) are not allowed"),
    ],
)
def test_unreadable_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert check(path) == 2
    assert message in capsys.readouterr().err
    assert check(tmp_path / "missing.yaml") == 2
    assert "experiment file not found" in capsys.readouterr().err


def test_run_arguments_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_experiment(tmp_path, tiny_experiment())
    for args, message in [
        (["--budget-scale", "0"], "--budget-scale must be in (0, 100]"),
        (["--cpus", "0"], "--cpus must be at least 1"),
        (["--max-concurrent", "0"], "--max-concurrent must be at least 1"),
        (["--address", "auto", "--cpus", "2"], "--cpus sizes a local Ray instance"),
        (["--address", "cluster"], "--address cluster: expected auto, HOST:PORT or ray://"),
        (["--address", "127.0.0.1:1"], "--address 127.0.0.1:1: no Ray cluster answers there"),
        (["--address", "ray://127.0.0.1:1"], "no Ray cluster answers there"),
        (["--cpus-per-trial", "0"], "--cpus-per-trial must be in (0, 1024], got 0.0"),
        (["--cpus-per-trial", "nan"], "--cpus-per-trial must be in (0, 1024], got nan"),
        (["--gpus-per-trial", "-1"], "--gpus-per-trial must be in [0, 64], got -1.0"),
        (["--gpus-per-trial", "inf"], "--gpus-per-trial must be in [0, 64], got inf"),
    ]:
        assert main(["experiment", "run", str(path), "--out", str(tmp_path / "o"), *args]) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_a_gpu_share_without_a_gpu_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_experiment(tmp_path, tiny_experiment())
    assert main(["experiment", "run", str(path), "--out", str(tmp_path / "o"),
                 "--gpus-per-trial", "0.5"]) == 2  # fmt: skip
    assert "--gpus-per-trial 0.5: this machine has no CUDA GPU" in capsys.readouterr().err


def test_trial_keys_name_what_a_result_depends_on(tmp_path: Path) -> None:
    base = plan(write_experiment(tmp_path / "a", tiny_experiment()))
    keys = {(t.policy, t.cell["sensors.count"]): t.key for t in base.trials}
    assert len(set(keys.values())) == 4
    # another experiment holding the same trials under other names shares their keys
    renamed = tiny_experiment(name="other", claim="another claim")
    renamed["policies"] = [
        {**renamed["policies"][0], "name": "mine"},
        {"name": "greedy", "heuristic": "chsa"},
    ]
    renamed["checks"] = []  # they name the old policy names
    other = plan(write_experiment(tmp_path / "b", renamed))
    assert {t.key for t in other.trials} == set(keys.values())
    # a preset's default written out is the same config
    explicit = tiny_experiment()
    explicit["policies"][0]["config"] = {**explicit["policies"][0]["config"], "double_dqn": True}
    assert {t.key for t in plan(write_experiment(tmp_path / "c", explicit)).trials} == set(
        keys.values()
    )
    # what changes a result changes the key
    scaled = plan(base.path, budget_scale=0.5)
    learned = [t for t in scaled.trials if t.seed is not None]
    assert {t.record["train_episodes"] for t in learned} == {16}
    assert {t.record["evaluation"]["episodes"] for t in scaled.trials} == {4}
    assert not {t.key for t in learned} & set(keys.values())
    heuristics = {t.key for t in scaled.trials if t.seed is None}
    assert heuristics <= set(keys.values())  # nothing of theirs was reduced
    seeds = plan(write_experiment(tmp_path / "d", tiny_experiment(seeds=[0, 1])))
    assert len({t.key for t in seeds.trials}) == 6
    first = plan(seeds.path, max_seeds=1)  # a quick look: its trials are the full run's
    assert (
        first.reduced and first.seeds == [0] and {t.key for t in first.trials} == set(keys.values())
    )
    lr = tiny_experiment()
    lr["policies"][0]["config"] = {**lr["policies"][0]["config"], "learning_rate": 1e-2}
    changed = plan(write_experiment(tmp_path / "e", lr))
    assert {t.key for t in changed.trials if t.seed is None} <= set(keys.values())
    assert not {t.key for t in changed.trials if t.seed is not None} & set(keys.values())


def test_the_sweep_and_overrides_reach_the_trial_scenarios(tmp_path: Path) -> None:
    p = plan(write_experiment(tmp_path, tiny_experiment(sweep={"sensors.count": [10, 20],
                                                              "fleet.count": [1, 2]})))  # fmt: skip
    assert len(p.variants) == 4 and len(p.trials) == 8
    for t in p.trials:
        s = t.record["scenario"]
        assert s["sensors"]["count"] == t.cell["sensors.count"]
        assert s["fleet"]["count"] == t.cell["fleet.count"]
        assert s["time"]["duration_s"] == 20


SHIPPED = sorted((ROOT / "experiments").glob("*.yaml"))


def test_experiments_are_shipped() -> None:
    assert len(SHIPPED) >= 12


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_experiment_file_is_valid(path: Path) -> None:
    p = plan(path)
    assert p.experiment.claim and p.experiment.thesis, path
    assert p.trials
