"""Each MODEL.md equation against numbers worked out by hand (the arithmetic is in the comments).

Constants are the MODEL.md defaults: f_c = 2 GHz, c = 299 792 458 m/s, a = 9.61,
b = 0.16, eta_LoS = 1 dB, eta_NLoS = 20 dB, B = 20 MHz, NF = 7 dB, k1 = 0.2,
k2 = 3, eps = 0.05, M = 3 dB, P_max = 0.1 W, slot 0.1 s, unit 1 mJ.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from scenarios import Scenario, scenario_from_dict
from scenarios.schema import Channel, Home, Propulsion
from sitl.model import geodesy
from sitl.model.channel import (
    ChannelModel,
    aged_gain,
    ageing_correlation,
    elevation_deg,
    los_probability,
    noise_power_w,
    path_loss_db,
    required_power_w,
    snr_threshold,
)
from sitl.model.interface import NO_SENSOR, Action
from sitl.model.vehicle import (
    VehicleLimits,
    clip_velocity,
    integrate,
    position_command,
    propulsion_power_w,
)
from sitl.model.world import COLLIDED, FADED, IDLE, NO_ENERGY, OUT_OF_RANGE, SUCCESS, World

CH = ChannelModel(Channel())
N0_W = 3.9905246299377665e-13  # 10^((-174 + 73.0103 + 7 - 30)/10) W, see test_noise_power
LN4 = 1.3862943611198906  # ln(k1/eps) = ln(0.2/0.05) = ln 4
M_LIN = 1.9952623149688795  # 10^(3/10)


# ------------------------------------------------------------------ section 5: channel
@pytest.mark.parametrize(
    ("theta", "expected"),
    [
        # theta = a: 1 / (1 + 9.61 * e^0) = 1 / 10.61
        (9.61, 0.0942507068803016),
        # theta = 0: 1 / (1 + 9.61 e^(0.16*9.61)) = 1 / (1 + 9.61 * 4.653409) = 1 / 45.71926
        (0.0, 0.0218726212332834),
        # theta = 45: 9.61 e^(-0.16*35.39) = 9.61 * 0.0034742 = 0.033387 -> 1/1.033387
        (45.0, 0.9676918999472423),
        # theta = 90: 9.61 e^(-0.16*80.39) = 9.61 * 2.5938e-6 = 2.4926e-5 -> 0.999975
        (90.0, 0.999975074537903),
    ],
)
def test_los_probability(theta: float, expected: float) -> None:
    assert float(los_probability(theta, 9.61, 0.16)) == pytest.approx(expected, rel=1e-9)


def test_elevation_angle() -> None:
    # atan2(100, 250) = atan(0.4) = 0.380506 rad = 21.80141 deg; overhead = 90 deg
    assert float(elevation_deg(250.0, 100.0)) == pytest.approx(21.80140948635181, rel=1e-12)
    assert float(elevation_deg(0.0, 120.0)) == pytest.approx(90.0, rel=1e-12)


def gain(r: float, height: float) -> float:
    """The channel model's mean gain at one point (passed as 1-element arrays)."""
    return float(CH.mean_gain(np.array([r]), np.array([height]))[0])


def test_mean_gain_accepts_scalars() -> None:
    # regression: mean_gain_sq's in-place ops failed on scalars (TypeError)
    assert float(CH.mean_gain(0.0, 120.0)) == pytest.approx(7.847870644551533e-09, rel=1e-9)


def test_path_loss_overhead_120m() -> None:
    # FSPL = 20 log10(4 pi 2e9 120 / c) = 20 log10(10060.0) = 80.0520 dB
    # excess = 0.999975 * 1 + 0.000025 * 20 = 1.000474 dB -> PL = 81.0525 dB
    pl = path_loss_db(120.0, 0.999975074537903, 2e9, 1.0, 20.0)
    assert float(pl) == pytest.approx(81.05248163989533, rel=1e-9)
    # g = 10^(-8.105248) = 7.8479e-9, from the channel model's geometry path
    assert gain(0.0, 120.0) == pytest.approx(7.847870644551533e-09, rel=1e-9)


def test_path_loss_edge_of_coverage_100m_altitude() -> None:
    # r = 250, H = 100: d = sqrt(62500 + 10000) = 269.258 m
    # FSPL = 20 log10(4 pi 2e9 269.258 / c) = 87.0718 dB; P_LoS(21.8 deg) = 0.422583
    # excess = 0.422583 * 1 + 0.577417 * 20 = 11.97092 -> PL = 99.0427 dB, g = 1.24661e-10
    assert gain(250.0, 100.0) == pytest.approx(1.2466123890618095e-10, rel=1e-9)
    pl = path_loss_db(269.2582403567252, 0.4225830309277228, 2e9, 1.0, 20.0)
    assert float(pl) == pytest.approx(99.0426856132462, rel=1e-9)


def test_mean_gain_same_elevation_scales_as_distance_squared() -> None:
    # (300, 120) has the elevation of (250, 100): the gains differ by (269.258/323.110)^2 = 0.694444
    ratio = gain(300.0, 120.0) / gain(250.0, 100.0)
    assert ratio == pytest.approx((250.0 / 300.0) ** 2, rel=1e-9)
    assert gain(300.0, 120.0) == pytest.approx(8.657030479595922e-11, rel=1e-9)


def test_noise_power() -> None:
    # -174 dBm/Hz + 10 log10(20e6) + 7 = -174 + 73.0103 + 7 = -93.9897 dBm (about -94 dBm)
    # = 10^((-93.9897 - 30)/10) W = 3.9905e-13 W
    n0 = noise_power_w(-174.0, 20e6, 7.0)
    assert n0 == pytest.approx(N0_W, rel=1e-12)
    assert 10.0 * math.log10(n0 / 1e-3) == pytest.approx(-94.0, abs=0.02)
    assert CH.noise_w == pytest.approx(N0_W, rel=1e-12)
    # 1 MHz is 13 dB less: 10 log10(20) = 13.0103 dB
    assert noise_power_w(-174.0, 1e6, 7.0) == pytest.approx(N0_W / 20.0, rel=1e-12)


@pytest.mark.parametrize(
    ("speed", "expected"),
    [
        # hover: J0(0) = 1
        (0.0, 1.0),
        # 10 m/s: f_D = 10 * 2e9 / c = 66.713 Hz; x = 2 pi 66.713 0.002 = 0.838338
        # J0(x) = 1 - x^2/4 + x^4/64 - x^6/2304 + ...
        #       = 1 - 0.175703 + 0.007718 - 0.000151 + 0.000002 = 0.831866
        (10.0, 0.831866172485048),
        # 25 m/s: x = 2.095845; J0 = 0.168969 ("about 0.17", MODEL 5)
        (25.0, 0.16896911480994994),
    ],
)
def test_jakes_ageing(speed: float, expected: float) -> None:
    assert float(ageing_correlation(speed, 2e9, 2e-3)) == pytest.approx(expected, rel=1e-9)
    assert float(CH.rho(speed)) == pytest.approx(expected, rel=1e-9)


def test_rho_is_one_without_fading() -> None:
    flat = ChannelModel(Channel(fading="none"))
    assert float(flat.rho(25.0)) == 1.0


def test_aged_gain_limits() -> None:
    g, x = 2e-9, 1.7
    # rho = 1: the estimate is the channel: g X
    assert float(aged_gain(g, x, 1.0, 0.3, -0.4)) == pytest.approx(g * x, rel=1e-12)
    # rho = 0: only w ~ CN(0, g): g (w_re^2 + w_im^2) / 2 = 2e-9 * (0.09 + 0.16) / 2 = 2.5e-10
    assert float(aged_gain(g, x, 0.0, 0.3, -0.4)) == pytest.approx(2.5e-10, rel=1e-12)
    # rho = 0.6: s = sqrt(0.64/2) = 0.565685; re = 0.6 sqrt(1.7) + 0.565685*0.3 = 0.952010
    # im = -0.4 * 0.565685 = -0.226274; |h|^2 = g (0.906323 + 0.0512) = 1.915046e-9
    re = 0.6 * math.sqrt(1.7) + math.sqrt(0.32) * 0.3
    im = -0.4 * math.sqrt(0.32)
    assert float(aged_gain(g, x, 0.6, 0.3, -0.4)) == pytest.approx(g * (re**2 + im**2), rel=1e-12)
    assert float(aged_gain(g, x, 0.6, 0.3, -0.4)) == pytest.approx(1.915046e-9, rel=1e-6)


def test_aged_gain_keeps_mean_power() -> None:
    # E|h_tx|^2 = g (rho^2 E[X] + 1 - rho^2) = g for X ~ Exp(1), any rho
    rng = np.random.default_rng(0)
    n = 400_000
    x = rng.standard_exponential(n)
    w = rng.standard_normal((n, 2))
    for rho in (1.0, 0.83, 0.17):
        mean = float(aged_gain(1.0, x, rho, w[:, 0], w[:, 1]).mean())
        assert mean == pytest.approx(1.0, abs=0.01)


# ------------------------------------------------------------------ section 6: transmission
@pytest.mark.parametrize(
    ("phi", "expected"),
    [
        (1, 0.46209812037329684),  # ln4 * 1 / 3
        (3, 3.234686842613078),  # ln4 * 7 / 3
        (5, 14.325041731572204),  # ln4 * 31 / 3
    ],
)
def test_snr_threshold(phi: int, expected: float) -> None:
    assert float(snr_threshold(phi, 0.2, 3.0, 0.05)) == pytest.approx(expected, rel=1e-12)
    assert float(CH.snr_threshold(phi)) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(LN4 * (2**phi - 1) / 3.0, rel=1e-12)


def test_required_power() -> None:
    # phi 5, |h_est|^2 = 1e-8: 1.99526 * 3.99052e-13 * 14.32504 / 1e-8 = 1.14058e-3 W
    p = required_power_w(1e-8, 5, N0_W, M_LIN, 0.2, 3.0, 0.05)
    assert float(p) == pytest.approx(1.1405803663633984e-3, rel=1e-9)
    assert float(CH.transmit_power_w(1e-8, 5)) == pytest.approx(1.1405803663633984e-3, rel=1e-9)
    # phi 3, 1e-9: 1.99526 * 3.99052e-13 * 3.23469 / 1e-9 = 2.57550e-3 W
    assert float(CH.transmit_power_w(1e-9, 3)) == pytest.approx(2.575504053078641e-3, rel=1e-9)
    # a weak channel is capped at P_max: 1e-12 would need 1.14 W at phi 5
    assert float(CH.transmit_power_w(1e-12, 5)) == 0.1


def test_power_without_margin_meets_threshold_by_construction() -> None:
    # P |h|^2 / N0 = M * threshold when the channel does not change (uncapped)
    g = 7.847870644551533e-09
    p = float(CH.transmit_power_w(g, 5))
    assert p * g / N0_W == pytest.approx(M_LIN * 14.325041731572204, rel=1e-12)


@pytest.mark.parametrize(
    ("power", "unit", "expected"),
    [
        (0.1, 1e-3, 10),  # 0.1 W * 0.1 s / 1 mJ = 10 (in floats 10.000000000000002: still 10)
        (0.0255, 1e-3, 3),  # 2.55 -> ceil 3
        (1.1405803663633984e-3, 1e-3, 1),  # 0.114 -> 1
        (1e-9, 1e-3, 1),  # 1e-7 -> at least 1
        (0.1, 1.0, 1),  # the thesis' literal 1 J unit: 0.01 -> 1
        (0.1, 1e-6, 10_000),  # 10000.000000000002 -> 10000
        (0.03, 1e-4, 30),  # 0.003 / 1e-4 = 29.999999999999996 -> 30
    ],
)
def test_energy_units(power: float, unit: float, expected: int) -> None:
    assert int(CH.energy_units(power, unit)) == expected


def test_energy_units_small_unit() -> None:
    # regression: an absolute 1e-12 guard made 1e-7 J units cost 100001, not 100000
    assert int(CH.energy_units(0.1, 1e-7)) == 100_000


# ------------------------------------------------------------------ section 3: vehicle
PROP = Propulsion()


def test_propulsion_power_hover() -> None:
    # V = 0: P0 (1 + 0) + Pi sqrt(sqrt(1) - 0) + 0 = 79.86 + 88.63 = 168.49 W
    assert float(propulsion_power_w(0.0, PROP)) == pytest.approx(168.49, rel=1e-12)


def test_propulsion_power_at_10_and_25_m_s() -> None:
    # V = 10: blade 79.86 (1 + 300/14400) = 81.52375
    #   induced 88.63 sqrt(sqrt(1 + 10^4/(4*4.03^4)) - 100/(2*4.03^2))
    #         = 88.63 sqrt(3.236984 - 3.078647) = 88.63 sqrt(0.158337) = 35.26731
    #   parasite 0.5*0.6*1.225*0.05*0.503*1000 = 9.242625 -> 126.03369
    assert float(propulsion_power_w(10.0, PROP)) == pytest.approx(126.0336867737212, rel=1e-9)
    # V = 25: blade 79.86 (1 + 1875/14400) = 90.25844; induced 88.63 sqrt(sqrt(1 + 390625/
    #   1055.07) - 625/32.4818) = 88.63 * 0.161146 = 14.28234; parasite 0.009242625 * 15625
    #   = 144.41602 -> 248.95679
    assert float(propulsion_power_w(25.0, PROP)) == pytest.approx(248.9567911642395, rel=1e-9)
    # the rotary-wing curve dips below hover power at moderate speed
    assert propulsion_power_w(10.0, PROP) < propulsion_power_w(0.0, PROP)


LIM = VehicleLimits()


def test_speed_clipping() -> None:
    # |(30, 40)| = 50 -> scaled to 25, direction kept: (15, 20); climb -5 -> -3 (up), sink 5 -> 1.5
    v = clip_velocity([[30.0, 40.0, -5.0], [3.0, 4.0, 5.0], [0.0, 0.0, 0.0]], LIM)
    np.testing.assert_allclose(
        v, [[15.0, 20.0, -3.0], [3.0, 4.0, 1.5], [0.0, 0.0, 0.0]], rtol=1e-12
    )
    # v_min = 2: (0.3, 0.4) has norm 0.5 -> raised to 2: (1.2, 1.6); zero stays zero (hover)
    lim = VehicleLimits(v_min_m_s=2.0)
    v = clip_velocity([[0.3, 0.4, 0.0], [0.0, 0.0, 0.0]], lim)
    np.testing.assert_allclose(v, [[1.2, 1.6, 0.0], [0.0, 0.0, 0.0]], rtol=1e-12)


def test_position_command() -> None:
    # Kp (p_sp - p) with Kp = 1/s, plus the feed-forward
    v = position_command([10.0, 20.0, -100.0], [13.0, 16.0, -120.0], LIM)
    np.testing.assert_allclose(v, [3.0, -4.0, -20.0])
    v = position_command(
        [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], VehicleLimits(kp_pos_per_s=0.5), [2.0, 1.0, 0.0]
    )
    np.testing.assert_allclose(v, [2.5, 1.0, 0.0])


def test_first_order_lag_time_constant() -> None:
    # a 1 m/s step (well under the acceleration limit: first dv = 1 - e^(-1/30) = 0.0328 < 0.05)
    # after t = tau = 0.3 s the velocity is 1 - e^-1 = 0.632121 of the step (exact discretisation)
    p, v = np.zeros(3), np.zeros(3)
    for _ in range(30):
        p, v = integrate(p, v, [1.0, 0.0, 0.0], 0.01, LIM)
    assert v[0] == pytest.approx(0.6321205588285577, rel=1e-12)
    # the same with 3 steps of 0.1 s: the lag is exact for any step
    p2, v2 = np.zeros(3), np.zeros(3)
    for _ in range(3):
        p2, v2 = integrate(p2, v2, [1.0, 0.0, 0.0], 0.1, LIM)
    assert v2[0] == pytest.approx(0.6321205588285577, rel=1e-12)


def test_acceleration_limit() -> None:
    # from rest towards 25 m/s: the lag asks 25 (1 - e^(-1/30)) = 0.82 m/s per 10 ms, the limit
    # allows a_max h = 0.05; it binds all second (target - v >= 20 -> 0.656 > 0.05):
    # v(1 s) = 5.0 m/s, p(1 s) = a t^2 / 2 = 2.5 m
    p, v = np.zeros(3), np.zeros(3)
    for _ in range(100):
        p, v = integrate(p, v, [25.0, 0.0, 0.0], 0.01, LIM)
    assert v[0] == pytest.approx(5.0, rel=1e-12)
    assert p[0] == pytest.approx(2.5, rel=1e-12)
    # the limit is on the 3-D change: diagonal command, |dv| still a_max h per step
    p, v = np.zeros(3), np.zeros(3)
    p, v = integrate(p, v, [20.0, 15.0, 0.0], 0.01, LIM)
    assert math.hypot(v[0], v[1]) == pytest.approx(0.05, rel=1e-12)
    assert v[1] / v[0] == pytest.approx(0.75, rel=1e-12)


def test_wind_disturbance_scale() -> None:
    # dp = v dt + sigma dW: hover with noise n gives p = sigma sqrt(h) n = 0.5 * 0.1 * n
    p, v = integrate(np.zeros(3), np.zeros(3), np.zeros(3), 0.01, LIM, 0.5, [1.0, -2.0, 0.5])
    np.testing.assert_allclose(p, [0.05, -0.1, 0.025], rtol=1e-12)
    np.testing.assert_array_equal(v, np.zeros(3))


# ------------------------------------------------------------------ geodesy
HOME = Home()


def test_ned_geodetic_round_trip() -> None:
    for n, e, d in [(0.0, 0.0, 0.0), (1000.0, 1000.0, -120.0), (-250.5, 731.25, -99.0)]:
        lat, lon, alt = geodesy.ned_to_geodetic(n, e, d, HOME)
        back = geodesy.geodetic_to_ned(lat, lon, alt, HOME)
        np.testing.assert_allclose(back, (n, e, d), atol=1e-7)


def test_ned_to_geodetic_values() -> None:
    # 1 km north: 1000 / 6378137 rad = 1.567855e-4 rad = 0.00898315 deg of latitude
    lat, lon, alt = geodesy.ned_to_geodetic(1000.0, 0.0, -120.0, HOME)
    assert lat == pytest.approx(41.1780 + 0.008983152841195215, abs=1e-12)
    assert lon == pytest.approx(-8.5960, abs=1e-12)
    assert alt == pytest.approx(120.0)  # alt = home alt - down
    # 1 km east at 41.178 N: 0.00898315 / cos(41.178 deg) = 0.00898315 / 0.752668 = 0.0119351 deg
    _, lon, _ = geodesy.ned_to_geodetic(0.0, 1000.0, 0.0, HOME)
    assert lon - HOME.lon_deg == pytest.approx(
        0.008983152841195215 / math.cos(math.radians(41.178)), rel=1e-12
    )
    assert lon - HOME.lon_deg == pytest.approx(0.0119351, rel=1e-5)


# ------------------------------------------------------------------ transmission rules in the world
def field_scenario(tmp_path: Path, points: list[tuple[float, float]], **over: Any) -> Scenario:
    """An AoI scenario with sensors at given positions (layout: file), wind off, UAVs listed."""
    csv = tmp_path / "field.csv"
    csv.write_text("north_m,east_m\n" + "".join(f"{n},{e}\n" for n, e in points))
    data: dict[str, Any] = {
        "name": "eq",
        "problem": "aoi",
        "area": {"size_m": [600.0, 600.0]},
        "time": {"duration_s": 10.0},
        "sensors": {
            "count": len(points),
            "layout": "file",
            "file": "field.csv",
            "initial_queue": "full",
            "initial_battery": "full",
            "lambda_pkt": 0.0,
            "lambda_energy": 0.0,
        },
        "channel": {"fading": "none", "coverage_radius_m": None},
        "fleet": {
            "count": 1,
            "wind_sigma_m_sqrt_s": 0.0,
            "start": "list",
            "start_positions_m": [[300.0, 300.0]],
        },
    }
    for key, val in over.items():
        data[key] = {**data.get(key, {}), **val}
    return scenario_from_dict(data, source_dir=tmp_path)


def hover(world: World, sensor: list[int]) -> Any:
    n = world.n_uav
    return world.step(Action.aoi([sensor], np.zeros((1, n, 2)), world.scenario.aoi_modulation))


def test_transmission_overhead_costs_hand_computed_units(tmp_path: Path) -> None:
    # UAV straight above the sensor at 120 m, no fading: g = 7.84787e-9 (test_path_loss_overhead)
    # P = M N0 thr5 / g = 1.99526 * 3.99052e-13 * 14.32504 / 7.84787e-9 = 1.45336e-3 W
    # with 10 uJ units: 1.45336e-3 * 0.1 / 1e-5 = 14.53 -> 15 units
    sc = field_scenario(tmp_path, [(300.0, 300.0)], sensors={"energy_unit_j": 1e-5})
    w = World(sc)
    w.reset([0])
    q0, b0 = int(w.queue[0, 0]), int(w.battery[0, 0])
    assert (q0, b0) == (40, 50)
    res = hover(w, [0])
    assert int(res.outcome[0, 0]) == SUCCESS
    assert int(w.battery[0, 0]) == 50 - 15
    assert float(res.sensor_energy_j[0]) == pytest.approx(15e-5, rel=1e-12)
    assert int(res.delivered[0]) == 5 and int(w.queue[0, 0]) == 35  # phi = 5 packets
    # AoI cost after the delivery: t + slot - t_gen = 0 + 0.1 - 0
    assert float(res.aoi_mean_s[0]) == pytest.approx(0.1)
    # the UAV's report: queue and battery as they were before this transmission
    obs = w.observe()
    assert float(obs.report_queue[0, 0, 0]) == 40 and float(obs.report_battery[0, 0, 0]) == 50
    assert float(obs.report_age_s[0, 0, 0]) == pytest.approx(1.0)
    # AoI one frame later without a delivery: 1 + 0.1 - 0
    res = hover(w, [NO_SENSOR])
    assert float(res.aoi_mean_s[0]) == pytest.approx(1.1)
    assert int(res.outcome[0, 0]) == IDLE


def test_capped_power_fails_and_packets_stay(tmp_path: Path) -> None:
    # sensor 300 m away horizontally at 120 m: g = 8.65703e-11 needs
    # 1.99526 * 3.99052e-13 * 14.32504 / 8.65703e-11 = 0.13175 W > P_max: sends 0.1 W,
    # SNR = 0.1 * 8.65703e-11 / 3.99052e-13 = 21.694 vs threshold 14.325 -> it still succeeds.
    # at 400 m: SNR < 14.3 even at P_max: fails, 10 units spent, queue kept
    sc = field_scenario(
        tmp_path, [(300.0, 0.0), (300.0, 600.0)], fleet={"start_positions_m": [[300.0, 300.0]]}
    )
    w = World(sc)
    w.reset([0])
    g300 = float(w.gain[0, 0, 0])
    assert g300 == pytest.approx(8.657030479595922e-11, rel=1e-9)
    assert 0.1 * g300 / N0_W == pytest.approx(21.69390, rel=1e-5)
    res = hover(w, [0])
    assert int(res.outcome[0, 0]) == SUCCESS and int(w.battery[0, 0]) == 40

    sc = field_scenario(
        tmp_path,
        [(300.0, 0.0)],
        area={"size_m": [600.0, 800.0]},
        fleet={"start_positions_m": [[300.0, 400.0]]},
    )
    w = World(sc)
    w.reset([0])
    g400 = float(w.gain[0, 0, 0])
    # d = sqrt(400^2 + 120^2) = 417.612 m, elevation atan(120/400) = 16.6992 deg
    # P_LoS = 1/(1 + 9.61 e^(-0.16*7.0892)) = 1/(1 + 9.61*0.321662) = 0.244433
    # PL = 20 log10(4 pi 2e9 417.612 / c) + 0.244433 + 0.755567*20 = 90.88385 + 15.35577
    #    = 106.23961 dB -> g = 2.37705e-11; SNR at P_max = 0.1 g / N0 = 5.957 < 14.325
    assert g400 == pytest.approx(2.3770517304075807e-11, rel=1e-9)
    assert 0.1 * g400 / N0_W == pytest.approx(5.95674, rel=1e-5)
    res = hover(w, [0])
    assert int(res.outcome[0, 0]) == FADED
    # one failed transmission (the thesis' binary f_ij) carrying phi = 5 packets, which stay
    assert int(res.fading_loss[0]) == 1 and int(res.failed_packets[0]) == 5
    assert int(w.queue[0, 0]) == 40 and int(res.packet_loss[0]) == 1
    assert int(w.battery[0, 0]) == 40  # 0.1 W * 0.1 s / 1 mJ = 10 units spent anyway
    assert np.isinf(w.observe().report_age_s[0, 0, 0])  # no report from a failed packet


def test_collision_and_visit_records(tmp_path: Path) -> None:
    # three UAVs beacon sensor 0 (the third out of range): UAV 0 is answered, UAV 1 collides,
    # UAV 2 is out of range; sensor 0's TVR records UAVs 0 and 1 only
    sc = field_scenario(
        tmp_path,
        [(300.0, 300.0), (100.0, 100.0)],
        channel={"coverage_radius_m": 150.0},
        fleet={"count": 3, "start_positions_m": [[300.0, 300.0], [310.0, 300.0], [500.0, 500.0]]},
    )
    w = World(sc)
    w.reset([0])
    res = hover(w, [0, 0, 0])
    assert list(res.outcome[0]) == [SUCCESS, COLLIDED, OUT_OF_RANGE]
    assert int(res.collisions[0]) == 1 and int(res.transmissions[0]) == 1
    np.testing.assert_array_equal(w.tvr[0, 0], [0.0, 0.0, -np.inf])
    # UAV 0's report carries the visit records after this frame's beacons
    np.testing.assert_array_equal(w.observe().report_visit_delta_s[0, 0, 0], [1.0, 1.0, np.inf])
    # the answer goes to the lowest index, whatever order the UAVs are listed in
    res = hover(w, [1, 0, NO_SENSOR])
    assert list(res.outcome[0]) == [OUT_OF_RANGE, SUCCESS, IDLE]


def test_empty_battery_cannot_transmit(tmp_path: Path) -> None:
    sc = field_scenario(tmp_path, [(300.0, 300.0)], sensors={"initial_battery": "empty"})
    w = World(sc)
    w.reset([0])
    res = hover(w, [0])
    assert int(res.outcome[0, 0]) == NO_ENERGY and int(res.energy_outages[0]) == 1
    assert int(w.queue[0, 0]) == 40 and int(res.packet_loss[0]) == 0  # no packet lost by it
    assert int(res.transmissions[0]) == 0
    assert float(w.tvr[0, 0, 0]) == 0.0  # the beacon was still heard


def test_zero_margin_perfect_channel_always_succeeds(tmp_path: Path) -> None:
    # regression: with 0 dB margin rounding failed SNR == threshold
    # 25 sensors within 100 m of the UAV at 120 m, 8PSK: every power is far below P_max
    # (at phi = 3 nearly every such transmission is lost to rounding)
    pts = [(250.0 + 25.0 * (k % 5), 250.0 + 25.0 * (k // 5)) for k in range(25)]
    sc = field_scenario(
        tmp_path,
        pts,
        channel={"fade_margin_db": 0.0},
        sensors={"battery_levels": 1000},
        time={"duration_s": 25.0},
    )
    sc = scenario_from_dict(
        {**sc.model_dump(mode="json"), "aoi_modulation": 3}, source_dir=tmp_path
    )
    w = World(sc)
    w.reset([0])
    outcomes = [int(hover(w, [k]).outcome[0, 0]) for k in range(25)]
    assert outcomes == [SUCCESS] * 25


def test_speed_ages_the_channel_in_the_world() -> None:
    # MODEL 5: "fast movement leads to poor channel conditions". 8 UAVs fly out of the centre
    # at a constant speed, each serving its best in-range sensor; frames 6-15 (cruising).
    # measured faded shares: 0 at hover, 0.23 at 10 m/s, 0.54 at 15 m/s, 0.75 at 25 m/s
    shares = []
    for speed in (0.0, 10.0, 25.0):
        sc = scenario_from_dict(
            {
                "name": "age",
                "problem": "aoi",
                "time": {"duration_s": 16.0},
                "sensors": {
                    "count": 200,
                    "initial_battery": "full",
                    "battery_levels": 1000,
                    "initial_queue": "full",
                },
                "channel": {"coverage_radius_m": 150.0},
                "fleet": {
                    "count": 8,
                    "wind_sigma_m_sqrt_s": 0.0,
                    "start": "list",
                    "start_positions_m": [[500.0, 500.0]] * 8,
                },
            }
        )
        w = World(sc)
        w.reset([0, 1])
        ang = np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
        v = np.broadcast_to(np.stack([speed * np.cos(ang), speed * np.sin(ang)], -1), (2, 8, 2))
        ok = bad = 0
        for k in range(sc.frames):
            obs = w.observe()
            gain = np.where(obs.in_range, obs.channel_gain_db, -np.inf)
            sel = np.where(obs.in_range.any(-1), np.argmax(gain, axis=-1), NO_SENSOR)
            res = w.step(Action.aoi(sel, v, 5))
            if k >= 6:
                ok += int((res.outcome == SUCCESS).sum())
                bad += int((res.outcome == FADED).sum())
        shares.append(bad / (ok + bad))
    assert shares[0] == 0.0
    assert 0.1 < shares[1] < 0.4
    assert shares[2] > 0.6
