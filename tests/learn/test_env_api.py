"""The learning envs pass the APIs' own checkers (PettingZoo's parallel_api_test and
parallel_seed_test, Gymnasium's check_env) on every shipped scenario, and the batched
VectorEnv keeps Gymnasium's vector contract (spaces, NEXT_STEP autoreset, registered ids)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from pettingzoo.test import parallel_api_test, parallel_seed_test

import policies.envs as envs
from policies.runtime.features import encode, feature_size
from scenarios import load_scenario
from scenarios.loader import SHIPPED_DIR
from scenarios.schema import Problem

SHIPPED = sorted(p.stem for p in SHIPPED_DIR.glob("*.yaml"))


def short(name: str, frames: int = 12):
    """A shipped scenario cut to `frames` frames (the checkers play whole episodes)."""
    sc = load_scenario(name)
    return sc.model_copy(
        update={"time": sc.time.model_copy(update={"duration_s": frames * sc.time.dt_frame_s})}
    )


@pytest.mark.parametrize("name", SHIPPED)
def test_parallel_env_passes_pettingzoo_api_and_seed_tests(name: str) -> None:
    sc = short(name)
    parallel_api_test(envs.parallel_env(sc, seed=1), num_cycles=20)
    parallel_seed_test(lambda: envs.parallel_env(sc), num_cycles=20)


@pytest.mark.parametrize("name", SHIPPED)
def test_single_agent_env_passes_gymnasium_check_env(name: str) -> None:
    sc = short(name)
    env = envs.single_agent_env(sc, uav=sc.fleet.count - 1, seed=3)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=5)
    assert env.observation_space.contains(obs)
    assert info["sensor_mask"].shape == (sc.sensors.count + 1,) and info["sensor_mask"][-1]


def test_parallel_env_agents_spaces_and_team_reward() -> None:
    sc = short("demo")
    env = envs.parallel_env(sc, seed=0)
    obs, infos = env.reset(seed=4)
    assert env.agents == ["uav_0", "uav_1", "uav_2"]
    j = sc.sensors.count
    assert env.action_space("uav_0") == gym.spaces.MultiDiscrete([j + 1, 5, 5])
    assert obs["uav_0"].shape == (feature_size(j),)
    steps = 0
    while env.agents:
        acts = {a: env.action_space(a).sample(mask=infos[a]["action_mask"]) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(acts)
        assert len(set(rewards.values())) == 1  # the team's cost
        cost = infos["uav_0"]["cost"]
        assert (
            rewards["uav_0"]
            == -cost
            == -(infos["uav_0"]["fading_loss"] + infos["uav_0"]["overflow"])
        )
        steps += 1
    assert steps == sc.frames and all(truncs.values()) and not any(terms.values())


def test_aoi_parallel_env_has_a_dict_action_space() -> None:
    sc = short("mfhppo_paper")
    env = envs.parallel_env(sc)
    space = env.action_space("uav_0")
    assert isinstance(space, gym.spaces.Dict)
    assert space["sensor"] == gym.spaces.Discrete(sc.sensors.count + 1)
    assert space["velocity"] == gym.spaces.Box(-1, 1, (2,), np.float32)


@pytest.mark.parametrize("name", ["demo", "mfhppo_paper"])
def test_vector_env_is_natively_batched_with_next_step_autoreset(name: str) -> None:
    sc = short(name, frames=5)
    b, i, j = 4, sc.fleet.count, sc.sensors.count
    env = envs.make_vector_env(sc, num_envs=b, seed=9)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.single_observation_space.shape == (i, feature_size(j))
    assert env.observation_space.shape == (b, i, feature_size(j))
    obs, info = env.reset(seed=9)
    assert env.observation_space.contains(obs)
    # the observation is exactly uasnet-obs/1 of the worlds' own Observation
    np.testing.assert_array_equal(obs, encode(env.core.world.observe(), sc))
    assert info["sensor_mask"].shape == (b, i, j + 1)
    first_seeds = info["episode_seed"].copy()
    env.action_space.seed(0)
    for k in range(sc.frames):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert rew.shape == (b,) and not term.any()
        assert trunc.all() == (k == sc.frames - 1)
        np.testing.assert_allclose(-rew, info["cost"])
    # NEXT_STEP: the following step starts the next B episodes and ignores its actions
    obs, rew, term, trunc, info = env.step(env.action_space.sample())
    assert (rew == 0).all() and not trunc.any()
    assert not set(info["episode_seed"]) & set(first_seeds)
    from sitl.model.seeds import episode_seeds

    assert list(info["episode_seed"]) == episode_seeds(9, 2 * b)[b:]


def test_registered_ids_make_the_single_and_the_vector_env() -> None:
    assert set(envs.ENV_IDS) == {"uasnet/PacketLoss-v0", "uasnet/AoI-v0"}
    vec = gym.make_vec(
        "uasnet/PacketLoss-v0", num_envs=3, vectorization_mode="vector_entry_point",
        scenario="demo",
    )  # fmt: skip
    assert isinstance(vec.unwrapped, envs.UasnetVectorEnv) and vec.num_envs == 3
    single = gym.make("uasnet/AoI-v0", uav=2)
    assert isinstance(single.unwrapped, envs.SingleUavEnv)
    assert single.unwrapped.scenario.problem is Problem.AOI
    assert gym.make("uasnet/PacketLoss-v0").unwrapped.scenario.name == "madrl_sa_paper"


def test_bad_actions_are_refused_with_a_clear_message() -> None:
    env = envs.make_vector_env(short("demo"), num_envs=2)
    env.reset(seed=0)
    bad = np.zeros((2, 3, 3), dtype=np.int64)
    bad[0, 0, 1] = 5  # modulation index 5 of 5 (phi 6)
    with pytest.raises(ValueError, match="MultiDiscrete"):
        env.step(bad)
