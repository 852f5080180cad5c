"""The vectorised World against the plain per-object reference (tests/reference_world.py).

Frame by frame: every FrameResult field, the sensor and fleet state and the
observation. Continuous quantities agree within 1e-9 relative, discrete ones
exactly. Hypothesis draws small random scenarios of both problems, with and
without fading, wind and a coverage radius, over every generated layout.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scenarios import Scenario, load_scenario, scenario_from_dict
from sitl.model.interface import Action
from sitl.model.world import World
from tests.harness.world import random_action
from tests.reference_world import ReferenceWorld

RTOL = 1e-9
ATOL = 1e-9

INT_FIELDS = (
    "fading_loss",
    "overflow",
    "generated",
    "delivered",
    "transmissions",
    "failed_packets",
    "collisions",
    "energy_outages",
)
FLOAT_FIELDS = ("sensor_energy_j", "uav_energy_j", "aoi_mean_s", "aoi_max_s")


def close(actual: Any, expected: Any, what: str) -> None:
    np.testing.assert_allclose(
        np.asarray(actual, dtype=np.float64),
        np.asarray(expected, dtype=np.float64),
        rtol=RTOL,
        atol=ATOL,
        err_msg=what,
    )


def equal(actual: Any, expected: Any, what: str) -> None:
    np.testing.assert_array_equal(np.asarray(actual), np.asarray(expected), err_msg=what)


def compare_state(world: World, refs: list[ReferenceWorld], when: str) -> None:
    for b, ref in enumerate(refs):
        tag = f"{when}, world {b}"
        equal(world.queue[b], [s.queue for s in ref.sensors], f"{tag}: queues")
        equal(world.battery[b], [s.battery for s in ref.sensors], f"{tag}: batteries")
        close(world.t_gen[b], [s.t_gen for s in ref.sensors], f"{tag}: t_gen")
        close(world.tvr[b], [s.tvr for s in ref.sensors], f"{tag}: TVR")
        close(world.pos[b], [u.pos for u in ref.uavs], f"{tag}: positions")
        close(world.vel[b], [u.vel for u in ref.uavs], f"{tag}: velocities")
        close(world.uav_energy_j[b], [u.energy_j for u in ref.uavs], f"{tag}: UAV energy")
        if world.waypoints is not None:
            equal(world.wp_index[b], [u.wp_index for u in ref.uavs], f"{tag}: waypoint index")
        close(world.fade[b], [u.fade for u in ref.uavs], f"{tag}: fading draws")
        close(world.gain[b], [u.gain for u in ref.uavs], f"{tag}: mean gains")
        equal(world.in_range[b], [u.in_range for u in ref.uavs], f"{tag}: in range")
        close(world.time_s, ref.t, f"{tag}: time")
        assert world.frame == ref.frame


def compare_observation(world: World, refs: list[ReferenceWorld], when: str) -> None:
    obs = world.observe()
    for b, ref in enumerate(refs):
        for i in range(ref.I):
            tag = f"{when}, world {b}, UAV {i}"
            r = ref.observe(i)
            for name, expected in r.items():
                got = getattr(obs, name)[b, i]
                if name in ("in_range", "waypoint_index"):
                    equal(got, expected, f"{tag}: {name}")
                else:
                    close(got, expected, f"{tag}: {name}")
            equal(obs.uav_index[b, i], i, f"{tag}: uav_index")


def compare_frame(res: Any, frames: list[Any], when: str) -> None:
    for b, fr in enumerate(frames):
        for name in INT_FIELDS:
            equal(getattr(res, name)[b], getattr(fr, name), f"{when}, world {b}: {name}")
        for name in FLOAT_FIELDS:
            close(getattr(res, name)[b], getattr(fr, name), f"{when}, world {b}: {name}")
        equal(res.outcome[b], fr.outcome, f"{when}, world {b}: outcome")
        equal(res.packets[b], fr.packets, f"{when}, world {b}: packets")
        equal(res.packet_loss[b], fr.fading_loss + fr.overflow, f"{when}, world {b}: packet loss")


def run_both(scenario: Scenario, seeds: list[int], action_seed: int, frames: int) -> dict[str, int]:
    """Step World (batch of len(seeds)) and one ReferenceWorld per seed; compare everything.

    Returns totals of a few outcomes, so callers can check the run exercised them."""
    world = World(scenario)
    world.reset(seeds)
    refs = [ReferenceWorld(scenario, s) for s in seeds]
    rng = np.random.default_rng(action_seed)
    compare_state(world, refs, "after reset")
    compare_observation(world, refs, "after reset")
    totals = {"success": 0, "faded": 0, "collided": 0, "no_energy": 0, "overflow": 0}
    for k in range(frames):
        action = random_action(rng, scenario, world.observe())
        res = world.step(action)
        frame_results = [
            ref.step(
                [int(x) for x in action.sensor[b]],
                [int(x) for x in action.modulation[b]],
                [float(x) for x in action.speed_m_s[b]],
                [tuple(float(c) for c in v) for v in action.velocity_ne_m_s[b]],
            )
            for b, ref in enumerate(refs)
        ]
        when = f"frame {k}"
        compare_frame(res, frame_results, when)
        compare_state(world, refs, when)
        compare_observation(world, refs, when)
        totals["success"] += int((res.outcome == 1).sum())
        totals["faded"] += int((res.outcome == 2).sum())
        totals["no_energy"] += int((res.outcome == 3).sum())
        totals["collided"] += int((res.outcome == 4).sum())
        totals["overflow"] += int(res.overflow.sum())
    return totals


# ------------------------------------------------------------------ hypothesis
@st.composite
def scenario_dicts(draw: st.DrawFn) -> dict[str, Any]:
    problem = draw(st.sampled_from(["packet_loss", "aoi"]))
    n_uav = draw(st.integers(1, 5))
    n_sensor = draw(st.integers(1, 25))
    size = [draw(st.sampled_from([300.0, 600.0, 1000.0])) for _ in range(2)]
    top = draw(st.integers(1, 6))
    coverage = draw(st.one_of(st.none(), st.sampled_from([80.0, 150.0, 250.0, 400.0])))
    frames = draw(st.integers(2, 6))
    dt = draw(st.sampled_from([1.0, 0.5]))
    fleet: dict[str, Any] = {
        "count": n_uav,
        "altitude_m": draw(st.sampled_from([50.0, 100.0, 120.0])),
        "wind_sigma_m_sqrt_s": draw(st.sampled_from([0.0, 0.5, 3.0])),
        "limits": {
            "v_min_m_s": draw(st.sampled_from([0.0, 2.0])),
            "a_max_m_s2": draw(st.sampled_from([5.0, 50.0])),
            "tau_v_s": draw(st.sampled_from([0.3, 0.1])),
        },
    }
    if problem == "packet_loss":
        fleet["trajectory"] = {
            "kind": draw(st.sampled_from(["lawnmower", "circle"])),
            "waypoints": draw(st.integers(2, 30)),
            "acceptance_radius_m": draw(st.sampled_from([1.0, 5.0, 30.0])),
        }
        fleet["start"] = draw(st.sampled_from(["trajectory", "grid", "home", "random"]))
    else:
        start = draw(st.sampled_from(["grid", "home", "list", "random"]))
        fleet["start"] = start
        if start == "list":
            # near the corners and edges, so the geofence acts
            edge = st.sampled_from([0.0, 1.0, 0.5, 0.999])
            fleet["start_positions_m"] = [
                [draw(edge) * size[0], draw(edge) * size[1]] for _ in range(n_uav)
            ]
    return {
        "name": "hyp",
        "problem": problem,
        "aoi_modulation": draw(st.integers(1, top)),
        "area": {"size_m": size},
        "time": {
            "dt_frame_s": dt,
            "duration_s": frames * dt,
            "train_substeps": draw(st.sampled_from([1, 3, 10])),
        },
        "sensors": {
            "count": n_sensor,
            "layout": draw(st.sampled_from(["uniform", "normal", "square", "clusters"])),
            "seed": draw(st.integers(0, 1000)),
            "queue_len": draw(st.integers(1, 8)),
            "battery_levels": draw(st.sampled_from([1, 5, 12, 50])),
            "energy_unit_j": draw(st.sampled_from([1e-3, 3e-3, 1.0])),
            "lambda_pkt": draw(st.sampled_from([0.0, 0.3, 0.9, 1.0])),
            "lambda_energy": draw(st.sampled_from([0.0, 0.2, 1.0])),
            "initial_queue": draw(st.sampled_from(["empty", "full", "uniform"])),
            "initial_battery": draw(st.sampled_from(["empty", "full", "uniform"])),
            "initial_aoi_s": draw(st.sampled_from([0.0, 7.5])),
        },
        "channel": {
            "fading": draw(st.sampled_from(["rayleigh", "none"])),
            "coverage_radius_m": coverage,
            "max_modulation": top,
            # 0 dB: with no fading (or at hover) the SNR sits exactly on the threshold
            "fade_margin_db": draw(st.sampled_from([0.0, 1.0, 3.0])),
            "tau_csi_s": draw(st.sampled_from([2e-3, 5e-3])),
        },
        "fleet": fleet,
    }


@pytest.mark.property
@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    data=scenario_dicts(),
    seeds=st.lists(st.integers(0, 2**31 - 1), min_size=1, max_size=2),
    action_seed=st.integers(0, 2**31 - 1),
)
def test_world_equals_reference(data: dict[str, Any], seeds: list[int], action_seed: int) -> None:
    scenario = scenario_from_dict(data)
    run_both(scenario, seeds, action_seed, scenario.frames)


# ------------------------------------------------------------------ fixed cases
def test_reference_on_demo_scenario_exercises_every_outcome() -> None:
    """The shipped demo (defaults), 30 frames, made harsh enough to hit every outcome."""
    sc = load_scenario("demo")
    data = sc.model_dump(mode="json")
    data["time"]["duration_s"] = 30.0
    data["sensors"].update(queue_len=6, battery_levels=12, lambda_pkt=0.9)
    totals = run_both(scenario_from_dict(data), [3, 4], action_seed=9, frames=30)
    assert all(v > 0 for v in totals.values()), totals


def test_reference_on_aoi_paper_scenario() -> None:
    """The ch. 4 setting (I = 20, J = 100, no coverage limit), a few frames."""
    sc = load_scenario("mfhppo_paper")
    totals = run_both(sc, [1], action_seed=2, frames=4)
    assert totals["success"] > 0 and totals["collided"] > 0, totals


def test_reference_detects_a_changed_equation() -> None:
    """The comparison can fail: a reference with another noise figure disagrees."""
    sc = make_demo(fading="rayleigh")
    world = World(sc)
    world.reset([5])
    bad = ReferenceWorld(scenario_from_dict(_with_channel(sc, noise_figure_db=9.0)), 5)
    rng = np.random.default_rng(0)
    mismatch = False
    for _ in range(10):
        action = random_action(rng, sc, world.observe(), p_idle=0.0)
        res = world.step(action)
        fr = bad.step(
            list(map(int, action.sensor[0])),
            list(map(int, action.modulation[0])),
            list(map(float, action.speed_m_s[0])),
            [tuple(v) for v in action.velocity_ne_m_s[0]],
        )
        if not math.isclose(res.sensor_energy_j[0], fr.sensor_energy_j, rel_tol=1e-9):
            mismatch = True
            break
    assert mismatch


def make_demo(**channel: Any) -> Scenario:
    data = load_scenario("demo").model_dump(mode="json")
    data["time"]["duration_s"] = 20.0
    data["channel"].update(channel)
    return scenario_from_dict(data)


def _with_channel(sc: Scenario, **channel: Any) -> dict[str, Any]:
    data = sc.model_dump(mode="json")
    data["channel"].update(channel)
    return data


def test_action_layout_single_world() -> None:
    """Action built with the helpers (Action.aoi) steps identically in both models."""
    sc = scenario_from_dict(
        {
            "name": "x",
            "problem": "aoi",
            "time": {"duration_s": 5.0},
            "sensors": {"count": 4},
            "fleet": {"count": 2, "start": "list", "start_positions_m": [[0, 0], [1000, 1000]]},
        }
    )
    world = World(sc)
    world.reset([11])
    ref = ReferenceWorld(sc, 11)
    for _ in range(5):
        a = Action.aoi([[0, 0]], [[[-20.0, -20.0], [20.0, 20.0]]], sc.aoi_modulation)
        res = world.step(a)
        fr = ref.step([0, 0], [5, 5], [0.0, 0.0], [(-20.0, -20.0), (20.0, 20.0)])
        compare_frame(res, [fr], "Action.aoi")
        compare_state(world, [ref], "Action.aoi")
    # pushed into the corners, the geofence holds both UAVs there (measured: within 0.6 m)
    assert np.all((world.pos[0, 0, :2] > -1.0) & (world.pos[0, 0, :2] < 5.0))
    assert np.all((world.pos[0, 1, :2] < 1001.0) & (world.pos[0, 1, :2] > 995.0))


def test_ageing_uses_the_3d_speed() -> None:
    """rho comes from |v| in 3-D (MODEL 5): a fast climb ages the channel like a fast cruise."""
    sc = scenario_from_dict(
        {
            "name": "climb",
            "problem": "aoi",
            "time": {"duration_s": 1.0},
            "sensors": {"count": 25, "initial_battery": "full", "battery_levels": 500},
            "channel": {"coverage_radius_m": None},
            "fleet": {"count": 5, "wind_sigma_m_sqrt_s": 0.0, "start": "grid"},
        }
    )
    world = World(sc)
    world.reset(list(range(8)))
    refs = [ReferenceWorld(sc, s) for s in range(8)]
    world.vel[..., 2] = -20.0  # climbing at 20 m/s when the frame starts (rho = 0.40)
    for ref in refs:
        for u in ref.uavs:
            u.vel = [0.0, 0.0, -20.0]
    obs = world.observe()
    best = np.argmax(obs.channel_gain_db, axis=-1)  # each UAV's best sensor (collisions too)
    action = Action.aoi(best, np.zeros((8, 5, 2)), sc.aoi_modulation)
    res = world.step(action)
    frames = [
        ref.step(list(map(int, best[b])), [5] * 5, [0.0] * 5, [(0.0, 0.0)] * 5)
        for b, ref in enumerate(refs)
    ]
    compare_frame(res, frames, "climbing")
    assert int(res.fading_loss.sum()) > 0  # at hover (rho = 1, 3 dB margin) none would fail
