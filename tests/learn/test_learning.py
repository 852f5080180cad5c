"""A MADRL-SA training run on the demo (fixed seed and budget: 300 episodes, about 5 minutes
on the 2-core CPU, so marked slow) learns: its greedy policy loses fewer packets than
uniformly random actions on the same evaluation episodes. (The learner needs a few hundred
demo episodes before its greedy policy pulls away from random: docs/results.md has the
curve; what the default suite checks of learning is the exported policy trained by this
project beating CHSA, tests/learn/test_shipped_policy.py.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from policies.envs.vector import UasnetVectorEnv
from policies.evaluate import run_episodes, summarise
from policies.learners import runs
from scenarios import load_scenario

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1200)]
EPISODES = 300
EVAL_EPISODES = 16
EVAL_SEED = 77


def random_policy_cost(sc, episodes: int, seed: int) -> float:
    """Mean episode packet loss of uniformly random (masked) actions, eval's episodes."""
    env = UasnetVectorEnv(sc, num_envs=episodes, seed=seed)
    _, info = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    total = np.zeros(episodes)
    nvec = env.single_action_space.nvec[0]
    for _ in range(sc.frames):
        mask = info["sensor_mask"]
        sensor = np.argmax(np.where(mask, rng.random(mask.shape), -1.0), axis=-1)
        mod = rng.integers(0, nvec[1], sensor.shape)
        speed = rng.integers(0, nvec[2], sensor.shape)
        _, reward, _, _, info = env.step(np.stack([sensor, mod, speed], axis=-1))
        total -= reward
    return float(total.mean())


def test_a_madrl_sa_run_on_the_demo_beats_random_actions(tmp_path: Path) -> None:
    policy = runs.train("demo", "madrl_sa", tmp_path / "run", None, episodes=EPISODES, seed=0,
                        device="cpu", progress=False)  # fmt: skip
    sc = load_scenario("demo")
    learned = summarise(run_episodes(sc, str(policy), EVAL_EPISODES, EVAL_SEED, progress=False))
    random_cost = random_policy_cost(sc, EVAL_EPISODES, EVAL_SEED)
    assert learned["packet_loss"]["total"] < 0.85 * random_cost, (
        learned["packet_loss"],
        random_cost,
    )
