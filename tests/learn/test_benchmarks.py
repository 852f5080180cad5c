"""The learner benchmarks (benchmarks/train_throughput.py, sensor_network.py, compute_floor.py,
lstm_backward.py) run end to end on short scenarios with small configs, and their figures
hold together: the budget arithmetic, the two ways of computing a network agreeing, the
rounding. Nothing here depends on how fast the machine is; a benchmark that crashes on a
preset (as sensor_network.py did on the additive head) fails here."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest

from tests.harness.paths import ROOT
from tests.learn.conftest import aoi_copy, demo_copy, write_config, write_hppo_config

FRAMES = 10
THESIS_EPISODES = {"madrl_sa": 1_000, "drl_sa": 1_000, "madqn": 3_000, "mf_hppo": 3_000}


def run_benchmark(
    name: str, args: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> dict[str, Any]:
    """benchmarks/NAME.py's main() with `args` as its command line; the JSON it wrote."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location(
        f"bench_{name}", ROOT / "benchmarks" / f"{name}.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / f"{name}.json"
    monkeypatch.setattr(sys, "argv", [name, *args, "--out", str(out)])
    module.main()
    return json.loads(out.read_text())


def setup(tmp_path: Path, algo: str, **changes: object) -> list[str]:
    """--scenario / --algo / --config for a FRAMES-frame copy of demo (packet loss) or
    aoi_demo (AoI) and a small config."""
    if algo in ("madrl_sa", "drl_sa"):
        scenario, config = demo_copy(tmp_path, FRAMES), write_config(tmp_path, **changes)
    elif algo == "madqn":
        scenario, config = aoi_copy(tmp_path, FRAMES), write_config(tmp_path, **changes)
    else:
        scenario, config = aoi_copy(tmp_path, FRAMES), write_hppo_config(tmp_path, **changes)
    return ["--scenario", str(scenario), "--algo", algo, "--config", str(config)]


def close(measured: float, expected: float, rel: float) -> bool:
    """Equal within `rel`: compute_floor prints 4 significant digits (5e-4 each figure)."""
    return math.isclose(measured, expected, rel_tol=rel)


@pytest.mark.parametrize("algo", ["madrl_sa", "mf_hppo", "madqn"])
def test_train_throughput_projection_follows_from_its_rates(
    algo: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    r = run_benchmark(
        "train_throughput", [*setup(tmp_path, algo), "--episodes", "4"], tmp_path, monkeypatch
    )
    rates = r["agent_steps_per_s"]
    assert r["algo"] == algo and r["config_file"].endswith(".yaml")
    assert r["num_envs"] == 2 and r["agents"] == 3
    assert all(rates[k] > 0 for k in ("env_alone", "acting", "training"))
    assert r["timed_episodes"] == 4  # 4 // 2 rounds of 2 worlds
    assert r["thesis_episodes"] == THESIS_EPISODES[algo]
    # the rates are printed as whole agent-steps/s, the ratio to 3 decimals, the minutes to 1
    train, env = rates["training"], rates["env_alone"]
    minutes = r["thesis_episodes"] * FRAMES * r["agents"] / 60
    assert minutes / (train + 0.5) - 0.05 <= r["projected_thesis_budget_min"]
    assert r["projected_thesis_budget_min"] <= minutes / (train - 0.5) + 0.05
    ratio = r["training_over_env_alone"]
    assert (train - 0.5) / (env + 0.5) - 5e-4 <= ratio <= (train + 0.5) / (env - 0.5) + 5e-4


@pytest.mark.parametrize(
    ("algo", "changes"),
    [
        ("madrl_sa", {}),  # the additive head, one shared network
        ("madrl_sa", {"head": "flat", "share_parameters": False}),
        ("madrl_sa", {"head": "branching"}),
        ("drl_sa", {}),
        ("mf_hppo", {}),
    ],
)
def test_sensor_network_ways_agree(
    algo: str, changes: dict[str, object], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    r = run_benchmark(
        "sensor_network",
        [*setup(tmp_path, algo, **changes), "--repeats", "1"],
        tmp_path,
        monkeypatch,
    )
    assert r["max_output_difference"] <= 1e-5
    plain, factored = r["seconds_per_step"]["plain"], r["seconds_per_step"]["factored"]
    assert plain > 0 and factored > 0  # printed to the microsecond, the ratio to 2 decimals
    assert (plain - 5e-7) / (factored + 5e-7) - 5e-3 <= r["speed_up"]
    assert r["speed_up"] <= (plain + 5e-7) / (factored - 5e-7) + 5e-3


def test_compute_floor_dqn_budget(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    args = [*setup(tmp_path, "madrl_sa", train_every=2), "--repeats", "1", "--gemm-size", "128"]
    r = run_benchmark("compute_floor", args, tmp_path, monkeypatch)
    rounds = math.ceil(1_000 / 2)  # the thesis' episodes over 2 worlds
    assert r["schedule"] == {"num_envs": 2, "train_every": 2, "updates_per_step": 2}
    assert r["updates_in_budget"] == rounds * (FRAMES // 2) * 2
    assert r["acting_steps_in_budget"] == rounds * FRAMES
    assert r["gflop_per_update"] > 0 and r["gflop_per_act"] > 0
    gflop = r["updates_in_budget"] * r["gflop_per_update"] + (
        r["acting_steps_in_budget"] * r["gflop_per_act"]
    )
    assert close(r["tflop_in_budget"], gflop / 1e3, 3e-3)
    assert close(r["floor_min"], r["tflop_in_budget"] * 1e3 / r["gemm_gflop_s"] / 60, 3e-3)
    assert close(r["required_gflop_s_for_target"], r["tflop_in_budget"] * 1e3 / 1800, 3e-3)


def test_compute_floor_mf_hppo_budget(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    args = [*setup(tmp_path, "mf_hppo"), "--repeats", "1", "--gemm-size", "128"]
    r = run_benchmark("compute_floor", args, tmp_path, monkeypatch)
    assert r["rounds_in_budget"] == math.ceil(3_000 / 2)
    assert r["gflop_per_round"] > 0
    assert close(r["tflop_in_budget"], r["rounds_in_budget"] * r["gflop_per_round"] / 1e3, 3e-3)
    assert close(r["floor_min"], r["tflop_in_budget"] * 1e3 / r["gemm_gflop_s"] / 60, 3e-3)


def test_lstm_backward_passes_agree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    r = run_benchmark(
        "lstm_backward", [*setup(tmp_path, "mf_hppo"), "--repeats", "1"], tmp_path, monkeypatch
    )
    assert r["max_output_difference"] <= 1e-6
    assert r["max_gradient_difference"] <= 1e-6
    assert r["sequence_frames"] == 5 and r["sequences_per_minibatch"] == 2


def test_lstm_backward_refuses_a_learner_without_lstm(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(SystemExit, match="has no LSTM layer"):
        run_benchmark(
            "lstm_backward", setup(tmp_path, "mf_hppo", lstm=False), tmp_path, monkeypatch
        )


def test_bad_config_field_exits_with_its_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(SystemExit, match="no_such_field"):
        run_benchmark(
            "compute_floor", setup(tmp_path, "madrl_sa", no_such_field=1), tmp_path, monkeypatch
        )
