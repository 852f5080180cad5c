"""Two drivers, one model: stepping the World equals playing its frames with the vehicles
flown elsewhere (as the SITL does) and handed back through set_vehicles."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from scenarios import load_scenario
from sitl.model.world import World
from tests.harness.paths import SCENARIO_DIR
from tests.harness.world import random_action


@pytest.mark.parametrize("name", ["demo", "mfhppo_paper"])
def test_external_vehicle_driver_matches_step(name: str) -> None:
    sc = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    inproc, external = World(sc), World(sc)
    inproc.reset([4, 5])
    external.reset([4, 5])
    rng = np.random.default_rng(0)
    for _ in range(15):
        action = random_action(rng, sc, inproc.observe())
        a = inproc.step(action)
        b = external.play_frame(action)
        external.set_vehicles(inproc.pos, inproc.vel, inproc.wp_index)  # "the SITL flew them"
        external.end_frame()
        for f in fields(a):
            if f.name != "uav_energy_j":
                assert np.array_equal(getattr(a, f.name), getattr(b, f.name)), f.name
        oa, ob = inproc.observe(), external.observe()
        for f in fields(oa):
            np.testing.assert_array_equal(getattr(oa, f.name), getattr(ob, f.name), f.name)


def test_set_vehicles_checks_shapes() -> None:
    w = World(load_scenario(SCENARIO_DIR / "demo.yaml"))
    w.reset([0])
    with pytest.raises(ValueError, match=r"shape \(1, 3, 3\)"):
        w.set_vehicles(np.zeros((3, 3)), np.zeros((3, 3)))


def test_external_driver_episode_start_keeps_the_random_draws() -> None:
    """reset + set_vehicles + begin_frame(draw_fading=False) = reset, when the vehicles
    are where reset put them: the fading of frame 0 is drawn once, not twice."""
    sc = load_scenario(SCENARIO_DIR / "mfhppo_paper.yaml")
    a, b = World(sc), World(sc)
    a.reset([9])
    b.reset([9])
    b.set_vehicles(a.pos, a.vel)
    b.begin_frame(draw_fading=False)
    rng = np.random.default_rng(1)
    for _ in range(5):
        act = random_action(rng, sc, a.observe())
        ra, rb = a.step(act), b.step(act)
        assert np.array_equal(ra.outcome, rb.outcome)
        np.testing.assert_array_equal(a.observe().channel_gain_db, b.observe().channel_gain_db)
