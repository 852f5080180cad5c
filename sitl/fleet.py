"""The SITL fleet: every UAV of a scenario as a MAVLink endpoint, stepped together in one process.

The vehicle kinematics are the world model's (sitl.model.vehicle.integrate), vectorised
over the fleet and stepped at the scenario's physics_hz. Time is the fleet's own
simulated clock: `tick()` advances it by one physics step (lockstep: tests and
`serve --lockstep` call it), `run_realtime()` paces ticks against a ScaledClock
(real time x speed-up) and answers packets as soon as they arrive. With
`radio=FleetRadioConfig(...)` the fleet also hosts the UAVs' sensor radios
(sitl.fleet_radio): polled with the vehicles, ticked every physics step, and in
lockstep the fleet's time waits while a radio frame waits for beacons.
"""

from __future__ import annotations

import ipaddress
import math
import selectors
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path

import numpy as np

from mavproto.px4_modes import Px4Mode
from mavproto.signing import SignatureVerifier, SigningKeyError, check_key
from scenarios.errors import UserError
from scenarios.schema import PX4_API_LOCAL_OFFSET, PX4_GCS_LOCAL_OFFSET, Scenario
from sitl.clock import Clock
from sitl.fleet_radio import FleetRadio, FleetRadioConfig
from sitl.mavlink.autopilot import (
    CONTROL_COLUMNS,
    CONTROL_FEEDFORWARD,
    CONTROL_MAX_CLIMB,
    CONTROL_MAX_DESCENT,
    CONTROL_MAX_HORIZONTAL,
    CONTROL_TARGET,
    CONTROL_TRACK,
    Autopilot,
    Control,
)
from sitl.mavlink.endpoint import COMPID, VehicleEndpoint
from sitl.mavlink.link import Link, LinkError
from sitl.mavlink.params import ParamStore, param_specs
from sitl.mavlink.tlog import TlogWriter
from sitl.model.trajectories import waypoints
from sitl.model.vehicle import (
    VehicleLimits,
    integrate,
    integrate_one,
    position_command,
    propulsion_power_w,
)
from sitl.model.world import initial_positions
from sitl.radio.endpoint import RadioError

MAX_VEHICLES = 254
MAX_CATCH_UP_S = 0.25
"""Real time: a fleet behind its clock by more than this (simulated seconds) lets the clock
slip instead of catching up: a burst of physics steps with no input in between would look,
in simulated time, like a setpoint stream gap (COM_OF_LOSS_T = 1 s) and trip the clients'
failsafes when the machine merely stalled the fleet for a moment."""
SCALAR_FLEET_MAX = 4
"""Up to this many vehicles the physics runs in plain floats (numpy's per-call overhead
dominates a (1, 3) array); beyond it, vectorised."""
MAX_BURST = 5  # physics steps run back to back when behind, between two input polls


class FleetError(UserError):
    """A configuration or environment problem a user can fix (bad key, port in use, ...)."""


@dataclass(frozen=True)
class FleetConfig:
    bind_address: str = "127.0.0.1"
    peer_address: str = "127.0.0.1"
    api_base_port: int = 14540
    gcs_port: int = 14550
    api_local_base: int | None = None
    """Vehicle k binds its API link to api_local_base + k (default api_base_port + 40; 0: any)."""
    gcs_local_base: int | None = None
    """Vehicle k binds its GCS link to gcs_local_base + k (default gcs_port + 4020; 0: any)."""
    gcs_link: bool = True
    signing_key: bytes | None = None
    tlog_dir: Path | None = None
    gps_noise_m: float = 0.3
    seed: int = 0
    count: int | None = None
    """Override the scenario's fleet.count (benchmarks)."""
    strict: bool = False
    """Raise on an error while handling a message instead of counting it (tests)."""

    @classmethod
    def from_scenario(cls, scenario: Scenario, **overrides: object) -> FleetConfig:
        net = scenario.network
        key = None
        if net.signing_key_hex:
            try:
                key = check_key(net.signing_key_hex)
            except SigningKeyError as exc:
                raise FleetError(f"network.signing_key_hex: {exc}") from exc
        base: dict[str, object] = {
            "bind_address": net.bind_address,
            "api_base_port": net.api_base_port,
            "gcs_port": net.gcs_port,
            "signing_key": key,
            "seed": scenario.run.seed,
            "gps_noise_m": scenario.fleet.gps_noise_m,
        }
        base.update(overrides)
        return cls(**base)  # type: ignore[arg-type]


def _is_loopback(addr: str) -> bool:
    try:
        return ipaddress.ip_address(addr).is_loopback
    except ValueError:
        return addr == "localhost"


@dataclass
class FleetStats:
    ticks: int = 0
    late_ticks: int = 0
    max_lag_s: float = 0.0
    slipped_s: float = 0.0
    """Simulated time the real-time loop let its clock slip (it could not keep up)."""
    messages_in: int = 0
    tick_wall_s: list[float] = field(default_factory=list)


class Fleet:
    def __init__(
        self,
        scenario: Scenario,
        config: FleetConfig | None = None,
        wall: Callable[[], float] = time.time,
        radio: FleetRadioConfig | None = None,
    ) -> None:
        cfg = config or FleetConfig.from_scenario(scenario)
        if not _is_loopback(cfg.bind_address) and cfg.signing_key is None:
            raise FleetError(
                f"binding to {cfg.bind_address} (not loopback) needs MAVLink signing: set "
                "network.signing_key_hex to 64 hex characters"
            )
        self.scenario = scenario
        self.config = cfg
        self.limits = VehicleLimits.from_config(scenario.fleet.limits)
        self.n = cfg.count if cfg.count is not None else scenario.fleet.count
        if not 1 <= self.n <= MAX_VEHICLES:
            raise FleetError(
                f"a MAVLink fleet has 1 to {MAX_VEHICLES} vehicles (system ids 1+k, 255 is the "
                f"GCS's), got {self.n}"
            )
        self.physics_step_s = 1.0 / scenario.time.physics_hz
        self.wind_sigma_m_sqrt_s = scenario.fleet.wind_sigma_m_sqrt_s
        self.time_s = 0.0
        self.stats = FleetStats()
        self._rng = np.random.default_rng([cfg.seed, 0x5171])
        start = self._start_positions(scenario)
        self.position_ned_m = np.zeros((self.n, 3))
        self.position_ned_m[:, :2] = start
        self.velocity_ned_m_s = np.zeros((self.n, 3))
        self.energy_wh = np.full(self.n, scenario.fleet.battery_wh)
        self.power_w = np.zeros(self.n)
        self._power_every = max(1, round(0.1 / self.physics_step_s))
        self._armed_count = 0
        self.tlogs: list[TlogWriter] = []
        self.endpoints: list[VehicleEndpoint] = []
        self.autopilots: list[Autopilot] = []
        self.radio: FleetRadio | None = None
        """The hosted sensor radios (None without `radio=`)."""
        epoch = wall()
        try:
            for k in range(self.n):
                self._add_vehicle(k, start[k], epoch, wall)
            if radio is not None:
                self._add_radio(radio)
        except LinkError as exc:
            self.close()
            raise FleetError(str(exc)) from exc
        except BaseException:
            self.close()
            raise

    def _start_positions(self, scenario: Scenario) -> np.ndarray:
        start = initial_positions(scenario, waypoints(scenario))
        if len(start) >= self.n:
            return np.asarray(start[: self.n], dtype=float)
        # more vehicles than the scenario places (benchmarks): a 5 m grid near the origin
        k = np.arange(self.n)
        cols = int(np.ceil(np.sqrt(self.n)))
        return np.stack([5.0 + 5.0 * (k // cols), 5.0 + 5.0 * (k % cols)], axis=1)

    def _add_vehicle(
        self, k: int, start_ne: np.ndarray, epoch: float, wall: Callable[[], float]
    ) -> None:
        cfg, sc = self.config, self.scenario
        sysid = 1 + k
        params = ParamStore(param_specs(sc, sysid, cfg.gps_noise_m))
        ap = Autopilot(
            sysid,
            sc.area.home,
            (float(start_ne[0]), float(start_ne[1])),
            params,
            sc.fleet.battery_wh,
        )
        tlog = None
        if cfg.tlog_dir is not None:
            tlog = TlogWriter(Path(cfg.tlog_dir) / f"vehicle_{sysid}.tlog", epoch)
            self.tlogs.append(tlog)
        api_local = (
            cfg.api_local_base
            if cfg.api_local_base is not None
            else (cfg.api_base_port + PX4_API_LOCAL_OFFSET)
        )
        # one verifier for both links: a signed frame accepted on one is a replay on the other
        verifier = None if cfg.signing_key is None else SignatureVerifier(cfg.signing_key, wall)
        links = [
            Link(
                "API",
                (cfg.bind_address, api_local + k if api_local else 0),
                (cfg.peer_address, cfg.api_base_port + k),
                sysid,
                COMPID,
                cfg.signing_key,
                tlog,
                wall,
                verifier=verifier,
            )
        ]
        if cfg.gcs_link:
            gcs_local = (
                cfg.gcs_local_base
                if cfg.gcs_local_base is not None
                else (cfg.gcs_port + PX4_GCS_LOCAL_OFFSET)
            )
            try:
                links.append(
                    Link(
                        "GCS",
                        (cfg.bind_address, gcs_local + k if gcs_local else 0),
                        (cfg.peer_address, cfg.gcs_port),
                        sysid,
                        COMPID,
                        cfg.signing_key,
                        tlog,
                        wall,
                        tlog_outgoing=False,
                        verifier=verifier,
                    )
                )
            except LinkError:
                links[0].close()
                raise
        rng = np.random.default_rng([cfg.seed, sysid])
        self.endpoints.append(
            VehicleEndpoint(ap, params, links, rng, uid=0x5171_0000 + sysid, strict=cfg.strict)
        )
        self.autopilots.append(ap)

    def _add_radio(self, config: FleetRadioConfig) -> None:
        if self.n != self.scenario.fleet.count:
            raise FleetError(
                f"the sensor radio needs the scenario's fleet ({self.scenario.fleet.count} "
                f"vehicles), this fleet has {self.n}"
            )
        try:
            self.radio = FleetRadio(self, config)
        except (RadioError, ValueError) as exc:
            raise FleetError(f"sensor radio: {exc}") from exc
        if config.start == "now":
            self.radio.start_episode()

    # ------------------------------------------------------------------ faults
    def set_link_fault(
        self,
        k: int,
        blackout_s: float | None = None,
        loss: float | None = None,
        links: tuple[str, ...] = ("API", "GCS"),
        seed: int | None = None,
    ) -> None:
        """Fault vehicle k's links (by name): a blackout of blackout_s simulated seconds from
        now, both directions, and/or a datagram loss probability (sitl.mavlink.link)."""
        if not 0 <= k < self.n:
            raise FleetError(f"vehicle index {k} is not in 0..{self.n - 1}")
        until = None if blackout_s is None else self.time_s + float(blackout_s)
        for i, link in enumerate(self.endpoints[k].links):
            if link.name in links:  # one loss stream per link
                link.fault(until, loss, None if seed is None else [seed, i])

    # ---------------------------------------------------------------- stepping
    @property
    def held(self) -> bool:
        """Lockstep radio: the current frame waits for beacons, so time must not move."""
        return self.radio is not None and self.radio.holding

    def poll(self) -> int:
        n = 0
        for ep in self.endpoints:
            n += ep.poll(self.time_s)
        self.stats.messages_in += n
        if self.radio is not None:
            n += self.radio.poll()
        return n

    def tick(self, poll: bool = True) -> bool:
        """One physics step: input (unless the caller polled), control, kinematics, telemetry,
        the radio. Returns False (and does nothing but read input) while a lockstep radio
        holds its frame for beacons."""
        if poll:
            self.poll()
        if self.held:
            return False
        aps = self.autopilots
        controls = [self._decide(k) for k in range(self.n)]
        flying = np.array([ap.in_air for ap in aps], dtype=bool)
        armed = np.array([ap.armed for ap in aps], dtype=bool)
        noise = None
        if self.wind_sigma_m_sqrt_s > 0:
            noise = self._rng.standard_normal((self.n, 3)) * flying[:, None]
        if self.n <= SCALAR_FLEET_MAX:
            pos, vel = self._kinematics_scalar(controls, noise)
        else:
            pos, vel = self._kinematics(controls, noise)
        below = pos[:, 2] > 0.0
        if below.any():
            pos[below, 2] = 0.0
            vel[below, 2] = np.minimum(vel[below, 2], 0.0)
        parked = ~armed & ~flying
        if parked.any():
            pos[parked] = self.position_ned_m[parked]
            vel[parked] = 0.0
        if self.stats.ticks % self._power_every == 0 or armed.sum() != self._armed_count:
            # the propulsion power changes slowly: evaluate it at ~10 Hz, integrate every tick
            speed = np.hypot(vel[:, 0], vel[:, 1])
            self.power_w = np.where(
                armed, propulsion_power_w(speed, self.scenario.fleet.propulsion), 0.0
            )
            self._armed_count = int(armed.sum())
        self.energy_wh = np.maximum(
            self.energy_wh - self.power_w * self.physics_step_s / 3600.0, 0.0
        )
        self.position_ned_m, self.velocity_ned_m_s = pos, vel
        self.time_s += self.physics_step_s
        self.stats.ticks += 1
        pl, vl = pos.tolist(), vel.tolist()
        el, pw = self.energy_wh.tolist(), self.power_w.tolist()
        t, dt = self.time_s, self.physics_step_s
        for k, ap in enumerate(aps):
            ap.observe(t, tuple(pl[k]), tuple(vl[k]), el[k], pw[k], dt)  # type: ignore[arg-type]
        for ep in self.endpoints:
            ep.tick(t)
        if self.radio is not None:
            self.radio.after_step()
        return True

    def _kinematics(
        self, controls: list[Control], noise: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The fleet's physics step, vectorised: each vehicle's control (per-axis tracking,
        target, feed-forward, horizontal speed cap, climb and descent caps) through the
        world model's P law, caps and `integrate`."""
        ctrl = np.fromiter(
            chain.from_iterable(controls), dtype=np.float64, count=self.n * CONTROL_COLUMNS
        ).reshape(self.n, CONTROL_COLUMNS)
        track, target = ctrl[:, CONTROL_TRACK], ctrl[:, CONTROL_TARGET]
        lim = self.limits
        aimed = np.where(track > 0.0, target, self.position_ned_m)
        v_cmd = position_command(self.position_ned_m, aimed, lim, ctrl[:, CONTROL_FEEDFORWARD])
        hcap = ctrl[:, CONTROL_MAX_HORIZONTAL]
        h = np.hypot(v_cmd[:, 0], v_cmd[:, 1])
        scale = np.where(h > hcap, hcap / np.maximum(h, 1e-12), 1.0)
        v_cmd[:, 0] *= scale
        v_cmd[:, 1] *= scale
        v_cmd[:, 2] = np.clip(
            v_cmd[:, 2], -ctrl[:, CONTROL_MAX_CLIMB], ctrl[:, CONTROL_MAX_DESCENT]
        )
        return integrate(
            self.position_ned_m,
            self.velocity_ned_m_s,
            v_cmd,
            self.physics_step_s,
            lim,
            self.wind_sigma_m_sqrt_s,
            noise,
        )

    def _kinematics_scalar(
        self, controls: list[Control], noise: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """`_kinematics` one vehicle at a time in plain floats (`integrate_one`): the same
        equations, without numpy's per-call overhead, for small fleets."""
        lim = self.limits
        kp = lim.kp_pos_per_s
        pl, vl = self.position_ned_m.tolist(), self.velocity_ned_m_s.tolist()
        nl = noise.tolist() if noise is not None else None
        pos_out, vel_out = [], []
        for k, c in enumerate(controls):
            n, e, d = pl[k]
            cmd_n = kp * ((c.target_north_m if c.track_north > 0.0 else n) - n)
            cmd_e = kp * ((c.target_east_m if c.track_east > 0.0 else e) - e)
            cmd_d = kp * ((c.target_down_m if c.track_down > 0.0 else d) - d)
            cmd_n += c.feedforward_north_m_s
            cmd_e += c.feedforward_east_m_s
            cmd_d += c.feedforward_down_m_s
            h, hcap = math.hypot(cmd_n, cmd_e), c.max_horizontal_speed_m_s
            if h > hcap:
                f = hcap / max(h, 1e-12)
                cmd_n *= f
                cmd_e *= f
            cmd_d = min(max(cmd_d, -c.max_climb_speed_m_s), c.max_descent_speed_m_s)
            p2, v2 = integrate_one(
                (n, e, d),
                (vl[k][0], vl[k][1], vl[k][2]),
                (cmd_n, cmd_e, cmd_d),
                self.physics_step_s,
                lim,
                self.wind_sigma_m_sqrt_s,
                None if nl is None else (nl[k][0], nl[k][1], nl[k][2]),
            )
            pos_out.append(p2)
            vel_out.append(v2)
        return np.array(pos_out, dtype=np.float64), np.array(vel_out, dtype=np.float64)

    def _decide(self, k: int) -> Control:
        """One vehicle's control target; an internal error makes it hold and report, never
        stops the fleet (strict mode re-raises)."""
        ap = self.autopilots[k]
        try:
            return ap.decide()
        except Exception as exc:
            ep = self.endpoints[k]
            ep.status.handler_errors += 1
            if self.config.strict:
                raise
            ap.mode = Px4Mode.AUTO_LOITER
            ap.hold_ned_m = ap.position_ned_m
            ap.text(f"Internal error ({type(exc).__name__}): holding", 2)
            ap.control = ap.safe_hold_control()
            return ap.control

    def run_for(self, sim_s: float, radio_wait_s: float = 0.0) -> float:
        """Lockstep: advance simulated time by sim_s (whole physics steps); returns the
        simulated seconds actually advanced.

        With a lockstep radio, time stops at a frame start until every UAV has beaconed: each
        time that happens run_for waits up to radio_wait_s wall seconds for the beacons
        (`await_radio`) and returns early if the frame is still held (`fleet.held`; the
        default 0 returns at once). Without a radio it never returns early."""
        t0 = self.time_s
        steps, done = max(1, round(sim_s / self.physics_step_s)), 0
        while done < steps:
            if self.tick():
                done += 1
            elif not self.await_radio(radio_wait_s):
                break
        return self.time_s - t0

    def await_radio(self, timeout_s: float) -> bool:
        """Lockstep: answer the vehicles and radios (time does not move) until the held radio
        frame resolves or timeout_s wall seconds pass; True when it is no longer held."""
        if not self.held:
            return True
        deadline = time.monotonic() + timeout_s
        sel = selectors.DefaultSelector()
        for ep in self.endpoints:
            for link in ep.links:
                sel.register(link.sock, selectors.EVENT_READ)
        assert self.radio is not None
        for sock in self.radio.endpoint.sockets:
            sel.register(sock, selectors.EVENT_READ)
        try:
            while self.held:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                if sel.select(timeout=min(left, 0.05)):
                    self.poll()
                elif self.radio is not None:
                    self.radio.endpoint.tick()  # heartbeats
        finally:
            sel.close()
        return not self.held

    def run_realtime(
        self,
        clock: Clock,
        should_stop: Callable[[], bool],
        max_wait_s: float = 0.05,
        on_tick: Callable[[Fleet], None] | None = None,
    ) -> None:
        """Tick at physics_hz on `clock`, answering packets as they arrive, until should_stop().

        `on_tick(fleet)` runs after every physics step (a mission driver can hand the vehicle
        state, `fleet.position_ned_m` / `fleet.velocity_ned_m_s` in the area's NED frame, to
        the world model there).
        A hosted radio must be a real-time one (`FleetRadioConfig(lockstep=False)`): its
        sockets are in the same selector, it is ticked every physics step.
        """
        radio = self.radio
        if radio is not None and radio.config.lockstep:
            raise FleetError(
                "run_realtime needs a real-time radio: FleetRadioConfig(lockstep=False)"
            )
        sel = selectors.DefaultSelector()
        for ep in self.endpoints:
            for link in ep.links:
                sel.register(link.sock, selectors.EVENT_READ, ep)
        if radio is not None:
            for sock in radio.endpoint.sockets:
                sel.register(sock, selectors.EVENT_READ, None)
        try:
            while not should_stop():
                due = self.time_s + self.physics_step_s
                delay = clock.wall_delay_until(due)
                if delay > 0:
                    self._poll_ready(sel.select(timeout=min(delay, max_wait_s)))
                    continue
                lag = clock.now() - due
                if lag > self.physics_step_s:
                    self.stats.late_ticks += 1
                    self.stats.max_lag_s = max(self.stats.max_lag_s, lag)
                if lag > MAX_CATCH_UP_S and hasattr(clock, "slip"):
                    clock.slip(lag)
                    self.stats.slipped_s += lag
                    lag = 0.0
                # behind by several steps (high speed-up): catch up in a burst, polling once
                burst = min(MAX_BURST, 1 + int(lag / self.physics_step_s)) if lag > 0 else 1
                self._poll_ready(sel.select(timeout=0))  # one syscall, not a recv per link
                for _ in range(burst):
                    self.tick(poll=False)
                    if on_tick is not None:
                        on_tick(self)
                if self.stats.ticks % 100 < burst:
                    for tl in self.tlogs:
                        tl.flush()
        finally:
            sel.close()

    def _poll_ready(self, ready: list[tuple[selectors.SelectorKey, int]]) -> None:
        radio = False
        for key, _ in ready:
            if key.data is None:
                radio = True
            else:
                self.stats.messages_in += key.data.poll(self.time_s)
        if radio and self.radio is not None:
            self.radio.poll()

    def close(self) -> None:
        """Close every link and the radios (the radio's records file is written here if
        configured), flush and close the tlogs."""
        try:
            if self.radio is not None:
                self.radio.close()
        finally:
            self._close_vehicles()

    def _close_vehicles(self) -> None:
        for ep in self.endpoints:
            for link in ep.links:
                link.close()
        for tl in self.tlogs:
            tl.close()
        self.tlogs = []
