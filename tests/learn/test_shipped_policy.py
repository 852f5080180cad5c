"""The shipped MADRL-SA policy (policies/trained/madrl_sa_demo.onnx, what `make run` flies):
it loads for the demo scenario with the uasnet-obs/1 encoding, was trained by this project
(its README holds the exact `uasnet train` command, its metadata the algorithm and seed), and
beats CHSA on the demo in `uasnet eval` over 16 episodes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from policies.evaluate import run_episodes, summarise
from policies.learners import runs
from policies.runtime.features import FEATURES_VERSION, feature_size
from policies.runtime.onnx_policy import OnnxPolicy
from scenarios import load_scenario
from tests.harness.paths import ROOT

SHIPPED = ROOT / "policies" / "trained" / "madrl_sa_demo.onnx"
EVAL_SEED = 2024


def test_the_shipped_policy_loads_for_the_demo_and_says_how_it_was_trained() -> None:
    sc = load_scenario("demo")
    policy = OnnxPolicy(SHIPPED, sc)
    assert policy.meta["features"] == FEATURES_VERSION
    assert int(policy.meta["feature_size"]) == feature_size(sc.sensors.count)
    assert policy.meta["algorithm"] == "madrl_sa" and policy.meta["scenario"] == "demo"
    assert SHIPPED.stat().st_size < 5 * 2**20
    readme = (SHIPPED.parent / "README.md").read_text()
    command = re.search(r"uasnet train scenarios/demo.yaml --algo madrl_sa[^\n`]*", readme)
    assert command, "the README names the command that trained it"
    assert f"--seed {policy.meta['training_seed']}" in command.group(0)
    assert (
        "make run" in (ROOT / "Makefile").read_text()
        and str(SHIPPED.relative_to(ROOT)) in (ROOT / "Makefile").read_text()
    )


def test_the_shipped_policy_beats_chsa_on_the_demo_over_16_episodes() -> None:
    sc = load_scenario("demo")
    learned = summarise(run_episodes(sc, str(SHIPPED), 16, EVAL_SEED, progress=False))
    chsa = summarise(run_episodes(sc, "chsa", 16, EVAL_SEED, progress=False))
    assert learned["packet_loss"]["total"] < chsa["packet_loss"]["total"], (learned, chsa)


SHIPPED_MF_HPPO = ROOT / "policies" / "trained" / "mf_hppo_aoi_demo.onnx"


def test_the_shipped_mf_hppo_policy_loads_for_aoi_demo_as_a_recurrent_policy() -> None:
    sc = load_scenario(ROOT / "scenarios" / "aoi_demo.yaml")
    policy = OnnxPolicy(SHIPPED_MF_HPPO, sc)
    assert policy.recurrent and policy.state_width == 256
    assert policy.meta["algorithm"] == "mf_hppo" and policy.meta["scenario"] == "aoi_demo"
    assert policy.meta["features"] == FEATURES_VERSION
    assert SHIPPED_MF_HPPO.stat().st_size < 5 * 2**20
    readme = (SHIPPED_MF_HPPO.parent / "README.md").read_text()
    command = re.search(r"uasnet train scenarios/aoi_demo.yaml --algo mf_hppo[^\n`]*", readme)
    assert command, "the README names the command that trained it"
    assert f"--seed {policy.meta['training_seed']}" in command.group(0)
    config = re.search(r"--config (\S+)", command.group(0))
    assert config and (ROOT / config.group(1)).is_file()


def test_the_shipped_mf_hppo_policy_beats_rstd_on_aoi_demo_over_16_episodes() -> None:
    sc = load_scenario(ROOT / "scenarios" / "aoi_demo.yaml")
    learned = summarise(run_episodes(sc, str(SHIPPED_MF_HPPO), 16, EVAL_SEED, progress=False))
    rstd = summarise(run_episodes(sc, "rstd", 16, EVAL_SEED, progress=False))
    assert learned["aoi"]["mean_s"] < rstd["aoi"]["mean_s"], (learned["aoi"], rstd["aoi"])


@pytest.mark.parametrize(
    ("path", "scenario", "algo"),
    [(SHIPPED, "demo", "madrl_sa"), (SHIPPED_MF_HPPO, "aoi_demo", "mf_hppo")],
)
def test_a_shipped_policy_was_trained_with_todays_configuration(
    path: Path, scenario: str, algo: str
) -> None:
    """The file's config hash is what its README's command resolves to with the presets of
    today: a change to a preset (or to its config fields) must come with a retrained file."""
    readme = (path.parent / "README.md").read_text()
    command = re.search(rf"uasnet train scenarios/{scenario}.yaml --algo {algo}[^\n`]*", readme)
    assert command
    args = command.group(0).split()
    overrides = {}
    if "--config" in args:
        overrides = runs.read_config_file(ROOT / args[args.index("--config") + 1])
    sc = load_scenario(ROOT / "scenarios" / f"{scenario}.yaml")
    spec = runs.RunSpec(
        algo,
        runs.make_config(runs.algorithm(algo, sc), overrides, "README"),
        int(args[args.index("--seed") + 1]),
        int(args[args.index("--episodes") + 1]),
        "cpu",
        sc,
    )
    meta = OnnxPolicy(path, sc).meta
    assert meta["config_hash"] == spec.config_hash
    assert f"config hash {spec.config_hash}" in readme.replace("\n", " ")
