"""Heuristic policies: valid actions on every shipped scenario, and the thesis' orderings."""

from __future__ import annotations

import numpy as np
import pytest

from policies.evaluate import run_episodes, summarise
from policies.runtime.catalogue import policy_names
from policies.runtime.loader import load_policy
from policies.runtime.protocol import PolicyError
from scenarios import Problem, ScenarioError, load_scenario
from sitl.model.interface import NO_SENSOR
from sitl.model.world import World
from tests.harness.paths import SCENARIO_DIR, SHIPPED

CASES = [
    (name, pol)
    for name in SHIPPED
    for pol in policy_names(load_scenario(SCENARIO_DIR / f"{name}.yaml").problem)
]


@pytest.mark.parametrize(("name", "policy"), CASES)
def test_policy_actions_are_valid(name: str, policy: str) -> None:
    sc = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    world = World(sc)
    pol = load_policy(policy, sc)
    pol.reset(3)
    world.reset([5, 6])
    lim = sc.fleet.limits
    for _ in range(min(sc.frames, 12)):
        obs = world.observe()
        act = pol.act(obs)
        assert act.sensor.shape == obs.batch_shape
        chosen = act.sensor != NO_SENSOR
        assert np.all((act.sensor >= NO_SENSOR) & (act.sensor < sc.sensors.count))
        if sc.problem is Problem.PACKET_LOSS:
            # schedules only sensors it can hear, at a modulation and cruise speed that exist
            j = np.where(chosen, act.sensor, 0)
            assert np.all(np.take_along_axis(obs.in_range, j[..., None], -1)[..., 0] | ~chosen)
            assert np.all((act.modulation >= 1) & (act.modulation <= sc.channel.max_modulation))
            assert np.all(
                (act.speed_m_s >= lim.v_min_cruise_m_s) & (act.speed_m_s <= lim.v_max_m_s)
            )
        else:
            speed = np.hypot(act.velocity_ne_m_s[..., 0], act.velocity_ne_m_s[..., 1])
            assert np.all(np.isfinite(act.velocity_ne_m_s)) and np.all(
                speed <= lim.v_max_m_s + 1e-9
            )
        world.step(act)


def test_policy_for_the_wrong_problem_is_refused() -> None:
    sc = load_scenario(SCENARIO_DIR / "mfhppo_paper.yaml")
    with pytest.raises(PolicyError, match=r"packet_loss problem.*rstd"):
        load_policy("rsa", sc)
    with pytest.raises(PolicyError, match="unknown policy 'nope'"):
        load_policy("nope", sc)


def test_chsa_flies_slowest_and_picks_best_channel() -> None:
    sc = load_scenario(SCENARIO_DIR / "demo.yaml")
    world = World(sc)
    world.reset([1])
    obs = world.observe()
    act = load_policy("chsa", sc).act(obs)
    assert np.all(act.speed_m_s == min(sc.fleet.speed_levels_m_s))
    best = np.argmax(np.where(obs.in_range, obs.channel_gain_db, -np.inf), axis=-1)
    has = obs.in_range.any(-1)
    assert np.array_equal(act.sensor[has], best[has])


def _loss(name: str, policy: str, episodes: int, seed: int) -> float:
    sc = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    return summarise(run_episodes(sc, policy, episodes, seed, progress=False))["packet_loss"][
        "total"
    ]


def _aoi(name: str, policy: str, episodes: int, seed: int) -> float:
    sc = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    return summarise(run_episodes(sc, policy, episodes, seed, progress=False))["aoi"]["mean_s"]


def test_packet_loss_ordering_on_the_paper_scenario() -> None:
    """CHSA and the strong heuristic beat RSA on packet loss (thesis ch. 3 setting)."""
    rsa = _loss("madrl_sa_paper", "rsa", 6, 11)
    chsa = _loss("madrl_sa_paper", "chsa", 6, 11)
    lqca = _loss("madrl_sa_paper", "lqca", 6, 11)
    # measured over seeds 20-25: chsa/rsa 0.31-0.34, lqca/chsa 0.33-0.35
    assert chsa < 0.6 * rsa, (rsa, chsa)
    assert lqca < 0.6 * chsa, (chsa, lqca)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["demo", "madrl_sa_paper"])
@pytest.mark.parametrize("seed", [101, 202, 303])
def test_packet_loss_ordering_over_seeds(name: str, seed: int) -> None:
    rsa, chsa, lqca = (_loss(name, p, 8, seed) for p in ("rsa", "chsa", "lqca"))
    assert lqca < chsa < rsa, (rsa, chsa, lqca)


@pytest.mark.parametrize(
    "name",
    [
        "mfhppo_paper",
        pytest.param("mfhppo_normal", marks=pytest.mark.slow),  # the paper layout in make test
        pytest.param("mfhppo_square", marks=pytest.mark.slow),
    ],
)
def test_rstd_is_worst_on_aoi(name: str) -> None:
    rstd = _aoi(name, "rstd", 8, 5)
    others = {p: _aoi(name, p, 8, 5) for p in ("max_aoi", "max_aoi_hover")}
    for p, v in others.items():
        assert v < 0.7 * rstd, (p, v, rstd)


def test_per_uav_policies_from_the_scenario() -> None:
    data = load_scenario(SCENARIO_DIR / "demo.yaml").model_dump(mode="json")
    data["policy"] = {"default": "chsa", "per_uav": {1: "rsa"}}
    from scenarios import scenario_from_dict

    sc = scenario_from_dict(data)
    from policies.runtime.loader import scenario_policy

    pol = scenario_policy(sc)
    world = World(sc)
    world.reset([3, 4])
    pol.reset([3, 4])
    obs = world.observe()
    mixed = pol.act(obs)
    chsa = load_policy("chsa", sc).act(obs)
    assert np.array_equal(mixed.sensor[:, [0, 2]], chsa.sensor[:, [0, 2]])
    assert np.all(mixed.speed_m_s[:, [0, 2]] == min(sc.fleet.speed_levels_m_s))
    data["policy"] = {"default": "chsa", "per_uav": {7: "rsa"}}
    with pytest.raises(ScenarioError, match=r"policy\.per_uav names UAV 7"):
        scenario_from_dict(data)  # refused with the scenario, before any policy loads
