"""A batch of B worlds equals B single worlds with the same seeds, frame by frame.

World b of a batch is seeded by seeds[b] alone, so batching, the order of the
seeds and the company a seed keeps must not change what happens in its world.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np
import pytest

from scenarios import Scenario
from sitl.model.interface import Action, Observation
from sitl.model.world import FrameResult, World
from tests.harness.world import make_scenario, packet_loss_scenario, random_action

STATE = (
    "queue",
    "battery",
    "t_gen",
    "tvr",
    "rep_time",
    "rep_queue",
    "rep_battery",
    "rep_tvr",
    "pos",
    "vel",
    "wp_index",
    "uav_energy_j",
    "fade",
    "gain",
    "in_range",
)

SCENARIOS = {
    "aoi-rayleigh-wind": lambda: make_scenario(
        fleet={"count": 4, "wind_sigma_m_sqrt_s": 0.5, "start": "random"},
        sensors={"count": 15, "queue_len": 5, "battery_levels": 15},
        channel={"coverage_radius_m": None},
    ),
    "aoi-nofading-coverage": lambda: make_scenario(
        channel={"fading": "none", "coverage_radius_m": 200.0},
        sensors={"count": 9, "layout": "square"},
    ),
    "packet-loss-lawnmower": lambda: packet_loss_scenario(
        fleet={"count": 3, "wind_sigma_m_sqrt_s": 1.0},
        sensors={"count": 20, "layout": "clusters", "queue_len": 4, "battery_levels": 12},
    ),
    "packet-loss-circle-grid": lambda: packet_loss_scenario(
        fleet={"count": 5, "trajectory": {"kind": "circle", "waypoints": 12}, "start": "grid"},
        sensors={"count": 7, "layout": "normal"},
    ),
}

SEEDS = [3, 17, 3, 2**31 - 5, 0]  # a repeated seed on purpose


def slice_action(action: Action, b: int) -> Action:
    return Action(
        **{f.name: np.asarray(getattr(action, f.name))[b : b + 1] for f in fields(Action)}
    )


def assert_same(batch_val: Any, single_val: Any, what: str) -> None:
    np.testing.assert_array_equal(np.asarray(batch_val), np.asarray(single_val), err_msg=what)


def compare(batch: World, singles: list[World], when: str) -> None:
    for b, w in enumerate(singles):
        for name in STATE:
            assert_same(getattr(batch, name)[b], getattr(w, name)[0], f"{when}, world {b}: {name}")
    ob: Observation = batch.observe()
    for b, w in enumerate(singles):
        os_ = w.observe()
        for f in fields(Observation):
            assert_same(
                getattr(ob, f.name)[b], getattr(os_, f.name)[0], f"{when}, obs {b}: {f.name}"
            )


def run(scenario: Scenario, frames: int) -> tuple[World, list[World]]:
    batch = World(scenario)
    batch.reset(SEEDS)
    singles = [World(scenario) for _ in SEEDS]
    for w, s in zip(singles, SEEDS, strict=True):
        w.reset([s])
    compare(batch, singles, "after reset")
    rng = np.random.default_rng(99)
    for k in range(frames):
        action = random_action(rng, scenario, batch.observe())
        res: FrameResult = batch.step(action)
        for b, w in enumerate(singles):
            one = w.step(slice_action(action, b))
            for f in fields(FrameResult):
                assert_same(
                    getattr(res, f.name)[b],
                    getattr(one, f.name)[0],
                    f"frame {k}, world {b}: {f.name}",
                )
        compare(batch, singles, f"frame {k}")
    return batch, singles


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_batch_equals_single_worlds(name: str) -> None:
    batch, _ = run(SCENARIOS[name](), frames=12)
    # the run was not trivial: different seeds gave different worlds, and data moved
    assert not np.array_equal(batch.queue[0], batch.queue[1])
    assert np.isfinite(batch.rep_time).any()


def test_repeated_seed_gives_identical_world_under_identical_actions() -> None:
    sc = SCENARIOS["aoi-rayleigh-wind"]()
    w = World(sc)
    w.reset([8, 8])
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs = w.observe()
        a = random_action(rng, sc, obs)
        a = Action(
            **{
                f.name: np.repeat(np.asarray(getattr(a, f.name))[:1], 2, axis=0)
                for f in fields(Action)
            }
        )
        w.step(a)
    for name in STATE:
        assert_same(getattr(w, name)[0], getattr(w, name)[1], name)


def test_reset_restarts_the_same_episode() -> None:
    sc = SCENARIOS["packet-loss-lawnmower"]()
    w = World(sc)
    traces = []
    for _ in range(2):
        w.reset([5, 6])
        rng = np.random.default_rng(1)
        trace = []
        for _ in range(8):
            res = w.step(random_action(rng, sc, w.observe()))
            trace.append((res.delivered.copy(), res.overflow.copy(), w.pos.copy(), w.queue.copy()))
        traces.append(trace)
    for a, b in zip(*traces, strict=True):
        for x, y in zip(a, b, strict=True):
            assert_same(x, y, "second reset")


def test_seed_order_permutes_worlds() -> None:
    sc = SCENARIOS["aoi-nofading-coverage"]()
    fwd, rev = World(sc), World(sc)
    fwd.reset([1, 2, 3])
    rev.reset([3, 2, 1])
    for name in ("queue", "battery", "pos", "fade"):
        assert_same(getattr(fwd, name)[::-1], getattr(rev, name), name)
