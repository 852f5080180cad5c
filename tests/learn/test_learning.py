"""MADRL-SA learns, with a fixed seed and budget: its greedy policy loses fewer packets than
uniformly random (masked) actions on the same evaluation episodes.

- In the default suite (about 40 s): 200 episodes of a 40-frame copy of the demo with a
  small, short-sighted configuration (gamma 0.9, one-step targets, 4 updates per step). It
  learns the channel first: with the default additive head, 0.43-0.53 of random's fading
  losses and 0.65-0.81 of its total over training seeds 0-3 (the flat head, the default
  until 2026-12-22: a quarter of random's fading, its overflow random's or worse).
- Slow (about 5 minutes): the default `madrl_sa` for 300 episodes of the full demo.

docs/results.md has the full runs' curves; tests/learn/test_shipped_policy.py checks the
shipped policy against CHSA.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from policies.envs.vector import UasnetVectorEnv
from policies.evaluate import run_episodes, summarise
from policies.learners import runs
from scenarios import load_scenario
from tests.learn.conftest import demo_copy

EPISODES = 300
EVAL_EPISODES = 16
EVAL_SEED = 77
FAST_CONFIG = {
    "sensor_hidden": [32, 32],
    "batch_size": 32,
    "num_envs": 8,
    "updates_per_step": 4,
    "learning_starts": 200,
    "epsilon_decay_fraction": 0.3,
    "gamma": 0.9,
    "n_step": 1,
}
"""A configuration that learns the channel within 200 short episodes."""


def random_policy_losses(sc, episodes: int, seed: int) -> dict[str, float]:
    """Mean episode packet loss (total, fading, overflow) of uniformly random (masked)
    actions, on eval's episodes."""
    env = UasnetVectorEnv(sc, num_envs=episodes, seed=seed)
    _, info = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    fading, overflow = np.zeros(episodes), np.zeros(episodes)
    nvec = env.single_action_space.nvec[0]
    for _ in range(sc.frames):
        mask = info["sensor_mask"]
        sensor = np.argmax(np.where(mask, rng.random(mask.shape), -1.0), axis=-1)
        mod = rng.integers(0, nvec[1], sensor.shape)
        speed = rng.integers(0, nvec[2], sensor.shape)
        _, _, _, _, info = env.step(np.stack([sensor, mod, speed], axis=-1))
        fading += info["fading_loss"]
        overflow += info["overflow"]
    return {
        "total": float((fading + overflow).mean()),
        "fading": float(fading.mean()),
        "overflow": float(overflow.mean()),
    }


@pytest.mark.timeout(300)
def test_a_short_madrl_sa_run_learns_the_channel_and_beats_random_actions(
    tmp_path: Path,
) -> None:
    scenario = demo_copy(tmp_path, 40)
    config = tmp_path / "fast.yaml"
    config.write_text(yaml.safe_dump(FAST_CONFIG))
    policy = runs.train(str(scenario), "madrl_sa", tmp_path / "run", str(config), episodes=200,
                        seed=0, device="cpu", progress=False)  # fmt: skip
    sc = load_scenario(scenario)
    learned = summarise(run_episodes(sc, str(policy), EVAL_EPISODES, EVAL_SEED, progress=False))
    loss = learned["packet_loss"]
    random_loss = random_policy_losses(sc, EVAL_EPISODES, EVAL_SEED)
    assert loss["fading"] < 0.7 * random_loss["fading"], (loss, random_loss)
    assert loss["total"] < 0.95 * random_loss["total"], (loss, random_loss)


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_a_madrl_sa_run_on_the_demo_beats_random_actions(tmp_path: Path) -> None:
    policy = runs.train("demo", "madrl_sa", tmp_path / "run", None, episodes=EPISODES, seed=0,
                        device="cpu", progress=False)  # fmt: skip
    sc = load_scenario("demo")
    learned = summarise(run_episodes(sc, str(policy), EVAL_EPISODES, EVAL_SEED, progress=False))
    random_cost = random_policy_losses(sc, EVAL_EPISODES, EVAL_SEED)["total"]
    assert learned["packet_loss"]["total"] < 0.85 * random_cost, (
        learned["packet_loss"],
        random_cost,
    )
