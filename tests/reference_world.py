"""A deliberately plain reference implementation of the world model (MODEL.md sections 3-7).

One world, one Python object per sensor and per UAV, loops everywhere, `math`
scalars only. numpy is used for nothing but drawing the random numbers, in
exactly the layout sitl/model/world.py uses, so the two can be held together frame by
frame. Every equation is re-derived from MODEL.md; no equation comes from
sitl.model.world, sitl.model.channel or sitl.model.vehicle (only the scenario geometry --
sensor layout, waypoint loops, start positions -- is taken from sitl, since
those are tested on their own in test_invariants.py).

Two vehicle rules MODEL.md leaves open follow the docstrings of sitl/model/world.py: a waypoint
also counts as reached once the UAV is past it along its leg, and the AoI problem's
geofence caps the speed toward each edge at distance d to min(sqrt(a_max d), Kp d).

Random-number layout (per world, seed -> SeedSequence(seed).spawn(3)):
  sensor_rng:  reset: queues (if 'uniform') integers(0, D+1, J), then batteries
               (if 'uniform') integers(0, E+1, J); every step: random(2 J)
               (first J: arrivals, next J: harvesting).
  channel_rng: every frame start: standard_exponential((I, J)) if Rayleigh;
               every step: standard_normal((I, 2)) if Rayleigh (w_re, w_im per UAV).
  motion_rng:  reset: random((I, 2)) if fleet.start is 'random' (start = u * area);
               every step: standard_normal((substeps, I, 3)) if wind_sigma > 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scenarios.schema import Fading, InitialFill, Problem, Scenario, StartLayout
from sitl.model.field import sensor_positions
from sitl.model.interface import NO_SENSOR
from sitl.model.trajectories import waypoints as trajectory_waypoints
from sitl.model.world import initial_positions

C_LIGHT = 299_792_458.0
INF = math.inf

IDLE, SUCCESS, FADED, NO_ENERGY, COLLIDED, OUT_OF_RANGE = 0, 1, 2, 3, 4, 5


# ---------------------------------------------------------------- equations (scalars)
def j0(x: float) -> float:
    """Bessel J0 by its power series sum_k (-1)^k (x/2)^(2k) / (k!)^2 (|x| < ~10 here)."""
    term = 1.0
    total = 1.0
    y = (x / 2.0) ** 2
    k = 0
    while True:
        k += 1
        term *= -y / (k * k)
        total += term
        if abs(term) < 1e-18:
            return total


def los_probability(theta_deg: float, a: float, b: float) -> float:
    """MODEL 5: P_LoS = 1 / (1 + a exp(-b (theta - a)))."""
    return 1.0 / (1.0 + a * math.exp(-b * (theta_deg - a)))


def mean_gain(r: float, height: float, ch) -> float:
    """MODEL 5: g = 10^(-PL/10), PL = FSPL(d) + P_LoS eta_LoS + (1 - P_LoS) eta_NLoS."""
    d = math.sqrt(r * r + height * height)
    theta = math.degrees(math.atan2(height, r))
    p = los_probability(theta, ch.los_a, ch.los_b)
    pl = (
        20.0 * math.log10(4.0 * math.pi * ch.carrier_hz * d / C_LIGHT)
        + p * ch.eta_los_db
        + (1.0 - p) * ch.eta_nlos_db
    )
    return 10.0 ** (-pl / 10.0)


def noise_w(ch) -> float:
    """MODEL 5: N0 = -174 dBm/Hz + 10 log10(B) + NF, converted to watts."""
    dbm = ch.noise_psd_dbm_hz + 10.0 * math.log10(ch.bandwidth_hz) + ch.noise_figure_db
    return 10.0 ** ((dbm - 30.0) / 10.0)


def snr_needed(phi: int, ch) -> float:
    """MODEL 6: ln(k1/eps) (2^phi - 1) / k2."""
    return math.log(ch.k1 / ch.ber) * (2.0**phi - 1.0) / ch.k2


def tx_power(g_est: float, phi: int, ch) -> float:
    """MODEL 6: P = min(M N0 ln(k1/eps)(2^phi-1) / (k2 |h_est|^2), P_max)."""
    margin = 10.0 ** (ch.fade_margin_db / 10.0)
    if g_est <= 0.0:
        return ch.p_max_w
    return min(margin * noise_w(ch) * snr_needed(phi, ch) / g_est, ch.p_max_w)


REL_SLACK = 1e-9
"""Rounding slack of the two comparisons the equations make exact: a whole number of units
(0.1 W * 0.1 s / 1 mJ is 10.000000000000002 in floats) and an SNR that "reaches" the
threshold (equal to it with no margin and a channel that does not change)."""


def energy_units(power_w: float, slot_s: float, unit_j: float) -> int:
    """MODEL 4: ceil(P t_tx / unit), at least 1."""
    e = power_w * slot_s / unit_j
    return max(1, math.ceil(e * (1.0 - REL_SLACK)))


def succeeds(power_w: float, gain_tx: float, phi: int, ch) -> bool:
    """MODEL 6: the SNR actually seen, P |h_tx|^2 / N0, reaches ln(k1/eps)(2^phi - 1)/k2."""
    return power_w * gain_tx / noise_w(ch) >= snr_needed(phi, ch) * (1.0 - REL_SLACK)


def jakes_rho(speed: float, ch) -> float:
    """MODEL 5: rho = J0(2 pi f_D tau_csi), f_D = v f_c / c."""
    return j0(2.0 * math.pi * (speed * ch.carrier_hz / C_LIGHT) * ch.tau_csi_s)


def propulsion_w(v: float, pr) -> float:
    """MODEL 3 (Zeng, Xu & Zhang 2019)."""
    blade = pr.p0_w * (1.0 + 3.0 * v * v / (pr.u_tip_m_s * pr.u_tip_m_s))
    v0 = pr.v0_m_s
    induced = pr.pi_w * math.sqrt(math.sqrt(1.0 + v**4 / (4.0 * v0**4)) - v * v / (2.0 * v0 * v0))
    parasite = 0.5 * pr.d0 * pr.rho_kg_m3 * pr.solidity * pr.rotor_area_m2 * v**3
    return blade + induced + parasite


# ---------------------------------------------------------------- objects
@dataclass
class Report:
    """What a sensor told one UAV in its last successful data packet."""

    time: float = -INF
    queue: int = 0
    battery: int = 0
    tvr: list[float] = field(default_factory=list)


@dataclass
class Sensor:
    index: int
    north: float
    east: float
    queue: int
    battery: int
    t_gen: float
    tvr: list[float]
    """Visit record: per UAV, the time it last beaconed this sensor in range."""


@dataclass
class Uav:
    index: int
    pos: list[float]
    vel: list[float]
    wp_index: int
    energy_j: float = 0.0
    last_cmd: tuple[float, float] = (0.0, 0.0)
    last_sensor: int = NO_SENSOR
    reports: list[Report] = field(default_factory=list)
    # this frame's channel (set at frame start)
    dist: list[float] = field(default_factory=list)
    gain: list[float] = field(default_factory=list)
    fade: list[float] = field(default_factory=list)
    in_range: list[bool] = field(default_factory=list)


@dataclass
class RefFrame:
    fading_loss: int
    overflow: int
    generated: int
    delivered: int
    transmissions: int
    failed_packets: int
    queued: int
    collisions: int
    energy_outages: int
    sensor_energy_j: float
    uav_energy_j: float
    aoi_mean_s: float
    aoi_max_s: float
    outcome: list[int]
    packets: list[int]


# ---------------------------------------------------------------- the world
class ReferenceWorld:
    """One world of `scenario`, seeded by `seed`; step() takes per-UAV Python lists."""

    def __init__(self, scenario: Scenario, seed: int, substeps: int | None = None) -> None:
        self.sc = scenario
        self.seed = int(seed)
        self.substeps = substeps if substeps is not None else scenario.time.train_substeps
        self.ch = scenario.channel
        self.n0 = noise_w(self.ch)
        self.rayleigh = self.ch.fading is Fading.RAYLEIGH
        self.I = scenario.fleet.count
        self.J = scenario.sensors.count
        wps = trajectory_waypoints(scenario)
        self.wps = None if wps is None else [[tuple(map(float, p)) for p in loop] for loop in wps]
        self.start = [tuple(map(float, p)) for p in initial_positions(scenario, wps)]
        self.sensor_ne = [tuple(map(float, p)) for p in sensor_positions(scenario)]
        self.reset()

    # ------------------------------------------------------------ episode
    def reset(self) -> None:
        sc = self.sc
        ss = np.random.SeedSequence(self.seed).spawn(3)
        self.sensor_rng = np.random.default_rng(ss[0])
        self.channel_rng = np.random.default_rng(ss[1])
        self.motion_rng = np.random.default_rng(ss[2])
        s = sc.sensors
        queues = self._fill(s.initial_queue, s.queue_len)
        batteries = self._fill(s.initial_battery, s.battery_levels)
        self.sensors = [
            Sensor(j, n, e, queues[j], batteries[j], -s.initial_aoi_s, [-INF] * self.I)
            for j, (n, e) in enumerate(self.sensor_ne)
        ]
        if sc.fleet.start is StartLayout.RANDOM:  # drawn anew every episode
            size = sc.area.size_m
            xy = self.motion_rng.random((self.I, 2))
            start = [(float(xy[i, 0]) * size[0], float(xy[i, 1]) * size[1]) for i in range(self.I)]
        else:
            start = self.start
        first_wp = 0
        if self.wps is not None and sc.fleet.start is StartLayout.TRAJECTORY:
            first_wp = 1 % len(self.wps[0])
        self.uavs = [
            Uav(
                i,
                [start[i][0], start[i][1], -sc.fleet.altitude_m],
                [0.0, 0.0, 0.0],
                first_wp,
                reports=[Report(tvr=[-INF] * self.I) for _ in range(self.J)],
            )
            for i in range(self.I)
        ]
        self.frame = 0
        self.t = 0.0
        self.begin_frame()

    def _fill(self, fill: InitialFill, cap: int) -> list[int]:
        if fill is InitialFill.EMPTY:
            return [0] * self.J
        if fill is InitialFill.FULL:
            return [cap] * self.J
        return [int(x) for x in self.sensor_rng.integers(0, cap + 1, self.J)]

    def begin_frame(self) -> None:
        fade = self.channel_rng.standard_exponential((self.I, self.J)) if self.rayleigh else None
        radius = self.ch.coverage_radius_m
        for u in self.uavs:
            height = -u.pos[2]
            u.dist, u.gain, u.fade, u.in_range = [], [], [], []
            for s in self.sensors:
                dn = u.pos[0] - s.north
                de = u.pos[1] - s.east
                r = math.sqrt(dn * dn + de * de)
                u.dist.append(r)
                u.gain.append(mean_gain(r, height, self.ch))
                u.fade.append(1.0 if fade is None else float(fade[u.index, s.index]))
                u.in_range.append(True if radius is None else r <= radius)

    # ------------------------------------------------------------ observation
    def observe(self, i: int) -> dict[str, object]:
        """UAV i's observation as plain Python values (names as in
        sitl.model.interface.Observation)."""
        u = self.uavs[i]
        t = self.t
        others = max(self.I - 1, 1)
        mf = [0.0, 0.0]
        share = [0.0] * self.J
        for o in self.uavs:
            if o.index == i or self.sc.problem is not Problem.AOI:
                continue  # the mean field is an input of the AoI problem only
            mf[0] += o.last_cmd[0] / others
            mf[1] += o.last_cmd[1] / others
            if o.last_sensor != NO_SENSOR:
                share[o.last_sensor] += 1.0 / others
        gain_db, mean_db = [], []
        for j in range(self.J):
            g = u.gain[j]
            gx = g * u.fade[j]
            mean_db.append(10.0 * math.log10(g) if g > 0 else -INF)
            gdb = 10.0 * math.log10(gx) if gx > 0 else -INF
            gain_db.append(gdb if u.in_range[j] else -INF)
        return {
            "time_s": t,
            "position_ned_m": list(u.pos),
            "velocity_ned_m_s": list(u.vel),
            "channel_gain_db": gain_db,
            "mean_gain_db": mean_db,
            "in_range": list(u.in_range),
            "report_age_s": [t - r.time for r in u.reports],
            "report_queue": [float(r.queue) for r in u.reports],
            "report_battery": [float(r.battery) for r in u.reports],
            "report_visit_delta_s": [[t - x for x in r.tvr] for r in u.reports],
            "aoi_s": [t - s.t_gen for s in self.sensors],
            "mean_field_velocity_ne_m_s": mf,
            "mean_field_sensor_share": share,
            "waypoint_index": u.wp_index if self.wps is not None else -1,
        }

    # ------------------------------------------------------------ step
    def step(
        self,
        sensor: list[int],
        modulation: list[int],
        speed: list[float],
        velocity: list[tuple[float, float]],
    ) -> RefFrame:
        sc = self.sc
        I = self.I
        t = self.t
        if sc.problem is Problem.AOI:
            modulation = [sc.aoi_modulation] * I
        out = RefFrame(0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, [IDLE] * I, [0] * I)

        # 2. beacons: every in-range beacon is a visit; the lowest-index UAV is answered
        answered: dict[int, int] = {}
        for u in self.uavs:
            j = sensor[u.index]
            if j == NO_SENSOR:
                continue
            if not u.in_range[j]:
                out.outcome[u.index] = OUT_OF_RANGE
                continue
            self.sensors[j].tvr[u.index] = t
            if j in answered:
                out.outcome[u.index] = COLLIDED
                out.collisions += 1
            else:
                answered[j] = u.index

        w = self.channel_rng.standard_normal((I, 2)) if self.rayleigh else None

        # 2-3. the answered transmissions (each sensor answers at most one UAV)
        for u in self.uavs:
            j = sensor[u.index]
            if j == NO_SENSOR or answered.get(j) != u.index:
                continue
            s = self.sensors[j]
            phi = int(modulation[u.index])
            g, x = u.gain[j], u.fade[j]
            p = tx_power(g * x, phi, self.ch)
            units = energy_units(p, self.ch.slot_s, sc.sensors.energy_unit_j)
            if s.battery < units:
                out.outcome[u.index] = NO_ENERGY
                out.energy_outages += 1
                continue
            if self.rayleigh:
                assert w is not None
                v = math.sqrt(u.vel[0] ** 2 + u.vel[1] ** 2 + u.vel[2] ** 2)
                rho = jakes_rho(v, self.ch)
                sd = math.sqrt(max(0.0, 1.0 - rho * rho) / 2.0)
                re = rho * math.sqrt(x) + sd * float(w[u.index, 0])
                im = sd * float(w[u.index, 1])
                g_tx = g * (re * re + im * im)
            else:
                g_tx = g  # X = 1, nothing ages
            q_before, b_before = s.queue, s.battery
            n = min(phi, s.queue)
            s.battery -= units
            out.transmissions += 1
            out.sensor_energy_j += units * sc.sensors.energy_unit_j
            if succeeds(p, g_tx, phi, self.ch):
                s.queue -= n
                s.t_gen = t
                u.reports[j] = Report(t, q_before, b_before, list(s.tvr))
                out.outcome[u.index] = SUCCESS
                out.delivered += n
                out.packets[u.index] = n
            else:
                # MODEL 7: the thesis' f_ij is binary, one per failed transmission; the
                # packets stay queued (ARQ) and are reported apart
                out.outcome[u.index] = FADED
                out.fading_loss += 1
                out.failed_packets += n

        # 4. arrivals and harvesting
        cfg = sc.sensors
        uu = self.sensor_rng.random(2 * self.J)
        for s in self.sensors:
            if uu[s.index] < cfg.lambda_pkt:
                out.generated += 1
                if s.queue >= cfg.queue_len:
                    out.overflow += 1
                else:
                    s.queue += 1
            if uu[self.J + s.index] < cfg.lambda_energy:
                s.battery = min(cfg.battery_levels, s.battery + 1)
        out.queued = sum(s.queue for s in self.sensors)

        # 5. AoI at the end of the data slot
        ages = [t + self.ch.slot_s - s.t_gen for s in self.sensors]
        out.aoi_mean_s = sum(ages) / len(ages)
        out.aoi_max_s = max(ages)

        # 6. vehicles
        out.uav_energy_j = self._move(speed, velocity)
        for u in self.uavs:
            u.last_sensor = sensor[u.index]
        self.frame += 1
        self.t = self.frame * sc.time.dt_frame_s
        self.begin_frame()
        return out

    def _move(self, speed: list[float], velocity: list[tuple[float, float]]) -> float:
        sc = self.sc
        lim = sc.fleet.limits
        n_sub = self.substeps
        h = sc.time.dt_frame_s / n_sub
        sigma = sc.fleet.wind_sigma_m_sqrt_s
        noise = self.motion_rng.standard_normal((n_sub, self.I, 3)) if sigma > 0 else None
        z_sp = -sc.fleet.altitude_m
        accept = sc.fleet.trajectory.acceptance_radius_m
        lag = 1.0 - math.exp(-h / lim.tau_v_s)
        total = 0.0
        for u in self.uavs:
            i = u.index
            cruise = min(max(float(speed[i]), lim.v_min_m_s), lim.v_max_m_s)
            cmd = [0.0, 0.0, 0.0]
            for k in range(n_sub):
                if sc.problem is Problem.PACKET_LOSS:
                    wanted = self._waypoint_command(u, cruise, max(accept, cruise * h))
                else:
                    wanted = velocity[i]
                cmd[0], cmd[1] = self._geofence(u, wanted)
                cmd[2] = lim.kp_pos_per_s * (z_sp - u.pos[2])
                # command limits
                hs = math.hypot(cmd[0], cmd[1])
                if hs > 1e-12:
                    f = min(max(hs, lim.v_min_m_s), lim.v_max_m_s) / hs
                    target = [cmd[0] * f, cmd[1] * f]
                else:
                    target = [0.0, 0.0]
                target.append(min(max(cmd[2], -lim.v_up_max_m_s), lim.v_down_max_m_s))
                # first-order lag, then the acceleration limit
                dv = [(target[c] - u.vel[c]) * lag for c in range(3)]
                norm = math.sqrt(dv[0] ** 2 + dv[1] ** 2 + dv[2] ** 2)
                cap = lim.a_max_m_s2 * h
                if norm > cap:
                    dv = [d * cap / norm for d in dv]
                new_v = [u.vel[c] + dv[c] for c in range(3)]
                for c in range(3):
                    u.pos[c] += 0.5 * (u.vel[c] + new_v[c]) * h
                    if noise is not None:
                        u.pos[c] += sigma * math.sqrt(h) * float(noise[k, i, c])
                u.vel = new_v
                self._fence_in(u)
                e = propulsion_w(math.hypot(new_v[0], new_v[1]), sc.fleet.propulsion) * h
                u.energy_j += e
                total += e
            # the mean field reports the other UAVs' last actions (AoI problem; in the
            # packet-loss problem it is not observed)
            if sc.problem is Problem.AOI:
                u.last_cmd = (float(velocity[i][0]), float(velocity[i][1]))
        return total

    def _waypoint_command(self, u: Uav, cruise: float, accept: float) -> tuple[float, float]:
        """Fly at the cruise speed straight at the current waypoint; the waypoint counts as
        reached within `accept` or once the UAV is past it along the leg from the previous
        one (projection of (p - prev) on the leg at least the leg's length)."""
        assert self.wps is not None
        loop = self.wps[u.index]
        n = len(loop)
        tn, te = loop[u.wp_index]
        pn, pe = loop[(u.wp_index - 1) % n]
        dist = math.sqrt((tn - u.pos[0]) ** 2 + (te - u.pos[1]) ** 2)
        ln, le = tn - pn, te - pe
        along = (u.pos[0] - pn) * ln + (u.pos[1] - pe) * le
        if dist < accept or along >= ln * ln + le * le:
            u.wp_index = (u.wp_index + 1) % n
            tn, te = loop[u.wp_index]
        dn, de = tn - u.pos[0], te - u.pos[1]
        f = cruise / max(math.sqrt(dn * dn + de * de), 1e-9)
        return dn * f, de * f

    def _fence_in(self, u: Uav) -> None:
        """Past an edge: back onto it, outward velocity dropped."""
        for c in range(2):
            edge = self.sc.area.size_m[c]
            if u.pos[c] < 0.0:
                u.pos[c] = 0.0
                u.vel[c] = max(u.vel[c], 0.0)
            elif u.pos[c] > edge:
                u.pos[c] = edge
                u.vel[c] = min(u.vel[c], 0.0)

    def _geofence(self, u: Uav, cmd: tuple[float, float]) -> tuple[float, float]:
        """Both problems: the speed toward an edge at distance d is at most
        min(sqrt(a_max d), Kp d) (negative outside: back in), per axis."""
        lim = self.sc.fleet.limits
        out = []
        for c in range(2):
            low = u.pos[c]  # distance to the south / west edge
            high = self.sc.area.size_m[c] - u.pos[c]  # to the north / east edge
            cap_low = min(math.sqrt(lim.a_max_m_s2 * max(low, 0.0)), lim.kp_pos_per_s * low)
            cap_high = min(math.sqrt(lim.a_max_m_s2 * max(high, 0.0)), lim.kp_pos_per_s * high)
            out.append(min(max(float(cmd[c]), -cap_low), cap_high))
        return out[0], out[1]
