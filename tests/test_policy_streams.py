"""The one rule for policy randomness (sitl.model.seeds): a stream per (episode seed, UAV),
so a batched evaluation and a companion computer flying one UAV draw the same numbers."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from policies.runtime.loader import load_policy
from sitl.model.seeds import POLICY_STREAM, PolicyRng, episode_seeds, policy_stream
from sitl.model.world import World
from tests.harness.world import make_scenario

RANDOM_POLICIES = [("packet_loss", "rsa"), ("aoi", "rstd")]


def scenario_for(problem: str):
    if problem == "packet_loss":
        lawnmower = {"kind": "lawnmower", "waypoints": 8}
        fleet = {"count": 3, "trajectory": lawnmower, "start": "trajectory"}
        return make_scenario(problem="packet_loss", fleet=fleet)
    return make_scenario()


def test_a_stream_is_the_spawned_child_of_its_episode() -> None:
    spawned = np.random.SeedSequence([1234, POLICY_STREAM]).spawn(4)
    for k in range(4):
        a = np.random.default_rng(spawned[k]).random(5)
        b = np.random.default_rng(policy_stream(1234, k)).random(5)
        np.testing.assert_array_equal(a, b)


def test_every_uav_and_episode_has_its_own_stream() -> None:
    draws = {
        (s, k): tuple(PolicyRng(s).integers(0, 1 << 30, np.int64(k), (4,)))
        for s in episode_seeds(7, 3)
        for k in range(5)
    }
    assert len(set(draws.values())) == len(draws)


def test_a_batched_draw_equals_each_worlds_and_uavs_own() -> None:
    seeds = episode_seeds(3, 4)
    uavs = np.tile(np.arange(3), (4, 1))
    batched = PolicyRng(seeds).random(uavs, (2,))
    for b, s in enumerate(seeds):
        for k in range(3):
            np.testing.assert_array_equal(batched[b, k], PolicyRng(s).random(np.int64(k), (2,)))
    with pytest.raises(ValueError, match="first dimension must be the worlds"):
        PolicyRng(seeds).random(np.arange(3))


@pytest.mark.parametrize(("problem", "name"), RANDOM_POLICIES)
def test_a_companion_decides_as_the_batched_evaluation(problem: str, name: str) -> None:
    """Eval's policy over (B worlds, I UAVs) and one policy per (world, UAV) fed only that
    UAV's observation, as a companion computer is, choose the same in every frame."""
    sc = scenario_for(problem)
    seeds = episode_seeds(5, 3)
    world = World(sc)
    world.reset(seeds)
    batched = load_policy(name, sc)
    batched.reset(seeds)
    companions = {}
    for b, s in enumerate(seeds):
        for k in range(sc.fleet.count):
            companions[b, k] = load_policy(name, sc)
            companions[b, k].reset(s)
    for _ in range(12):
        obs = world.observe()
        action = batched.act(obs)
        for (b, k), pol in companions.items():
            own = pol.act(obs.select((b, k)))
            for f in fields(action):
                np.testing.assert_array_equal(
                    getattr(own, f.name), getattr(action.select((b, k)), f.name), err_msg=f.name
                )
        world.step(action)


@pytest.mark.parametrize(("problem", "name"), RANDOM_POLICIES)
def test_decisions_do_not_depend_on_the_batch(problem: str, name: str) -> None:
    sc = scenario_for(problem)
    seeds = episode_seeds(9, 3)
    alone, together = World(sc), World(sc)
    alone.reset(seeds[1:2])
    together.reset(seeds)
    p_alone, p_together = load_policy(name, sc), load_policy(name, sc)
    p_alone.reset(seeds[1:2])
    p_together.reset(seeds)
    for _ in range(10):
        a1, a3 = p_alone.act(alone.observe()), p_together.act(together.observe())
        for f in fields(a1):
            np.testing.assert_array_equal(getattr(a1, f.name)[0], getattr(a3, f.name)[1])
        alone.step(a1)
        together.step(a3)
