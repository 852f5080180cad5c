"""The shared agent interface: one UAV's slice of a batched Observation/Action and back."""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from policies.runtime.loader import load_policy
from scenarios import load_scenario
from sitl.model.interface import Action
from sitl.model.world import World
from tests.harness.paths import SCENARIO_DIR


def test_select_and_stack_round_trip() -> None:
    sc = load_scenario(SCENARIO_DIR / "demo.yaml")
    w = World(sc)
    w.reset([1, 2])
    obs = w.observe()
    one = obs.select((1, 2))
    assert one.batch_shape == () and one.n_sensors == sc.sensors.count
    assert one.channel_gain_db.shape == (sc.sensors.count,)
    assert one.report_visit_delta_s.shape == (sc.sensors.count, sc.fleet.count)
    assert int(one.uav_index) == 2
    pol = load_policy("chsa", sc)
    batch = pol.act(obs)
    per_uav = [pol.act(obs.select((1, i))) for i in range(sc.fleet.count)]
    fleet = Action.stack(per_uav)  # what the companions decide, one each
    for f in fields(Action):
        np.testing.assert_array_equal(getattr(fleet, f.name), getattr(batch, f.name)[1])
    assert fleet.velocity_ne_m_s.shape == (sc.fleet.count, 2)
