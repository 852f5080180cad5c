"""The envs' per-frame costs are `uasnet eval`'s: the same policy, acting on the env's own
observations through its action space, on the same run seed, costs the same in every frame
(the envs and eval step the one World; episode e of run seed S is eval's episode e)."""

from __future__ import annotations

import numpy as np
import pytest

import policies.envs as envs
from policies.envs.spaces import raw_from_action
from policies.evaluate import run_episodes
from policies.runtime.loader import load_policy
from scenarios import load_scenario
from scenarios.schema import Problem

FRAMES = 40


def short(name: str):
    sc = load_scenario(name)
    t = sc.time.model_copy(update={"duration_s": FRAMES * sc.time.dt_frame_s})
    return sc.model_copy(update={"time": t})


@pytest.mark.parametrize(("name", "policy"), [("demo", "lqca"), ("demo", "rsa"),
                                              ("madrl_sa_paper", "chsa")])  # fmt: skip
def test_vector_env_costs_equal_eval_frame_by_frame(name: str, policy: str) -> None:
    sc = short(name)
    b, seed = 3, 11
    env = envs.make_vector_env(sc, num_envs=b, seed=seed)
    pol = load_policy(policy, sc)
    _, info = env.reset(seed=seed)
    pol.reset(list(info["episode_seed"]))
    costs, overflow = [], []
    for _ in range(sc.frames):
        action = pol.act(env.core.world.observe())
        _, reward, _, _, info = env.step(raw_from_action(sc, action))
        costs.append(-reward)
        overflow.append(info["overflow"])
    ev = run_episodes(sc, policy, b, seed, progress=False)
    eval_cost = ev.per_frame["fading_loss"] + ev.per_frame["overflow"]
    np.testing.assert_array_equal(np.array(costs).T, eval_cost)
    np.testing.assert_array_equal(np.array(overflow).T, ev.per_frame["overflow"])
    assert eval_cost.sum() > 0


def test_parallel_env_costs_equal_eval_on_the_aoi_problem() -> None:
    sc = short("mfhppo_paper")
    assert sc.problem is Problem.AOI
    env = envs.parallel_env(sc)
    pol = load_policy("max_aoi", sc)
    env.reset(seed=5)
    pol.reset([env.core.episode_seeds[0]])
    v_max = sc.fleet.limits.v_max_m_s
    per_frame = []
    while env.agents:
        a = pol.act(env.core.world.observe())
        acts = {
            agent: {
                "sensor": int(sc.sensors.count if a.sensor[0, i] < 0 else a.sensor[0, i]),
                "velocity": a.velocity_ne_m_s[0, i] / v_max,
            }
            for i, agent in enumerate(env.agents)
        }
        _, rewards, _, _, _ = env.step(acts)
        per_frame.append(-rewards["uav_0"])
    ev = run_episodes(sc, "max_aoi", 1, 5, progress=False)
    np.testing.assert_allclose(per_frame, ev.per_frame["aoi_mean_s"][0], rtol=1e-12)
