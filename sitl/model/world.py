"""The world model: a batch of independent UASNet worlds stepped one decision frame at a time.

This is the one model the learning envs and the SITL both step (docs/model.md
has every equation and the order of events). Arrays are vectorised over
(batch B, UAV I, sensor J); the only Python loops are over the B random
generators (one set per world, so a batch of B worlds equals B single worlds)
and over the vehicle sub-steps of a frame.

Order of events in frame k (t = k dt_frame):
  1. (done when the frame began) geometry from the UAV positions, mean gains,
     block fading X_ij drawn; the Observation reports them.
  2. The UAVs beacon their scheduled sensors; each beaconed sensor records the
     visit (TVR) and answers the lowest-index UAV that beaconed it (the others
     collide: their frame is wasted). The answered transmission uses power from
     the estimate g X, costs battery units, and succeeds if the aged channel
     (Jakes rho from the UAV's speed) still clears the SNR threshold.
  3. Success: min(phi, q) packets leave the queue, the UAV gets the sensor's
     report (battery, queue, visit records), the swarm's AoI of that sensor
     restarts (sample generated at t). Failure: the packets stay queued (ARQ) and
     the failed transmission counts once in the fading loss (the thesis' f_ij).
  4. Arrivals (Bernoulli lambda_pkt; into a full queue: dropped = overflow loss)
     and harvesting (Bernoulli lambda_energy, one unit, capped at E).
  5. Costs of the frame: fading loss + overflow; AoI evaluated at t + slot_s.
  6. Vehicles integrate over the frame (sub-steps), t advances, step 1 of the
     next frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from scenarios.schema import InitialFill, Problem, Scenario, StartLayout
from sitl.model.arrays import FloatArray, IntArray
from sitl.model.channel import ChannelModel, aged_gain
from sitl.model.field import sensor_positions
from sitl.model.guidance import follow_waypoints, geofence
from sitl.model.interface import NO_SENSOR, Action, Observation
from sitl.model.trajectories import waypoints as trajectory_waypoints
from sitl.model.vehicle import VehicleLimits, integrate, propulsion_power_w

# Outcome codes of one UAV's frame (FrameResult.outcome).
IDLE, SUCCESS, FADED, NO_ENERGY, COLLIDED, OUT_OF_RANGE = 0, 1, 2, 3, 4, 5
OUTCOME_NAMES = ("idle", "success", "faded", "no_energy", "collided", "out_of_range")


@dataclass(frozen=True)
class FrameResult:
    """What one frame cost, per world (B,) unless noted."""

    fading_loss: IntArray
    """Transmissions that failed on the faded channel (sum of the thesis' binary f_ij)."""
    overflow: IntArray
    """Packets dropped by full queues (g_j)."""
    overflow_by_sensor: IntArray
    """(B, J) those drops per sensor."""
    generated: IntArray
    delivered: IntArray
    transmissions: IntArray
    failed_packets: IntArray
    """Packets those failed transmissions carried (they stay queued: ARQ)."""
    queued: IntArray
    """Packets in all queues at the end of the frame (after arrivals)."""
    collisions: IntArray
    energy_outages: IntArray
    sensor_energy_j: FloatArray
    uav_energy_j: FloatArray
    aoi_mean_s: FloatArray
    aoi_max_s: FloatArray
    outcome: IntArray
    """(B, I) outcome code per UAV (see OUTCOME_NAMES)."""
    packets: IntArray
    """(B, I) packets each UAV received."""

    @property
    def packet_loss(self) -> IntArray:
        return self.fading_loss + self.overflow


def initial_positions(scenario: Scenario, wps: FloatArray | None) -> FloatArray:
    """(I, 2) start positions (north_m, east_m) of the fleet (for start: random, the area
    centre: the world draws the real ones per episode)."""
    fl = scenario.fleet
    n, e = scenario.area.size_m
    count = fl.count
    if fl.start is StartLayout.TRAJECTORY:
        assert wps is not None
        return wps[:, 0, :].copy()
    if fl.start is StartLayout.LIST:
        assert fl.start_positions_m is not None
        return np.asarray(fl.start_positions_m, dtype=np.float64)
    if fl.start is StartLayout.RANDOM:
        return np.tile([n / 2.0, e / 2.0], (count, 1))
    if fl.start is StartLayout.HOME:
        spacing = min(5.0, e / max(count, 1))
        return np.stack([np.full(count, 1.0), 1.0 + spacing * np.arange(count)], axis=1)
    cols = int(np.ceil(np.sqrt(count * e / n)))
    rows = int(np.ceil(count / cols))
    k = np.arange(count)
    return np.stack([(k // cols + 0.5) * n / rows, (k % cols + 0.5) * e / cols], axis=1)


class World:
    """B independent worlds of one scenario.

    `reset(seeds)` starts an episode in each world; `observe()` gives the
    Observation of every UAV, shape (B, I, ...); `step(action)` plays one frame
    with an Action shaped (B, I) and returns its FrameResult.
    """

    def __init__(self, scenario: Scenario, substeps: int | None = None) -> None:
        self.scenario = scenario
        self.problem = scenario.problem
        self.channel = ChannelModel(scenario.channel)
        self.limits = VehicleLimits.from_config(scenario.fleet.limits)
        self.sensors_ne = sensor_positions(scenario)
        self.waypoints = trajectory_waypoints(scenario)
        self.n_uav = scenario.fleet.count
        self.n_sensor = scenario.sensors.count
        self.dt = scenario.time.dt_frame_s
        self.substeps = substeps if substeps is not None else scenario.time.train_substeps
        self.frames = scenario.frames
        self._noise_w = self.channel.noise_w
        self._start_ne = initial_positions(scenario, self.waypoints)
        self.batch = 0
        self.frame = 0

    # ------------------------------------------------------------------ episode
    def reset(self, seeds: Sequence[int]) -> None:
        """Start an episode in len(seeds) worlds; world b is seeded by seeds[b] alone."""
        sc = self.scenario
        B, I, J = len(seeds), self.n_uav, self.n_sensor
        self.batch = B
        self.seeds = list(seeds)
        streams = [np.random.SeedSequence(int(s)).spawn(3) for s in seeds]
        self._sensor_rng = [np.random.default_rng(ss[0]) for ss in streams]
        self._channel_rng = [np.random.default_rng(ss[1]) for ss in streams]
        self._motion_rng = [np.random.default_rng(ss[2]) for ss in streams]

        D, E = sc.sensors.queue_len, sc.sensors.battery_levels
        self.queue = self._initial_fill(sc.sensors.initial_queue, D)
        self.battery = self._initial_fill(sc.sensors.initial_battery, E)
        self.frame = 0
        self.time_s = 0.0
        self.t_gen = np.full((B, J), -sc.sensors.initial_aoi_s)
        self.tvr = np.full((B, J, I), -np.inf)
        self.rep_time = np.full((B, I, J), -np.inf)
        self.rep_queue = np.zeros((B, I, J))
        self.rep_battery = np.zeros((B, I, J))
        self.rep_tvr = np.full((B, I, J, I), -np.inf)

        self.pos = np.zeros((B, I, 3))
        if sc.fleet.start is StartLayout.RANDOM:
            size = np.asarray(sc.area.size_m)
            self.pos[..., :2] = np.stack([g.random((I, 2)) * size for g in self._motion_rng])
        else:
            self.pos[..., :2] = self._start_ne[None]
        self.pos[..., 2] = -sc.fleet.altitude_m
        self.vel = np.zeros((B, I, 3))
        self.wp_index = np.zeros((B, I), dtype=np.int64)
        if self.waypoints is not None and sc.fleet.start is StartLayout.TRAJECTORY:
            self.wp_index[:] = 1 % self.waypoints.shape[1]
        self.uav_energy_j = np.zeros((B, I))
        self.fade = np.ones((B, I, J))  # block fading X of the current frame (filled in place)
        self._w = np.zeros((B, I, 2))
        self._u = np.zeros((B, 2 * J))
        self._wind = np.zeros((B, self.substeps, I, 3))
        n_m, e_m = sc.area.size_m
        self._fence_lo = np.broadcast_to(np.array([0.0, 0.0, -np.inf]), (B, I, 3)).copy()
        self._fence_hi = np.broadcast_to(np.array([n_m, e_m, np.inf]), (B, I, 3)).copy()
        self.last_velocity_cmd = np.zeros((B, I, 2))
        self.last_sensor = np.full((B, I), NO_SENSOR, dtype=np.int64)
        self.begin_frame()

    def _initial_fill(self, fill: InitialFill, cap: int) -> IntArray:
        J = self.n_sensor
        if fill is InitialFill.EMPTY:
            return np.zeros((self.batch, J), dtype=np.int64)
        if fill is InitialFill.FULL:
            return np.full((self.batch, J), cap, dtype=np.int64)
        return np.stack([g.integers(0, cap + 1, J) for g in self._sensor_rng]).astype(np.int64)

    @property
    def done(self) -> bool:
        return self.frame >= self.frames

    def begin_frame(self, draw_fading: bool = True) -> None:
        """Geometry, mean gains and this frame's block fading.

        draw_fading=False recomputes only the geometry and gains (the fading does not depend
        on position): a driver that moves the vehicles after `reset` (the SITL, whose fleet
        is airborne somewhere else when the episode starts) calls `set_vehicles` then
        `begin_frame(draw_fading=False)`, so that its random draws stay those of `step`."""
        dn = self.pos[:, :, 0, None] - self.sensors_ne[:, 0]
        de = self.pos[:, :, 1, None] - self.sensors_ne[:, 1]
        dn *= dn
        de *= de
        dn += de
        self.dist_sq = dn
        self.gain = self.channel.mean_gain_sq(dn, -self.pos[..., 2, None])
        if self.channel.rayleigh and draw_fading:
            for b, g in enumerate(self._channel_rng):
                g.standard_exponential(out=self.fade[b])
        radius = self.scenario.channel.coverage_radius_m
        self.in_range = (
            self.dist_sq <= radius * radius
            if radius is not None
            else np.ones(self.dist_sq.shape, dtype=bool)
        )

    # -------------------------------------------------------------- observation
    def observe(self) -> Observation:
        B, I, J = self.batch, self.n_uav, self.n_sensor
        t = self.time_s
        with np.errstate(divide="ignore"):
            gain_db = 10.0 * np.log10(self.gain * self.fade)
            mean_db = 10.0 * np.log10(self.gain)
        others = max(I - 1, 1)
        mf_vel = (
            self.last_velocity_cmd.sum(axis=1, keepdims=True) - self.last_velocity_cmd
        ) / others
        picks = np.zeros((B, J))
        chosen = self.last_sensor >= 0
        np.add.at(picks, (np.nonzero(chosen)[0], self.last_sensor[chosen]), 1.0)
        own = np.zeros((B, I, J))
        bi, ii = np.nonzero(chosen)
        own[bi, ii, self.last_sensor[chosen]] = 1.0
        share = (picks[:, None, :] - own) / others
        if self.problem is not Problem.AOI:  # the mean field is an input of the AoI problem only
            mf_vel = np.zeros_like(mf_vel)
            share = np.zeros_like(share)
        if self.waypoints is not None:
            wp = self.waypoints[np.arange(I)[None, :], self.wp_index]
            wp_index = self.wp_index.copy()
        else:
            wp = np.full((B, I, 2), np.nan)
            wp_index = np.full((B, I), -1, dtype=np.int64)
        return Observation(
            time_s=np.full((B, I), t),
            uav_index=np.broadcast_to(np.arange(I), (B, I)).copy(),
            position_ned_m=self.pos.copy(),
            velocity_ned_m_s=self.vel.copy(),
            channel_gain_db=np.where(self.in_range, gain_db, -np.inf),
            mean_gain_db=mean_db,
            in_range=self.in_range.copy(),
            sensor_ne_m=np.broadcast_to(self.sensors_ne, (B, I, J, 2)),
            report_age_s=t - self.rep_time,
            report_queue=self.rep_queue.copy(),
            report_battery=self.rep_battery.copy(),
            report_visit_delta_s=t - self.rep_tvr,
            aoi_s=np.broadcast_to((t - self.t_gen)[:, None, :], (B, I, J)).copy(),
            mean_field_velocity_ne_m_s=mf_vel,
            mean_field_sensor_share=share,
            waypoint_index=wp_index,
            waypoint_ne_m=wp,
        )

    # --------------------------------------------------------------------- step
    def _check_action(self, action: Action) -> tuple[IntArray, IntArray]:
        B, I, J = self.batch, self.n_uav, self.n_sensor
        sensor = np.asarray(action.sensor, dtype=np.int64)
        if sensor.shape != (B, I):
            raise ValueError(f"action.sensor has shape {sensor.shape}, expected (B, I) = {(B, I)}")
        if np.any((sensor < NO_SENSOR) | (sensor >= J)):
            bad = sensor[(sensor < NO_SENSOR) | (sensor >= J)][0]
            raise ValueError(
                f"action.sensor {bad} is not a sensor index in [0, {J}) or {NO_SENSOR}"
            )
        if self.problem is Problem.AOI:
            phi = np.full((B, I), self.scenario.aoi_modulation, dtype=np.int64)
        else:
            phi = np.asarray(action.modulation, dtype=np.int64)
            top = self.scenario.channel.max_modulation
            if phi.shape != (B, I) or np.any((phi < 1) | (phi > top)):
                raise ValueError(
                    f"action.modulation must be (B, I) integers in [1, {top}], got {phi}"
                )
        return sensor, phi

    def step(self, action: Action) -> FrameResult:
        """One frame: play_frame (radio and sensors), the vehicles fly the frame, end_frame."""
        result = self.play_frame(action)
        energy = self._move(action)
        self.end_frame()
        return replace(result, uav_energy_j=energy)

    def play_frame(self, action: Action) -> FrameResult:
        """Steps 2-5 of the frame (beacons, transmissions, arrivals, harvesting, costs) with
        the vehicles where they are; uav_energy_j is left at zero.

        `step` calls it; a driver that flies the vehicles itself (the SITL) calls
        `play_frame`, moves its vehicles, hands their state to `set_vehicles` and calls
        `end_frame`, so that both drivers run this very code."""
        if self.done:
            raise RuntimeError("episode is over: call reset()")
        sensor, phi = self._check_action(action)
        tx = self._transmit(sensor, phi)
        overflow_by_sensor, generated = self._sensors_evolve()
        aoi = self.time_s + self.scenario.channel.slot_s - self.t_gen
        self.last_sensor = sensor.copy()
        if self.problem is Problem.AOI:
            self.last_velocity_cmd = np.array(action.velocity_ne_m_s, dtype=np.float64)
        return FrameResult(
            overflow=overflow_by_sensor.sum(axis=1),
            overflow_by_sensor=overflow_by_sensor,
            generated=generated,
            queued=self.queue.sum(axis=1),
            aoi_mean_s=aoi.mean(axis=1),
            aoi_max_s=aoi.max(axis=1),
            uav_energy_j=np.zeros(self.batch),
            **tx,
        )

    def set_vehicles(
        self,
        position_ned_m: FloatArray,
        velocity_ned_m_s: FloatArray,
        waypoint_index: IntArray | None = None,
    ) -> None:
        """Vehicle state from an external driver, shape (B, I, 3) each, and (packet-loss
        problem) the waypoint each vehicle is flying to, shape (B, I)."""
        pos = np.asarray(position_ned_m, dtype=np.float64)
        vel = np.asarray(velocity_ned_m_s, dtype=np.float64)
        shape = (self.batch, self.n_uav, 3)
        if pos.shape != shape or vel.shape != shape:
            raise ValueError(f"vehicle state must have shape {shape}, got {pos.shape}, {vel.shape}")
        self.pos, self.vel = pos.copy(), vel.copy()
        if waypoint_index is not None:
            self.wp_index = (
                np.asarray(waypoint_index, dtype=np.int64).reshape(self.batch, -1).copy()
            )

    def end_frame(self) -> None:
        """Advance time by one frame and begin the next (geometry, gains, fading)."""
        self.frame += 1
        self.time_s = self.frame * self.dt
        self.begin_frame()

    def _transmit(self, sensor: IntArray, phi: IntArray) -> dict[str, NDArray[Any]]:
        B, I = self.batch, self.n_uav
        t = self.time_s
        bi = np.broadcast_to(np.arange(B)[:, None], (B, I))
        ii = np.broadcast_to(np.arange(I)[None, :], (B, I))
        chosen = sensor >= 0
        j = np.where(chosen, sensor, 0)
        reach = chosen & self.in_range[bi, ii, j]

        first = np.full((B, self.n_sensor), I, dtype=np.int64)
        np.minimum.at(first, (bi[reach], j[reach]), ii[reach])
        served = reach & (first[bi, j] == ii)
        self.tvr[bi[reach], j[reach], ii[reach]] = t

        g = self.gain[bi, ii, j]
        x = self.fade[bi, ii, j]
        g_est = g * x
        p_tx = self.channel.transmit_power_w(g_est, phi)
        units = self.channel.energy_units(p_tx, self.scenario.sensors.energy_unit_j)
        bat = self.battery[bi, j]
        sending = served & (bat >= units)

        if self.channel.rayleigh:
            w = self._w
            for b, gen in enumerate(self._channel_rng):
                gen.standard_normal(out=w[b])
            speed = np.sqrt(np.sum(self.vel**2, axis=-1))
            g_tx = self._aged(g, x, speed, w)
        else:
            g_tx = g_est
        ok = sending & self.channel.succeeds(p_tx, g_tx, phi)
        q = self.queue[bi, j]
        n = np.where(sending, np.minimum(phi, q), 0)

        sb, sj = bi[sending], j[sending]
        self.battery[sb, sj] -= units[sending]
        ob, oi, oj = bi[ok], ii[ok], j[ok]
        self.queue[ob, oj] -= n[ok]
        self.rep_time[ob, oi, oj] = t
        self.rep_queue[ob, oi, oj] = q[ok]
        self.rep_battery[ob, oi, oj] = bat[ok]
        self.rep_tvr[ob, oi, oj, :] = self.tvr[ob, oj, :]
        self.t_gen[ob, oj] = t

        outcome = np.full((B, I), IDLE, dtype=np.int64)
        outcome[chosen & ~reach] = OUT_OF_RANGE
        outcome[reach & ~served] = COLLIDED
        outcome[served & ~sending] = NO_ENERGY
        outcome[sending & ~ok] = FADED
        outcome[ok] = SUCCESS
        failed = sending & ~ok
        return {
            "fading_loss": failed.sum(axis=1),
            "delivered": np.where(ok, n, 0).sum(axis=1),
            "transmissions": sending.sum(axis=1),
            "failed_packets": np.where(failed, n, 0).sum(axis=1),
            "collisions": (reach & ~served).sum(axis=1),
            "energy_outages": (served & ~sending).sum(axis=1),
            "sensor_energy_j": np.where(sending, units, 0).sum(axis=1)
            * self.scenario.sensors.energy_unit_j,
            "outcome": outcome,
            "packets": np.where(ok, n, 0),
        }

    def _aged(self, g: FloatArray, x: FloatArray, speed: FloatArray, w: FloatArray) -> FloatArray:
        return aged_gain(g, x, self.channel.rho(speed), w[..., 0], w[..., 1])

    def _fence_in(self, size: FloatArray) -> None:
        """The hard edge of the geofence: a vehicle pushed past the area's edge (by the
        velocity lag under a mixed command, or by the wind) is put back on it and loses its
        outward velocity. (Whole (B, I, 3) arrays against full-shape bounds: numpy is several
        times slower on the strided [..., :2] views.)"""
        lo, hi = self._fence_lo, self._fence_hi
        low, high = self.pos < lo, self.pos > hi
        np.maximum(self.pos, lo, out=self.pos)
        np.minimum(self.pos, hi, out=self.pos)
        np.copyto(self.vel, np.maximum(self.vel, 0.0), where=low)
        np.copyto(self.vel, np.minimum(self.vel, 0.0), where=high)

    def _sensors_evolve(self) -> tuple[IntArray, IntArray]:
        J = self.n_sensor
        s = self.scenario.sensors
        u = self._u
        for b, g in enumerate(self._sensor_rng):
            g.random(out=u[b])
        arrive = u[:, :J] < s.lambda_pkt
        full = self.queue >= s.queue_len
        dropped = arrive & full
        self.queue += (arrive & ~full).astype(np.int64)
        harvest = (u[:, J:] < s.lambda_energy).astype(np.int64)
        self.battery = np.minimum(s.battery_levels, self.battery + harvest)
        return dropped.astype(np.int64), arrive.sum(axis=1)

    def _move(self, action: Action) -> FloatArray:
        """Integrate the fleet over one frame; returns propulsion energy (J) per world."""
        sc = self.scenario
        lim = self.limits
        B, I = self.batch, self.n_uav
        h = self.dt / self.substeps
        sigma = sc.fleet.wind_sigma_m_sqrt_s
        noise = None
        if sigma > 0:
            noise = self._wind
            for b, g in enumerate(self._motion_rng):
                g.standard_normal(out=noise[b])
        z_sp = -sc.fleet.altitude_m
        size = np.asarray(sc.area.size_m)
        hspeed = np.empty((self.substeps, B, I))
        if self.problem is Problem.PACKET_LOSS:
            speed = np.clip(np.asarray(action.speed_m_s, float), lim.v_min_m_s, lim.v_max_m_s)
            cmd_ne = np.zeros((B, I, 2))
        else:
            cmd_ne = np.asarray(action.velocity_ne_m_s, dtype=np.float64).reshape(B, I, 2)
            if not np.all(np.isfinite(cmd_ne)):
                raise ValueError("action.velocity_ne_m_s must be finite")
        accept = sc.fleet.trajectory.acceptance_radius_m
        loops = None if self.waypoints is None else self.waypoints[None]  # (1, I, N, 2)
        v_cmd = np.zeros((B, I, 3))
        for k in range(self.substeps):
            if self.problem is Problem.PACKET_LOSS:
                assert loops is not None
                self.wp_index, cmd_ne = follow_waypoints(
                    loops, self.wp_index, self.pos[..., :2], speed, np.maximum(accept, speed * h)
                )
            v_cmd[..., :2] = geofence(cmd_ne, self.pos[..., :2], size, lim)
            v_cmd[..., 2] = lim.kp_pos_per_s * (z_sp - self.pos[..., 2])
            self.pos, self.vel = integrate(
                self.pos, self.vel, v_cmd, h, lim, sigma, None if noise is None else noise[:, k]
            )
            self._fence_in(size)
            hspeed[k] = np.hypot(self.vel[..., 0], self.vel[..., 1])
        energy = propulsion_power_w(hspeed, sc.fleet.propulsion).sum(axis=0) * h
        self.uav_energy_j += energy
        return energy.sum(axis=1)
