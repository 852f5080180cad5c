"""The shipped MADRL-SA policy (policies/trained/madrl_sa_demo.onnx, what `make run` flies):
it loads for the demo scenario with the uasnet-obs/1 encoding, was trained by this project
(its README holds the exact `uasnet train` command, its metadata the algorithm and seed), and
beats CHSA on the demo in `uasnet eval` over 16 episodes."""

from __future__ import annotations

import re

from policies.evaluate import run_episodes, summarise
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
