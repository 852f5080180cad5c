"""`work_conserving`: a UAV never schedules nobody while a sensor is in its range, neither when
acting (greedy or exploring) nor in the TD target's min (the exported file deciding the same
way is tests/learn/test_export.py's)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from policies.envs.spaces import sensor_mask
from policies.envs.vector import UasnetVectorEnv
from policies.learners.dqn import PRESETS, DqnConfig, DqnLearner
from policies.runtime.features import encode
from scenarios import load_scenario
from tests.learn.conftest import TINY_CONFIG
from tests.learn.test_export import observations


def learner(scenario_path: Path, **changes: object) -> DqnLearner:
    tiny = {k: tuple(v) if isinstance(v, list) else v for k, v in TINY_CONFIG.items()}
    config = DqnConfig(**{**PRESETS["madrl_sa"], **tiny, **changes})
    return DqnLearner(load_scenario(scenario_path), config, seed=3, device="cpu")


def features_and_masks(scenario_path: Path, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(B, I, F) features and (B, I, J + 1) in-range masks of random-policy frames."""
    sc = load_scenario(scenario_path)
    obs = observations(sc, n)
    i = sc.fleet.count
    feats = encode(obs, sc)
    mask = sensor_mask(obs).reshape(-1, i, sc.sensors.count + 1)
    return feats.reshape(-1, i, feats.shape[-1]), mask


def nobody_chosen(agent: DqnLearner, action: np.ndarray) -> np.ndarray:
    return action[..., 0] == agent.n_sensors


def test_allowed_sensors_keeps_nobody_only_without_a_sensor_in_range(short_demo: Path) -> None:
    agent = learner(short_demo, work_conserving=True)
    j = agent.n_sensors
    mask = np.zeros((2, 3, j + 1), dtype=bool)
    mask[..., j] = True  # the env always allows nobody
    mask[0, 1, 4] = True
    allowed = agent.allowed_sensors(mask)
    assert not allowed[0, 1, j] and allowed[0, 1, 4] and allowed[0, 1].sum() == 1
    assert allowed[1, 0, j] and allowed[1, 0].sum() == 1
    assert mask[0, 1, j], "the env's mask is left as it was"
    plain = learner(short_demo, work_conserving=False)
    assert plain.allowed_sensors(mask)[0, 1, j]


@pytest.mark.parametrize("head", ["flat", "branching", "additive"])
def test_acting_never_idles_beside_a_sensor(short_demo: Path, head: str) -> None:
    feats, mask = features_and_masks(short_demo, 600)
    mask[::5, :, :-1] = False  # out of every sensor's range (the demo's fields are dense)
    some_in_range = mask[..., :-1].any(axis=-1)
    assert some_in_range.mean() > 0.3 and (~some_in_range).any()
    agent = learner(short_demo, head=head, work_conserving=True)
    # the same untrained weights without the switch do idle beside sensors: the test can fail
    plain = learner(short_demo, head=head, work_conserving=False)
    with torch.no_grad():
        agent.q.bn.sub_(1e6)  # "nobody" the cheapest choice by far
    plain.q.load_state_dict(agent.q.state_dict())
    assert nobody_chosen(plain, plain.greedy(feats, mask))[some_in_range].any()
    for epsilon in (0.0, 1.0):
        action = agent.act(feats, mask, epsilon)
        idle = nobody_chosen(agent, action)
        assert not idle[some_in_range].any()
        assert idle[~some_in_range].all(), "out of everyone's range nobody is all that is left"


@pytest.mark.parametrize("double_dqn", [True, False])
def test_td_target_min_leaves_out_nobody_beside_a_sensor(
    short_demo: Path, double_dqn: bool
) -> None:
    """Every stored state gets sensor 0 in range and "nobody" is made the cheapest choice by
    1e6: a target that bootstrapped from "nobody" would give a loss of about 1e12."""
    losses = {}
    for switch in (True, False):
        agent = learner(short_demo, work_conserving=switch, double_dqn=double_dqn)
        env = UasnetVectorEnv(agent.scenario, agent.config.num_envs, seed=0)
        agent.play_round(env, total_episodes=2)
        agent.replay.mask[..., 0] = True
        with torch.no_grad():
            agent.q.bn.sub_(1e6)
            agent.q_target.bn.sub_(1e6)
        losses[switch] = agent.update()
    assert losses[False] > 1e10
    assert losses[True] < 1e6
