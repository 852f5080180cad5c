"""Invariants of the world model over random runs, the sensor layouts and the trajectories.

- queues stay in [0, D], batteries in [0, E];
- packets are conserved, per sensor and in total:
  initial queued + generated = delivered + dropped + queued at the end (exactly);
- a sensor's AoI grows by dt_frame every frame unless it was delivered that frame;
- the layouts and trajectories lie inside the area and have the right counts;
- the vehicle integration converges: 10 and 100 sub-steps per frame agree.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from scenarios import Problem, Scenario, ScenarioError, load_scenario, scenario_from_dict
from scenarios.loader import SHIPPED_DIR
from sitl.model.field import sensor_positions
from sitl.model.interface import NO_SENSOR, Action
from sitl.model.trajectories import waypoints
from sitl.model.world import COLLIDED, FADED, IDLE, NO_ENERGY, OUT_OF_RANGE, SUCCESS, World
from tests.harness.world import make_scenario, packet_loss_scenario, random_action

RUNS = {
    "aoi-harsh": lambda: make_scenario(
        time={"duration_s": 40.0},
        sensors={
            "count": 20,
            "queue_len": 3,
            "battery_levels": 12,
            "lambda_pkt": 0.8,
            "lambda_energy": 0.5,
            "initial_aoi_s": 3.0,
        },
        channel={"coverage_radius_m": None},
        fleet={"count": 4, "wind_sigma_m_sqrt_s": 0.5, "start": "random"},
    ),
    "aoi-nofading": lambda: make_scenario(
        time={"duration_s": 40.0},
        sensors={
            "count": 15,
            "layout": "clusters",
            "initial_queue": "full",
            "initial_battery": "empty",
        },
        channel={"fading": "none", "coverage_radius_m": 200.0},
    ),
    "packet-loss": lambda: packet_loss_scenario(
        time={"duration_s": 40.0},
        sensors={"count": 25, "queue_len": 5, "battery_levels": 20, "lambda_pkt": 0.6},
        fleet={"count": 3, "wind_sigma_m_sqrt_s": 1.0},
    ),
    "packet-loss-circle": lambda: packet_loss_scenario(
        time={"duration_s": 40.0},
        sensors={"count": 10, "layout": "square", "queue_len": 40, "energy_unit_j": 1.0},
        channel={"max_modulation": 6},
        fleet={"count": 2, "trajectory": {"kind": "circle", "waypoints": 10}, "start": "grid"},
    ),
}


# ------------------------------------------------------------------ random runs
def check_frame(world: World, before: dict[str, Any], action: Action, res: Any) -> dict[str, Any]:
    """Per-sensor accounting of one frame; returns per-sensor (B, J) counts of the frame."""
    sc = world.scenario
    D, E = sc.sensors.queue_len, sc.sensors.battery_levels
    unit = sc.sensors.energy_unit_j
    B, I, J = world.batch, world.n_uav, world.n_sensor
    t = before["time"]
    delivered = np.zeros((B, J), dtype=np.int64)
    spent = np.zeros((B, J), dtype=np.int64)
    refreshed = np.zeros((B, J), dtype=bool)
    failed_packets = np.zeros(B, dtype=np.int64)
    for b in range(B):
        phi = np.full(I, sc.aoi_modulation) if sc.problem is Problem.AOI else action.modulation[b]
        for i in range(I):
            j, o, n = int(action.sensor[b, i]), int(res.outcome[b, i]), int(res.packets[b, i])
            if j == NO_SENSOR:
                assert o == IDLE and n == 0
                continue
            assert (o == OUT_OF_RANGE) == (not before["in_range"][b, i, j])
            if o != SUCCESS:
                assert n == 0
            earlier = np.any((action.sensor[b, :i] == j) & before["in_range"][b, :i, j])
            if o in (SUCCESS, FADED, NO_ENERGY):  # answered: nobody lower beaconed j in range
                assert not earlier
                p = world.channel.transmit_power_w(
                    before["gain"][b, i, j] * before["fade"][b, i, j], phi[i]
                )
                units = int(world.channel.energy_units(p, unit))
                assert (o == NO_ENERGY) == (before["battery"][b, j] < units)
                if o != NO_ENERGY:
                    spent[b, j] += units
                carried = min(int(phi[i]), int(before["queue"][b, j]))
                if o == FADED:
                    failed_packets[b] += carried
            if o == SUCCESS:
                assert not refreshed[b, j], "two successes on one sensor in one frame"
                assert n == carried
                delivered[b, j] += n
                refreshed[b, j] = True
            if o == COLLIDED:
                assert earlier
            if o != OUT_OF_RANGE:  # every beacon heard is a visit (TVR)
                assert world.tvr[b, j, i] == t
    np.testing.assert_array_equal(res.failed_packets, failed_packets)
    # queues and batteries within bounds
    assert np.all((world.queue >= 0) & (world.queue <= D))
    assert np.all((world.battery >= 0) & (world.battery <= E))
    # per sensor, independent of the random numbers: at most one arrival is accepted, none by
    # a full queue; at most one unit is harvested, none by a full battery
    after_tx = before["queue"] - delivered
    assert np.all(after_tx >= 0)
    accepted = world.queue - after_tx
    assert np.all((accepted == 0) | (accepted == 1))
    assert np.all(accepted[after_tx >= D] == 0)
    np.testing.assert_array_equal(accepted.sum(axis=1) + res.overflow, res.generated)
    assert np.all(res.overflow <= (after_tx >= D).sum(axis=1))
    after_spend = before["battery"] - spent
    assert np.all(after_spend >= 0)
    harvested = world.battery - after_spend
    assert np.all((harvested == 0) | (harvested == 1))
    assert np.all(harvested[after_spend >= E] == 0)
    np.testing.assert_allclose(res.sensor_energy_j, spent.sum(axis=1) * unit, rtol=1e-12)
    np.testing.assert_array_equal(res.delivered, delivered.sum(axis=1))
    # per sensor, with the world's own arrival draws (sensor stream: random(2J) per step)
    u = np.stack([g.random(2 * J) for g in before["sensor_rng"]])
    arrive = u[:, :J] < sc.sensors.lambda_pkt
    dropped = arrive & (after_tx >= D)
    np.testing.assert_array_equal(world.queue, after_tx + (arrive & ~dropped))
    np.testing.assert_array_equal(arrive.sum(axis=1), res.generated)
    np.testing.assert_array_equal(dropped.sum(axis=1), res.overflow)
    # AoI: refreshed sensors restart at t, the others keep their generation time
    np.testing.assert_array_equal(world.t_gen, np.where(refreshed, t, before["t_gen"]))
    aoi = t + sc.channel.slot_s - world.t_gen
    np.testing.assert_allclose(res.aoi_mean_s, aoi.mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(res.aoi_max_s, aoi.max(axis=1), rtol=1e-12)
    return {"arrive": arrive, "dropped": dropped, "delivered": delivered}


def snapshot(world: World) -> dict[str, Any]:
    return {
        "time": world.time_s,
        "queue": world.queue.copy(),
        "battery": world.battery.copy(),
        "t_gen": world.t_gen.copy(),
        "gain": world.gain.copy(),
        "fade": world.fade.copy(),
        "in_range": world.in_range.copy(),
        "sensor_rng": [copy.deepcopy(g) for g in world._sensor_rng],
    }


@pytest.mark.parametrize("name", sorted(RUNS))
def test_random_run_invariants_and_conservation(name: str) -> None:
    sc: Scenario = RUNS[name]()
    world = World(sc)
    world.reset([7, 8, 9])
    rng = np.random.default_rng(2024)
    q0 = world.queue.copy()
    generated = np.zeros((3, sc.sensors.count), dtype=np.int64)
    delivered = np.zeros_like(generated)
    dropped = np.zeros_like(generated)
    totals = np.zeros(4, dtype=np.int64)  # generated, delivered, overflow, failed packets
    prev_aoi = world.observe().aoi_s[:, 0, :]
    seen = set()
    while not world.done:
        before = snapshot(world)
        action = random_action(rng, sc, world.observe())
        res = world.step(action)
        per = check_frame(world, before, action, res)
        generated += per["arrive"]
        delivered += per["delivered"]
        dropped += per["dropped"]
        totals += [
            res.generated.sum(),
            res.delivered.sum(),
            res.overflow.sum(),
            res.failed_packets.sum(),
        ]
        np.testing.assert_array_equal(res.packet_loss, res.fading_loss + res.overflow)
        # one f_ij per failed transmission (MODEL 7)
        np.testing.assert_array_equal(res.fading_loss, (res.outcome == FADED).sum(axis=1))
        # the swarm's AoI (observation, frame start): + dt_frame unless delivered this frame
        aoi = world.observe().aoi_s[:, 0, :]
        refreshed = world.t_gen == before["time"]
        np.testing.assert_allclose(
            aoi[~refreshed], prev_aoi[~refreshed] + sc.time.dt_frame_s, rtol=1e-12
        )
        np.testing.assert_allclose(aoi[refreshed], sc.time.dt_frame_s, rtol=1e-12)
        prev_aoi = aoi
        seen.update(int(x) for x in np.unique(res.outcome))
    # conservation, per sensor and overall, exactly
    np.testing.assert_array_equal(q0 + generated, delivered + dropped + world.queue)
    assert q0.sum() + totals[0] == totals[1] + totals[2] + world.queue.sum()
    assert generated.sum() == totals[0] and dropped.sum() == totals[2]
    # the run exercised the rules it checks
    assert SUCCESS in seen and len(seen) >= 5 and totals[1] > 0, seen
    with pytest.raises(RuntimeError):
        world.step(action)


def test_full_queue_overflows_every_arrival() -> None:
    # lambda = 1, full queues, nobody collects: every sensor drops one packet per frame
    sc = make_scenario(sensors={"lambda_pkt": 1.0, "initial_queue": "full", "queue_len": 4})
    w = World(sc)
    w.reset([0])
    for _ in range(3):
        res = w.step(Action.aoi(np.full((1, 3), NO_SENSOR), np.zeros((1, 3, 2)), 5))
        assert int(res.overflow[0]) == int(res.generated[0]) == sc.sensors.count
        assert float(res.overflow[0]) / float(res.generated[0]) == 1.0  # overflow-loss rate


# ------------------------------------------------------------------ layouts
AREAS = [(1000.0, 1000.0), (600.0, 600.0), (300.0, 800.0), (1200.0, 250.0)]


@pytest.mark.parametrize("layout", ["uniform", "normal", "square", "clusters"])
@pytest.mark.parametrize("count", [1, 2, 7, 30, 101])
def test_layout_inside_area_with_right_count(layout: str, count: int) -> None:
    for area in AREAS:
        sc = make_scenario(
            area={"size_m": list(area)}, sensors={"count": count, "layout": layout, "seed": count}
        )
        pts = sensor_positions(sc)
        assert pts.shape == (count, 2)
        assert np.all(np.isfinite(pts))
        assert np.all((pts >= 0.0) & (pts <= np.asarray(area)))
        np.testing.assert_array_equal(pts, sensor_positions(sc))  # fixed by the layout seed


def test_layout_seed_changes_the_field() -> None:
    a = sensor_positions(make_scenario(sensors={"count": 20, "seed": 1}))
    b = sensor_positions(make_scenario(sensors={"count": 20, "seed": 2}))
    assert not np.allclose(a, b)


def test_square_layout_is_a_jittered_grid() -> None:
    # 100 sensors on 1000 x 1000: 10 x 10 cells of 100 m, each jittered by at most 5 m
    sc = make_scenario(
        area={"size_m": [1000.0, 1000.0]}, sensors={"count": 100, "layout": "square"}
    )
    pts = sensor_positions(sc)
    cell = np.floor(pts / 100.0)
    assert len({tuple(c) for c in cell}) == 100  # one sensor per cell
    np.testing.assert_array_less(np.abs(pts - (cell + 0.5) * 100.0), 5.0 + 1e-9)


def test_normal_layout_is_centred() -> None:
    # sigma = area / 6 = 166.7 m: the mean of 2000 points is within ~4 sigma/sqrt(n) = 15 m
    sc = make_scenario(
        area={"size_m": [1000.0, 1000.0]}, sensors={"count": 2000, "layout": "normal", "seed": 5}
    )
    pts = sensor_positions(sc)
    np.testing.assert_allclose(pts.mean(axis=0), [500.0, 500.0], atol=15.0)
    np.testing.assert_allclose(pts.std(axis=0), 1000.0 / 6.0, rtol=0.1)


def test_file_layout_checks_count_and_area(tmp_path: Path) -> None:
    (tmp_path / "ok.csv").write_text("north_m,east_m\n10,20\n30,40\n")
    (tmp_path / "out.csv").write_text("10,20\n30,4000\n")

    def load(name: str, count: int) -> Any:
        sc = scenario_from_dict(
            {
                "name": "f",
                "problem": "aoi",
                "sensors": {"count": count, "layout": "file", "file": name},
            },
            source_dir=tmp_path,
        )
        return sensor_positions(sc)

    np.testing.assert_array_equal(load("ok.csv", 2), [[10.0, 20.0], [30.0, 40.0]])
    with pytest.raises(ScenarioError, match="count is 3"):
        load("ok.csv", 3)
    with pytest.raises(ScenarioError, match="outside the area"):
        load("out.csv", 2)


# ------------------------------------------------------------------ trajectories
@pytest.mark.parametrize("kind", ["lawnmower", "circle"])
@pytest.mark.parametrize("n_uav", [1, 2, 3, 10])
def test_trajectory_waypoints_inside_area(kind: str, n_uav: int) -> None:
    for area in AREAS:
        for coverage in (None, 100.0, 250.0):
            sc = packet_loss_scenario(
                area={"size_m": list(area)},
                channel={"coverage_radius_m": coverage},
                fleet={"count": n_uav, "trajectory": {"kind": kind, "waypoints": 17}},
            )
            wps = waypoints(sc)
            assert wps is not None and wps.shape == (n_uav, 17, 2)
            assert np.all((wps >= 0.0) & (wps <= np.asarray(area)))
            if kind == "lawnmower":  # every UAV sweeps a part of its own: disjoint boxes
                lo, hi = wps.min(axis=1), wps.max(axis=1)
                for a in range(n_uav):
                    for b in range(a + 1, n_uav):
                        overlap = np.minimum(hi[a], hi[b]) - np.maximum(lo[a], lo[b])
                        assert np.any(overlap <= 1e-9), (a, b)


def test_no_trajectory_for_aoi() -> None:
    assert waypoints(make_scenario()) is None


@pytest.mark.parametrize("kind", ["lawnmower", "circle"])
def test_flown_trajectories_stay_inside_area_at_moderate_speed(kind: str) -> None:
    # measured (1, 3, 10 UAVs on 600 x 600, 1000 x 1000, 300 x 800, 150 s, wind off): at
    # <= 10 m/s the flown loops never leave the area; at 15 m/s they leave it by up to 8.9 m,
    # at 20 m/s 29 m, at 25 m/s 51 m (corners taken at the 5 m/s^2 limit)
    for area, n_uav in [((600.0, 600.0), 3), ((300.0, 800.0), 10)]:
        sc = packet_loss_scenario(
            area={"size_m": list(area)},
            time={"duration_s": 120.0},
            fleet={"count": n_uav, "trajectory": {"kind": kind, "waypoints": 20}},
        )
        w = World(sc)
        w.reset([0])
        for _ in range(sc.frames):
            w.step(Action.packet_loss(np.full((1, n_uav), NO_SENSOR), 1, 10.0))
            assert np.all((w.pos[..., :2] >= 0.0) & (w.pos[..., :2] <= np.asarray(area)))


def test_every_speed_level_flies_full_circle_loops() -> None:
    # 5 UAVs on 600 x 600: circles of radius 0.35 * 200 = 70 m (440 m, 20 waypoints). Above
    # ~19 m/s the turn radius v^2 / a_max exceeds the loop; a UAV must still go round (it used
    # to orbit a missed waypoint: 38 waypoints in 300 s at 25 m/s). Measured waypoints passed
    # per UAV in 120 s: 27, 54, 80, 95, 75 at 5, 10, 15, 20, 25 m/s.
    sc = packet_loss_scenario(
        time={"duration_s": 120.0},
        fleet={"count": 5, "trajectory": {"kind": "circle", "waypoints": 20}},
    )
    for speed in sc.fleet.speed_levels_m_s:
        w = World(sc)
        w.reset([0])
        count, last = np.zeros(5, dtype=np.int64), w.wp_index[0].copy()
        for _ in range(sc.frames):
            w.step(Action.packet_loss(np.full((1, 5), NO_SENSOR), 1, speed))
            count += w.wp_index[0] != last
            last = w.wp_index[0].copy()
        assert np.all(count >= 20), (speed, count)  # at least one full loop in 2 minutes


def test_trajectory_file(tmp_path: Path) -> None:
    (tmp_path / "wp.csv").write_text("uav,north_m,east_m\n0,10,10\n0,100,10\n1,50,50\n1,60,90\n")
    sc = packet_loss_scenario(
        sensors={"count": 3},
        fleet={"count": 2, "trajectory": {"kind": "file", "file": "wp.csv"}},
    )
    sc = scenario_from_dict(sc.model_dump(mode="json"), source_dir=tmp_path)
    np.testing.assert_array_equal(waypoints(sc), [[[10, 10], [100, 10]], [[50, 50], [60, 90]]])
    (tmp_path / "bad.csv").write_text("0,10,10\n0,100,10\n1,50,50\n")
    data = sc.model_dump(mode="json")
    data["fleet"]["trajectory"]["file"] = "bad.csv"
    with pytest.raises(ScenarioError, match="same number"):
        waypoints(scenario_from_dict(data, source_dir=tmp_path))


def test_trajectory_file_outside_area_is_an_error(tmp_path: Path) -> None:
    # regression: from_file accepted waypoints outside the area
    (tmp_path / "wp.csv").write_text("0,10,10\n0,5000,10\n")
    sc = packet_loss_scenario(
        sensors={"count": 3},
        fleet={"count": 1, "trajectory": {"kind": "file", "file": "wp.csv"}},
    )
    sc = scenario_from_dict(sc.model_dump(mode="json"), source_dir=tmp_path)
    with pytest.raises(ScenarioError):
        waypoints(sc)


def test_random_start_inside_area_and_new_each_episode() -> None:
    sc = make_scenario(area={"size_m": [300.0, 900.0]}, fleet={"count": 6, "start": "random"})
    w = World(sc)
    w.reset([1, 2])
    first = w.pos.copy()
    assert np.all((first[..., :2] >= 0.0) & (first[..., :2] <= [300.0, 900.0]))
    assert not np.allclose(first[0], first[1])
    np.testing.assert_array_equal(first[..., 2], -sc.fleet.altitude_m)
    w.reset([3, 1])
    np.testing.assert_array_equal(w.pos[1], first[0])  # a seed fixes its episode
    assert not np.allclose(w.pos[0], first[0])


# ------------------------------------------------------------------ geofence (AoI problem)
def test_geofence_keeps_uav_inside_area() -> None:
    # regression: the old geofence let a 25 m/s UAV stop 65 m outside
    sc = make_scenario(
        area={"size_m": [1000.0, 1000.0]},
        time={"duration_s": 30.0},
        fleet={"count": 1, "start": "list", "start_positions_m": [[500.0, 900.0]]},
    )
    w = World(sc)
    w.reset([0])
    worst = 0.0
    for _ in range(sc.frames):
        w.step(Action.aoi([[NO_SENSOR]], [[[0.0, 25.0]]], 5))
        worst = max(worst, float(w.pos[0, 0, 1]) - 1000.0)
    # measured 0.04 m (it was 65 m, parked outside for as long as the command pointed out)
    assert worst <= 0.5, f"{worst:.2f} m outside the area"


def test_geofence_holds_under_random_commands() -> None:
    sc = make_scenario(
        time={"duration_s": 60.0},
        fleet={
            "count": 4,
            "start": "list",
            "start_positions_m": [[0.0, 0.0], [600.0, 600.0], [0.0, 600.0], [300.0, 300.0]],
        },
    )
    worst = 0.0
    for action_seed in range(3):
        w = World(sc)
        w.reset([0, 1, 2, 3])
        rng = np.random.default_rng(action_seed)
        for _ in range(sc.frames):
            v = rng.uniform(-30.0, 30.0, (4, 4, 2))
            w.step(Action.aoi(np.full((4, 4), NO_SENSOR), v, 5))
            p = w.pos[..., :2]
            worst = max(worst, float((-p).max()), float((p - 600.0).max()))
    # the hard edge is exact (the braking cap alone let 12.6 m through under such commands)
    assert worst <= 0.0, f"{worst:.1f} m outside the area"


def test_geofence_stops_at_the_edge_and_brings_strays_back() -> None:
    sc = make_scenario(
        area={"size_m": [1000.0, 1000.0]},
        time={"duration_s": 30.0},
        fleet={"count": 1, "start": "list", "start_positions_m": [[500.0, 900.0]]},
    )
    w = World(sc)
    w.reset([0])
    for _ in range(sc.frames):
        w.step(Action.aoi([[NO_SENSOR]], [[[0.0, 25.0]]], 5))
    # at rest on the edge, the along-edge motion untouched (north stays 500)
    assert abs(float(w.vel[0, 0, 1])) < 1e-3
    assert float(w.pos[0, 0, 1]) == pytest.approx(1000.0, abs=0.5)
    assert float(w.pos[0, 0, 0]) == pytest.approx(500.0, abs=1e-9)
    # put outside (e.g. by wind), it flies back in even against an outward command
    w2 = World(sc)
    w2.reset([0])
    w2.pos[0, 0, 1] = 1050.0
    for _ in range(10):
        w2.step(Action.aoi([[NO_SENSOR]], [[[0.0, 10.0]]], 5))
    assert float(w2.pos[0, 0, 1]) <= 1000.5


# ------------------------------------------------------------------ sub-step convergence
def fly(sc: Scenario, substeps: int, seeds: list[int], action_seed: int) -> np.ndarray:
    """Positions after the episode under commands drawn independently of the state."""
    w = World(sc, substeps=substeps)
    w.reset(seeds)
    rng = np.random.default_rng(action_seed)
    B, I = len(seeds), sc.fleet.count
    for _ in range(sc.frames):
        ang = rng.uniform(0.0, 2.0 * np.pi, (B, I))
        s = rng.uniform(0.0, 12.0, (B, I))
        w.step(
            Action(
                sensor=np.full((B, I), NO_SENSOR),
                modulation=np.ones((B, I), dtype=np.int64),
                speed_m_s=rng.choice(sc.fleet.speed_levels_m_s, (B, I)),
                velocity_ne_m_s=np.stack([s * np.cos(ang), s * np.sin(ang)], axis=-1),
            )
        )
    return w.pos.copy()


SUBSTEP_CASES = {
    # random 2-D commands up to 12 m/s from the centre of 1000 m: never near the edge
    "aoi": lambda: make_scenario(
        area={"size_m": [1000.0, 1000.0]},
        time={"duration_s": 30.0},
        fleet={"count": 5, "start": "list", "start_positions_m": [[500.0, 500.0]] * 5},
    ),
    "lawnmower": lambda: packet_loss_scenario(time={"duration_s": 30.0}, fleet={"count": 5}),
}


@pytest.mark.parametrize("case", sorted(SUBSTEP_CASES))
def test_10_and_100_substeps_agree(case: str) -> None:
    # measured over 10 command seeds x 4 worlds, wind off, 30 s: max |p_10 - p_100| =
    # 0.085 m (aoi), 0.078 m (lawnmower, 600 m), 0.093 m (lawnmower, 1000 m); 5 sub-steps
    # give 0.25 m and a single step per frame 2.7 m (so MODEL.md 1's "exact in one step"
    # does not hold for the lag + acceleration limit + trapezoid integration)
    sc = SUBSTEP_CASES[case]()
    for action_seed in range(3):
        p10 = fly(sc, 10, [0, 1], action_seed)
        p100 = fly(sc, 100, [0, 1], action_seed)
        err = float(np.linalg.norm(p10 - p100, axis=-1).max())
        assert err < 0.15, err
        assert float(np.linalg.norm(p10 - fly(sc, 1, [0, 1], action_seed), axis=-1).max()) > err


def test_10_and_100_substeps_agree_along_the_geofence() -> None:
    sc = make_scenario(
        time={"duration_s": 30.0},
        fleet={
            "count": 4,
            "start": "list",
            "start_positions_m": [[0.0, 0.0], [600.0, 600.0], [0.0, 600.0], [300.0, 300.0]],
        },
    )
    out = {}
    for sub in (10, 100):
        w = World(sc, substeps=sub)
        w.reset([0, 1, 2, 3])
        rng = np.random.default_rng(1)
        for _ in range(sc.frames):
            v = rng.uniform(-30.0, 30.0, (4, 4, 2))  # UAVs pushed into the edges and corners
            w.step(Action.aoi(np.full((4, 4), NO_SENSOR), v, 5))
        out[sub] = w.pos.copy()
    # measured over command seeds 0-7: 0.37-0.95 m (it was 18 m with the old geofence, which
    # chattered on the edge); along the edge the agreement is an order looser than inside
    err = float(np.linalg.norm(out[10] - out[100], axis=-1).max())
    assert err < 1.5, f"{err:.2f} m"


def test_10_and_100_substeps_on_the_paper_lawnmower() -> None:
    """Waypoint switching happens at sub-step resolution, so the in-process integration
    (10 sub-steps) and the SITL's 100 Hz agree closely only where turns are gentle. Measured
    after 120 s, wind off: 0.6 m at 5 m/s, 8 m at 15 m/s, 66 m at 25 m/s (turn radius
    v^2/a_max = 125 m against legs 100 m apart). docs/model.md gives these figures; runs that
    must match the SITL exactly use substeps = physics_hz."""
    data = load_scenario(SHIPPED_DIR / "madrl_sa_paper.yaml").model_dump(mode="json")
    data["fleet"]["wind_sigma_m_sqrt_s"] = 0.0
    sc = scenario_from_dict(data)
    out = {}
    for sub in (10, 100):
        w = World(sc, substeps=sub)
        w.reset([0])
        for _ in range(120):
            w.step(Action.packet_loss(np.full((1, 10), NO_SENSOR), 1, 5.0))
        out[sub] = w.pos.copy()
    err = float(np.linalg.norm(out[10] - out[100], axis=-1).max())
    assert err < 1.5, f"{err:.2f} m"


# ------------------------------------------------------------------ shipped scenarios
@pytest.mark.parametrize("path", sorted(SHIPPED_DIR.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_scenarios_step(path: Path) -> None:
    sc = load_scenario(path)
    w = World(sc)
    w.reset([0, 1])
    rng = np.random.default_rng(0)
    for _ in range(3):
        res = w.step(random_action(rng, sc, w.observe()))
        assert np.all(res.generated >= res.overflow)
    assert np.all((w.pos[..., :2] > -50.0) & (w.pos[..., :2] < np.asarray(sc.area.size_m) + 50.0))
