"""The companion runner: a policy closing the loop over MAVLink, as on a real companion computer.

Per frame: wait for the radio's scan of the frame (its channel measurements and the swarm's
shared state), build the Observation from telemetry and the sensors' last reports (the same
type the in-process World builds), ask the policy, beacon the chosen sensor, stream the
motion as velocity setpoints (waypoint-loop following at the chosen cruise speed, or the
chosen velocity, both through the world model's guidance laws), take the sensor's data,
ACK it, and log the decision. Before the first frame it arms, takes off and switches to
OFFBOARD; after the last it returns and lands (or holds).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from autopilot_bridge.clock import Clock, HookedClock, ScaledClock
from autopilot_bridge.connection import LinkState
from autopilot_bridge.errors import BridgeError, LinkLost
from autopilot_bridge.knowledge import Knowledge
from autopilot_bridge.offboard import OffboardSession, OffboardState
from autopilot_bridge.radio import BeaconArgs, RadioClient, ScanReport, Survey
from autopilot_bridge.vehicle import Vehicle
from policies.runtime.protocol import Policy
from scenarios.schema import Scenario
from sitl.model.arrays import FloatArray
from sitl.model.geodesy import geodetic_to_ned
from sitl.model.guidance import follow_waypoints, geofence
from sitl.model.interface import Action
from sitl.model.seeds import episode_seeds
from sitl.model.trajectories import waypoints
from sitl.model.vehicle import VehicleLimits

LOCAL_POSITION_NED = 32  # MAVLink message id
PHASE_CLIMBING = "taking off"
PHASE_AT_ALTITUDE = "at altitude, in OFFBOARD"
CLIMB_PROGRESS_M = 0.5
"""A take-off that gains this much height within takeoff_timeout_s is still under way."""


class RunnerError(BridgeError):
    """The runner cannot go on (radio silent, scenario mismatch, vehicle lost, ...)."""


@dataclass(frozen=True)
class RunnerOptions:
    rate_hz: float = 20.0
    """Setpoint stream rate (>= 10 Hz)."""
    control_hz: float = 10.0
    """How often the motion command is recomputed between frames (waypoint following)."""
    takeoff_timeout_s: float = 120.0
    """Longest wait for the take-off to climb CLIMB_PROGRESS_M more (clock seconds), and for
    frame 0 (which starts once every vehicle is airborne)."""
    frame_timeout_s: float = 10.0
    """Longest wait for the next frame's scan before giving up (clock seconds)."""
    land_at_end: bool = True
    """Return and land after the last frame (else: hold)."""
    link_recovery_s: float = 15.0
    """After a link loss, how long to wait for the vehicle's heartbeat before giving up (the
    vehicle's own failsafe holds, then returns and lands, meanwhile)."""
    lockstep: bool = False
    """The clock is a LockstepClock (autopilot_bridge.lockstep): no background thread; the
    motion command is recomputed at every physics step (the scenario's physics_hz, as the
    world model does at its sub-steps) from that step's LOCAL_POSITION_NED, requested at
    twice the physics rate so that every step sends one."""
    position_hz: float | None = 50.0
    """Ask the vehicle for LOCAL_POSITION_NED at this rate (SET_MESSAGE_INTERVAL; PX4's
    onboard default is 10 Hz; None: leave it). Lockstep: twice physics_hz."""
    run_seed: int | None = None
    """The run's seed (None: the scenario's run.seed). The policy draws its random numbers
    from this UAV's stream of the run's first episode, `policy_stream(episode_seeds(seed,
    1)[0], uav)` (sitl.model.seeds), exactly what `uasnet eval --episodes 1 --seed S` draws
    for this UAV."""
    phase_report: Callable[[str], None] | None = None
    """Told each phase of the flight as it starts (PHASE_* lines), e.g. to print progress."""
    fresh_state: bool = True
    """Real time: when a frame's scan arrives, decide on the next LOCAL_POSITION_NED (at
    most 2 / position_hz later) rather than on the last one, so the decision and its
    setpoint follow fresh telemetry."""


@dataclass
class RunReport:
    frames: int = 0
    """Frames this companion decided in."""
    missed: int = 0
    """Frames that had begun and gone before it could decide (real time only)."""
    deliveries: int = 0
    packets: int = 0
    link_losses: int = 0
    """Link losses recovered from (the vehicle came back and control was resumed)."""
    outcomes: dict[str, int] = field(default_factory=dict)
    ended: str = ""


class DecisionLog:
    """One JSON object per frame; written to `path.partial` and renamed on close, so a
    finished log is never half-written (a crashed run leaves the .partial to inspect)."""

    def __init__(self, path: str | Path | None) -> None:
        self.path = None if path is None else Path(path)
        self._fh: IO[str] | None = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.partial.open("w", encoding="utf-8")

    @property
    def partial(self) -> Path:
        assert self.path is not None
        return self.path.with_name(self.path.name + ".partial")

    def write(self, record: dict[str, object]) -> None:
        if self._fh is not None:
            self._fh.write(json.dumps(record, allow_nan=True) + "\n")
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None and self.path is not None:
            self._fh.close()
            self._fh = None
            os.replace(self.partial, self.path)


def check_survey(survey: Survey, scenario: Scenario, uav: int) -> None:
    """The radio and the companion must run the same scenario; name what differs."""
    wrong = []
    if len(survey.sensor_ne_m) != scenario.sensors.count:
        wrong.append(f"sensors: radio {len(survey.sensor_ne_m)}, scenario {scenario.sensors.count}")
    if survey.n_uav != scenario.fleet.count:
        wrong.append(f"UAVs: radio {survey.n_uav}, scenario {scenario.fleet.count}")
    if survey.uav_index != uav:
        wrong.append(f"UAV index: radio {survey.uav_index}, companion {uav}")
    if survey.aoi_problem != (scenario.problem.value == "aoi"):
        wrong.append(f"problem: radio {'aoi' if survey.aoi_problem else 'packet_loss'}, "
                     f"scenario {scenario.problem.value}")  # fmt: skip
    if abs(survey.dt_frame_s - scenario.time.dt_frame_s) > 1e-9:
        wrong.append(f"frame: radio {survey.dt_frame_s} s, scenario {scenario.time.dt_frame_s} s")
    if wrong:
        raise RunnerError(f"the radio and scenario {scenario.name!r} disagree: " + "; ".join(wrong))


class CompanionRunner:
    """Flies UAV `uav` of `scenario` with `policy` through `vehicle` and `radio`."""

    def __init__(
        self,
        scenario: Scenario,
        uav: int,
        vehicle: Vehicle,
        radio: RadioClient,
        policy: Policy,
        clock: Clock,
        log: DecisionLog | None = None,
        options: RunnerOptions | None = None,
    ) -> None:

        self.sc = scenario
        self.uav = uav
        self.vehicle = vehicle
        self.radio = radio
        self.policy = policy
        self.clock = clock
        self.log = log or DecisionLog(None)
        self.opt = options or RunnerOptions()
        run_seed = scenario.run.seed if self.opt.run_seed is None else self.opt.run_seed
        self.episode_seed = episode_seeds(run_seed, 1)[0]
        """The seed of this UAV's policy stream: policy_stream(episode_seed, uav)."""
        self.limits = VehicleLimits.from_config(scenario.fleet.limits)
        self.size = np.asarray(scenario.area.size_m, dtype=np.float64)
        loops = waypoints(scenario)
        self.loop = None if loops is None else loops[uav]
        n_wp = 0 if self.loop is None else len(self.loop)
        self.wp_index = np.asarray(1 % n_wp if n_wp else -1, dtype=np.int64)
        self.action: Action | None = None
        self.session: OffboardSession | None = None
        self.report = RunReport()
        self.control_hz = scenario.time.physics_hz if self.opt.lockstep else self.opt.control_hz
        self._motion_time: float | None = None
        if self.opt.lockstep:
            if not isinstance(clock, HookedClock):
                raise RunnerError("lockstep needs the LockstepClock (autopilot_bridge.lockstep)")
            clock.after_wake.append(self._read_telemetry)
            clock.before_wait.append(self._control_step)

    # ------------------------------------------------------------------ state
    def own_state(self) -> tuple[FloatArray, FloatArray]:
        """Position in the area's NED frame and velocity: LOCAL_POSITION_NED placed in the
        area frame through HOME_POSITION (home's geodetic position minus its local one), or
        GLOBAL_POSITION_INT about the area's home before both are known."""

        st = self.vehicle.state
        home = st.home
        area_home = self.sc.area.home
        vel = np.asarray(st.local_velocity if st.local_velocity is not None else (0.0, 0.0, 0.0))
        if st.local_position is not None and home is not None:
            h = geodetic_to_ned(home.lat_deg, home.lon_deg, home.alt_amsl_m, area_home)
            offset = np.asarray(h) - np.asarray(home.local)
            return np.asarray(st.local_position) + offset, vel
        if st.lat_deg is None or st.lon_deg is None or st.alt_amsl_m is None:
            raise RunnerError("no LOCAL_POSITION_NED or GLOBAL_POSITION_INT from the vehicle yet")
        return np.asarray(geodetic_to_ned(st.lat_deg, st.lon_deg, st.alt_amsl_m, area_home)), vel

    def motion_command(self, position_ned_m: FloatArray) -> tuple[float, float, float]:
        """The velocity setpoint (m/s, NED) for the current decision, by the world model's laws."""
        pos = position_ned_m

        lim = self.limits
        if self.action is None:
            cmd = np.zeros(2)
        elif self.loop is not None and self.sc.problem.value == "packet_loss":
            speed = float(np.clip(self.action.speed_m_s, lim.v_min_m_s, lim.v_max_m_s))
            accept = max(self.sc.fleet.trajectory.acceptance_radius_m, speed / self.control_hz)
            self.wp_index, cmd = follow_waypoints(
                self.loop, self.wp_index, pos[:2], np.asarray(speed), np.asarray(accept)
            )
        else:
            cmd = np.asarray(self.action.velocity_ne_m_s, dtype=np.float64).reshape(2)
        cmd = geofence(cmd, pos[:2], self.size, lim)
        vz = lim.kp_pos_per_s * (-self.sc.fleet.altitude_m - pos[2])
        vz = min(max(vz, -lim.v_up_max_m_s), lim.v_down_max_m_s)
        return float(cmd[0]), float(cmd[1]), float(vz)

    def _offboard(self) -> OffboardSession:
        if self.session is None:
            raise RunnerError(f"UAV {self.uav}: no offboard session (take_off first)")
        return self.session

    def refresh(self) -> None:
        """Recompute the motion command; raises OffboardError if the vehicle left OFFBOARD
        (a pilot or a failsafe took over) and handles a lost link (`recover`)."""
        self._send_motion()
        try:
            self._offboard().check()
        except LinkLost:
            self.recover()

    def _send_motion(self) -> None:
        pos, _ = self.own_state()
        self._motion_time = self.clock.now()
        self._offboard().set_velocity(*self.motion_command(pos))

    def _read_telemetry(self) -> None:
        """Lockstep, after every wake-up: take in what the vehicle sent."""
        self.vehicle.conn.spin_once()

    def _control_step(self) -> None:
        """Lockstep, before yielding: the setpoint of this instant, once per instant (the
        decision at a frame start sends its own first)."""
        s = self.session
        if s is None or s.state not in (OffboardState.STARTING, OffboardState.ACTIVE):
            return
        if self._motion_time != self.clock.now():
            self._send_motion()

    def recover(self) -> None:
        """The vehicle's heartbeat stopped: keep the stream going and wait for it. If it comes
        back still in OFFBOARD (PX4 resumes when the setpoints return within COM_FAIL_ACT_T)
        carry on; if its failsafe took over, switch back to OFFBOARD; if it does not come back
        within link_recovery_s, give up (its failsafe returns and lands it)."""
        s = self._offboard()
        back = self.vehicle.wait_until(
            lambda: s.state is not OffboardState.LINK_LOST, self.opt.link_recovery_s
        )
        if not back:
            raise RunnerError(
                f"UAV {self.uav}: the link to the vehicle did not come back within "
                f"{self.opt.link_recovery_s:g} s; its failsafe returns and lands it"
            )
        if s.state is OffboardState.FAILSAFE:
            s.start()  # take control back from the failsafe
        self.report.link_losses += 1

    # ------------------------------------------------------------------- flow
    def phase(self, name: str) -> None:
        if self.opt.phase_report is not None:
            self.opt.phase_report(name)

    def take_off(self) -> None:
        v = self.vehicle
        self.phase(PHASE_CLIMBING)
        v.arm()
        v.takeoff(self.sc.fleet.altitude_m)
        self.wait_for_altitude(self.sc.fleet.altitude_m)
        session = self.session = v.offboard(rate_hz=self.opt.rate_hz)
        session.set_velocity(0.0, 0.0, 0.0)
        if not self.opt.lockstep:
            session.start_background()
        self.switch_to_offboard(session)
        self.phase(PHASE_AT_ALTITUDE)

    def wait_for_altitude(self, altitude_m: float) -> None:
        """Wait until the vehicle is within 1.5 m of altitude_m. takeoff_timeout_s bounds a
        wait without progress (CLIMB_PROGRESS_M of height), not the whole climb: a SITL that
        runs behind its speed-up climbs more slowly on this clock, but it climbs."""
        st = self.vehicle.state

        def height_m() -> float:
            return st.relative_alt_m or 0.0

        def up_from(floor_m: float) -> Callable[[], bool]:
            return lambda: height_m() > target_m or height_m() >= floor_m + CLIMB_PROGRESS_M

        target_m = altitude_m - 1.5
        while height_m() <= target_m:
            if not self.vehicle.wait_until(up_from(height_m()), self.opt.takeoff_timeout_s):
                raise RunnerError(
                    f"UAV {self.uav} did not reach {altitude_m:g} m after takeoff: it climbed "
                    f"less than {CLIMB_PROGRESS_M:g} m in {self.opt.takeoff_timeout_s:g} s, at "
                    f"{height_m():.1f} m"
                )

    def switch_to_offboard(self, session: OffboardSession) -> None:
        """Switch the airborne vehicle to OFFBOARD. A link loss meanwhile is waited out as
        mid-mission (`recover`): the vehicle holds where its takeoff took it, and once its
        heartbeat is back within link_recovery_s the switch starts again (for as long as the
        link keeps coming back within takeoff_timeout_s)."""
        deadline = self.clock.now() + self.opt.takeoff_timeout_s
        conn = self.vehicle.conn
        while True:
            try:
                session.start()
                return
            except LinkLost:
                back = self.vehicle.wait_until(
                    lambda: conn.link_state() is LinkState.CONNECTED, self.opt.link_recovery_s
                )
                if not back:
                    raise RunnerError(
                        f"UAV {self.uav}: the link to the vehicle was lost while switching it "
                        f"to OFFBOARD after take-off and did not come back within "
                        f"{self.opt.link_recovery_s:g} s; the vehicle is left to its failsafe"
                    ) from None
                self.report.link_losses += 1
                if self.clock.now() > deadline:
                    raise RunnerError(
                        f"UAV {self.uav}: the link to the vehicle kept dropping while switching "
                        f"it to OFFBOARD after take-off ({self.report.link_losses} losses in "
                        f"more than {self.opt.takeoff_timeout_s:g} s); the vehicle is left to "
                        "its failsafe"
                    ) from None

    def wait_scan(self, frame: int) -> ScanReport:
        # frame 0 starts once every vehicle of the fleet is airborne: wait as for a takeoff
        limit = self.opt.takeoff_timeout_s if frame == 0 else self.opt.frame_timeout_s
        if self.opt.lockstep:  # the motion runs in the clock's hooks meanwhile
            scan = self.radio.scan(frame, timeout_s=limit)
            if scan is None:
                raise RunnerError(
                    f"UAV {self.uav}: no scan of frame {frame} from the radio within {limit:g} s"
                )
            return scan
        deadline = self.clock.now() + limit
        while True:
            scan = self.radio.scan(frame, timeout_s=1.0 / self.opt.control_hz)
            if scan is not None:
                return scan
            self.refresh()
            if self.clock.now() > deadline:
                raise RunnerError(
                    f"UAV {self.uav}: no scan of frame {frame} from the radio within {limit:g} s"
                )

    def await_fresh_position(self) -> None:
        """Real time: wait (briefly) for the position that follows the scan (fresh_state)."""
        if self.opt.lockstep or not self.opt.fresh_state or not self.opt.position_hz:
            return
        st = self.vehicle.state
        since = self.clock.now()
        self.vehicle.wait_until(
            lambda: st.local_time_s is not None and st.local_time_s >= since,
            2.0 / self.opt.position_hz,
        )

    def fly_frames(self, knowledge: Knowledge) -> None:
        frame = 0
        while frame < self.sc.frames:
            scan = self.wait_scan(frame)
            self.report.missed += scan.frame - frame
            self.await_fresh_position()
            pos, vel = self.own_state()
            wp = -1 if self.loop is None else int(self.wp_index)
            wp_ne = None if self.loop is None else self.loop[wp]
            obs = knowledge.observation(scan, pos, vel, wp, wp_ne)
            self.action = self.policy.act(obs)
            self.refresh()
            b = BeaconArgs.from_action(self.action)
            msg = self.radio.beacon(scan.frame, b.sensor, b.modulation, b.speed_m_s,
                                    b.velocity_ne_m_s)  # fmt: skip
            reply = self.radio.await_reply(scan.frame, msg)
            outcome = "no_reply" if reply is None else reply.status.outcome_name
            packets = 0
            if reply is not None and reply.data is not None:
                knowledge.on_data(reply.data, scan.time_s)
                self.radio.ack(reply.data)
                packets = reply.data.packets
                self.report.deliveries += 1
                self.report.packets += packets
            self.report.outcomes[outcome] = self.report.outcomes.get(outcome, 0) + 1
            self.report.frames += 1
            self.log.write({
                "frame": scan.frame, "time_s": scan.time_s, "uav": self.uav,
                "position_ned_m": pos.tolist(), "velocity_ned_m_s": vel.tolist(),
                "sensor": b.sensor, "modulation": b.modulation, "speed_m_s": b.speed_m_s,
                "velocity_ne_m_s": list(b.velocity_ne_m_s), "waypoint_index": wp,
                "outcome": outcome, "packets": packets,
                "policy_stream": {"episode_seed": self.episode_seed, "uav": self.uav},
            })  # fmt: skip
            frame = scan.frame + 1

    def warm_up(self, knowledge: Knowledge) -> None:
        """One decision on an empty frame before the flight: the first call may import and
        compile a lot, and must not make the first real frame miss its beacon window."""
        j = knowledge.n_sensor
        blank = ScanReport(
            0, 0.0, np.full(j, -np.inf), np.zeros(j, dtype=bool), np.full(j, -200.0),
            np.zeros(j), np.zeros(2), np.zeros(j),
        )  # fmt: skip
        self.policy.reset(self.episode_seed)
        self.policy.act(knowledge.observation(blank, np.zeros(3), np.zeros(3)))

    def finish(self) -> None:
        if self.session is None:
            return
        if self.opt.land_at_end:
            self.session.return_and_land()
        else:
            self.session.hold()

    def run(self) -> RunReport:
        survey = self.radio.survey()
        if survey is None:
            raise RunnerError(
                f"UAV {self.uav}: the sensor radio at {self.radio.peer} never answered"
            )
        check_survey(survey, self.sc, self.uav)
        knowledge = Knowledge(survey)
        self.warm_up(knowledge)
        self.policy.reset(self.episode_seed)
        position_hz = 2.0 * self.sc.time.physics_hz if self.opt.lockstep else self.opt.position_hz
        if position_hz is not None:
            out = self.vehicle.set_message_interval(LOCAL_POSITION_NED, position_hz)
            if not out.accepted and self.opt.lockstep:
                raise RunnerError(
                    f"UAV {self.uav}: the vehicle refused LOCAL_POSITION_NED at "
                    f"{position_hz:g} Hz, which lockstep control at the physics rate needs"
                )
        try:
            self.take_off()
            self.fly_frames(knowledge)
            self.finish()
            self.report.ended = "completed"
        finally:
            self.log.close()
        return self.report


def speedup_clock(speedup: float) -> Clock:
    if not math.isfinite(speedup) or speedup <= 0:
        raise RunnerError(f"speed-up must be a positive number, got {speedup}")
    return ScaledClock(speedup)
