"""MADQN, the thesis' ch. 4 baseline: the MADRL-SA learner on the AoI problem, choosing a
sensor and a discrete motion (heading, speed). Its motion reaches the world as the velocity it
names, its exported file flies as the learner does, and its per-UAV cost is MF-HPPO's own
reward, negated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from policies.envs.spaces import sensor_mask
from policies.envs.vector import UasnetVectorEnv
from policies.learners import runs
from policies.learners.aoi_credit import sensor_aoi_s
from policies.learners.dqn import DqnLearner, motion_table
from policies.learners.mf_hppo import HppoLearner
from policies.runtime.features import encode
from policies.runtime.onnx_policy import OnnxPolicy
from scenarios import load_scenario
from tests.harness.paths import ROOT
from tests.learn.conftest import TINY_CONFIG, TINY_HPPO, aoi_copy, write_config
from tests.learn.test_export import observations
from tests.learn.test_learning import FAST_CONFIG


@pytest.mark.parametrize(("headings", "speeds"), [(8, (0.0, 0.5, 1.0)), (6, (1.0,)), (1, (0.3,))])
def test_the_motions_are_evenly_spaced_headings_at_the_given_speeds(
    headings: int, speeds: tuple[float, ...]
) -> None:
    cfg = runs.make_config(
        runs.algorithm("madqn"), {"motion_headings": headings, "motion_speeds": list(speeds)}, "t"
    )
    table = motion_table(cfg)
    assert table.shape == (headings, len(speeds), 2)
    norms = np.hypot(table[..., 0], table[..., 1])
    np.testing.assert_allclose(norms, np.broadcast_to(speeds, norms.shape), atol=1e-12)
    fast = int(np.argmax(speeds))
    angle = np.degrees(np.arctan2(table[:, fast, 1], table[:, fast, 0])) % 360  # from north
    np.testing.assert_allclose(angle, np.arange(headings) * 360 / headings, atol=1e-9)


def test_the_chosen_motion_is_the_velocity_the_uavs_fly(tmp_path: Path) -> None:
    sc = load_scenario(aoi_copy(tmp_path, 10))
    cfg = runs.make_config(runs.algorithm("madqn"), TINY_CONFIG, "t")
    learner = DqnLearner(sc, cfg, 0, "cpu")
    env = UasnetVectorEnv(sc, num_envs=2, seed=4)
    obs, info = env.reset()
    raw = learner.act(obs, info["sensor_mask"], epsilon=1.0)
    for _ in range(3):
        env.step(learner.env_action(raw))
    v_max = sc.fleet.limits.v_max_m_s
    want = motion_table(cfg)[raw[..., 1], raw[..., 2]] * v_max
    flown = env.core.world.observe().velocity_ned_m_s[..., :2]
    np.testing.assert_allclose(flown, want, atol=0.05 * v_max)


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"head": "branching", "share_parameters": True, "motion_headings": 6},
        {"head": "additive", "motion_speeds": [0.5, 1.0]},
    ],
)
def test_the_exported_madqn_file_chooses_the_learners_actions(
    tmp_path: Path, changes: dict
) -> None:
    scen = aoi_copy(tmp_path, 20)
    out = tmp_path / "run"
    path = runs.train(str(scen), "madqn", out, str(write_config(tmp_path, **changes)),
                      episodes=4, seed=1, device="cpu", progress=False)  # fmt: skip
    spec = runs.read_run(out)
    spec.device = "cpu"
    learner = runs.make_learner(spec)
    learner.load_state_dict(runs.load_checkpoint(max(runs._checkpoints(out).items())[1], spec))
    sc = load_scenario(scen)
    obs = observations(sc, 600)
    onnx_action = OnnxPolicy(path, sc).act(obs)
    torch_action = runs.greedy_policy(learner, "madqn").act(obs)
    np.testing.assert_array_equal(onnx_action.sensor, torch_action.sensor)
    np.testing.assert_allclose(onnx_action.velocity_ne_m_s, torch_action.velocity_ne_m_s,
                               atol=1e-5)  # fmt: skip
    i = sc.fleet.count
    feats = encode(obs, sc).reshape(-1, i, encode(obs, sc).shape[-1])
    raw = learner.greedy(feats, sensor_mask(obs).reshape(-1, i, sc.sensors.count + 1))
    env_action = learner.env_action(raw)
    j = sc.sensors.count
    np.testing.assert_array_equal(
        np.where(onnx_action.sensor < 0, j, onnx_action.sensor).reshape(-1),
        env_action["sensor"].reshape(-1),
    )
    np.testing.assert_allclose(onnx_action.velocity_ne_m_s.reshape(-1, 2),
                               env_action["velocity"].reshape(-1, 2) * sc.fleet.limits.v_max_m_s,
                               atol=1e-5)  # fmt: skip
    assert len(np.unique(onnx_action.velocity_ne_m_s.round(3), axis=0)) > 1


def test_madqns_local_cost_is_mf_hppos_own_reward_negated(tmp_path: Path) -> None:
    sc = load_scenario(aoi_copy(tmp_path, 10))
    dqn = DqnLearner(sc, runs.make_config(runs.algorithm("madqn"), TINY_CONFIG, "t"), 0, "cpu")
    hppo = HppoLearner(
        sc, runs.make_config(runs.algorithm("mf_hppo"), {**TINY_HPPO, "reward_signal": "own"},
                             "t"), 0, "cpu",
    )  # fmt: skip
    team_cfg = runs.make_config(
        runs.algorithm("madqn"), {**TINY_CONFIG, "cost_signal": "team"}, "t"
    )
    team = DqnLearner(sc, team_cfg, 0, "cpu")

    env = UasnetVectorEnv(sc, num_envs=3, seed=2)
    obs, info = env.reset()
    credited = 0.0
    for _ in range(10):
        raw = dqn.act(obs, info["sensor_mask"], epsilon=1.0)
        next_obs, reward, _, _, info = env.step(dqn.env_action(raw))
        local = dqn.agent_costs(reward, info["sensor_mask"], info, obs, raw)
        own = hppo.agent_rewards(reward, sensor_aoi_s(obs, sc), raw[..., 0], info)
        np.testing.assert_array_equal(local, -own.T)
        np.testing.assert_allclose(
            team.agent_costs(reward, info["sensor_mask"], info, obs, raw),
            np.repeat(info["aoi_mean_s"][:, None], sc.fleet.count, axis=1),
        )
        credited += float(own.sum())
        obs = next_obs
    assert credited > 0, "no UAV delivered an update in 10 random frames"


@pytest.mark.timeout(300)
def test_a_short_madqn_run_on_the_aoi_demo_beats_rstd(tmp_path: Path) -> None:
    """48 episodes of aoi_demo with a small, short-sighted config (about 4 s): the greedy
    policy's mean AoI is below 0.9 x RSTD's on the same evaluation episodes (measured: 8.69 s
    against RSTD's 14.16 s, 0.61 x; with training seeds 1 and 2: 0.60 x and 0.63 x)."""
    from policies.evaluate import run_episodes, summarise

    cfg = write_config(tmp_path, **MADQN_FAST)
    scen = ROOT / "scenarios" / "aoi_demo.yaml"
    policy = runs.train(str(scen), "madqn", tmp_path / "run", str(cfg), episodes=MADQN_EPISODES,
                        seed=0, device="cpu", progress=False)  # fmt: skip
    sc = load_scenario(scen)
    learned = summarise(run_episodes(sc, str(policy), 16, 77, progress=False))["aoi"]
    rstd = summarise(run_episodes(sc, "rstd", 16, 77, progress=False))["aoi"]
    assert learned["mean_s"] < 0.9 * rstd["mean_s"], (learned, rstd)


MADQN_FAST = {**FAST_CONFIG, "checkpoint_every": 1000}
MADQN_EPISODES = 48
