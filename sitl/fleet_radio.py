"""The sensor radio hosted by the SITL fleet: one process serves the vehicles and their radios.

`Fleet(scenario, config, radio=FleetRadioConfig(...))` opens one `RadioEndpoint`
(sitl/radio/, docs/radio.md) over the fleet's ground truth: its provider hands the
radio copies of `fleet.position_ned_m` / `fleet.velocity_ned_m_s` (area-frame NED), its
clock is the fleet's simulated time, and the fleet polls its sockets and ticks it every
physics step. The radio reads its fleet through `RadioHost`, never `sitl.fleet` itself.

Episode start (`FleetRadioConfig.start`, sitl.episode_start): `"airborne"` (default) once
every vehicle is in the air within `altitude_tolerance_m` of the scenario's
`fleet.altitude_m`, `"offboard"` also in OFFBOARD; `"now"` when the fleet is created;
`"manual"` only through `FleetRadio.start_episode()`. The seed is `FleetRadioConfig.seed`
(default: the scenario's `run.seed`).

Lockstep (`FleetRadioConfig.lockstep`, for `Fleet.tick` / `Fleet.run_for`): while the radio
holds a frame (some UAV has not beaconed) the fleet's time does not move; `run_for`
returns early then (see `Fleet.run_for`, `Fleet.await_radio`). Real time
(`lockstep=False`, for `Fleet.run_realtime`): frames also resolve when the beacon window
closes, and time never waits.

The frame records are written as JSON lines (sitl.records) when the episode ends and at
close, if `FleetRadioConfig.records_path` is set.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from scenarios.schema import Scenario
from sitl.episode_start import EPISODE_STARTS, EpisodeStart, EpisodeStartRule, FleetView
from sitl.model.arrays import FloatArray
from sitl.radio.endpoint import DEFAULT_BASE_PORT, RadioConfig, RadioEndpoint
from sitl.radio.frames import DEFAULT_WINDOW_FRACTION, FrameRecord, RadioStats
from sitl.records import write_records


class RadioHost(FleetView, Protocol):
    """What the hosted radio reads of its fleet (a `Fleet`): the episode-start view, plus
    the scenario, the physics step and the velocities."""

    @property
    def scenario(self) -> Scenario: ...

    @property
    def physics_step_s(self) -> float: ...

    @property
    def velocity_ned_m_s(self) -> FloatArray:
        """(vehicles, 3), the area's NED frame."""
        ...


@dataclass(frozen=True)
class FleetRadioConfig:
    base_port: int = DEFAULT_BASE_PORT
    """Radio k binds base_port + k (0: ephemeral ports, see `FleetRadio.addresses`)."""
    bind_address: str = "127.0.0.1"
    lockstep: bool = True
    """Lockstep: time waits for every UAV's beacon (tick/run_for). False for run_realtime."""
    start: EpisodeStart = "airborne"
    seed: int | None = None
    """The episode's seed (None: the scenario's run.seed)."""
    altitude_tolerance_m: float = 1.0
    """'airborne': every vehicle at least fleet.altitude_m - this above home."""
    window_fraction: float = DEFAULT_WINDOW_FRACTION
    records_path: Path | None = None
    """If set, the frame records are written here when the episode ends and at close."""
    strict: bool = False
    """Raise on an error while handling a radio message (tests)."""

    def __post_init__(self) -> None:
        if self.start not in EPISODE_STARTS:
            raise ValueError(f"radio episode start must be one of {EPISODE_STARTS}")


class FleetTime:
    """The radio's Clock: the fleet's simulated time, read half a physics step ahead once the
    episode runs, so that a frame boundary falls on the physics step nearest to it (the
    fleet's time is a floating-point sum of steps: exactly dt_frame * physics_hz steps per
    frame). Never asks to wait (the fleet ticks the radio every step)."""

    def __init__(self, now: Callable[[], float], step_s: float) -> None:
        self._now = now
        self._lead = 0.0
        self._step = step_s

    def running(self) -> None:
        self._lead = 0.5 * self._step

    def now(self) -> float:
        return self._now() + self._lead

    def wall_delay_until(self, sim_t: float) -> float:
        return 0.0


class FleetRadio:
    """The fleet's radio endpoint and its episode (created by Fleet; drive it through Fleet)."""

    def __init__(self, fleet: RadioHost, config: FleetRadioConfig) -> None:
        self.fleet = fleet
        self.config = config
        self.clock = FleetTime(lambda: fleet.time_s, fleet.physics_step_s)
        self.start_rule = EpisodeStartRule(
            fleet, config.start, fleet.scenario.fleet.altitude_m - config.altitude_tolerance_m
        )
        self.endpoint = RadioEndpoint(
            fleet.scenario,
            self.provider,
            self.clock,
            RadioConfig(
                bind_address=config.bind_address,
                base_port=config.base_port,
                lockstep=config.lockstep,
                window_fraction=config.window_fraction,
                strict=config.strict,
            ),
        )
        self.started = False
        self.start_time_s: float | None = None
        """The fleet's time when the episode started."""
        self._written_done = False
        self.closed = False

    # ------------------------------------------------------------- public
    def provider(self) -> tuple[FloatArray, FloatArray]:
        """The fleet's ground truth (area-frame NED), copied."""
        return self.fleet.position_ned_m.copy(), self.fleet.velocity_ned_m_s.copy()

    @property
    def seed(self) -> int:
        s = self.config.seed
        return int(self.fleet.scenario.run.seed if s is None else s)

    @property
    def addresses(self) -> list[tuple[str, int]]:
        return self.endpoint.addresses

    @property
    def holding(self) -> bool:
        """Lockstep: the current frame waits for beacons (the fleet's time does not move)."""
        return self.endpoint.holding

    @property
    def done(self) -> bool:
        return self.endpoint.done

    @property
    def frame(self) -> int:
        return self.endpoint.frame

    @property
    def records(self) -> list[FrameRecord]:
        return self.endpoint.records

    @property
    def stats(self) -> RadioStats:
        """The protocol counters (beacons, missed beacons, deliveries, ACKs, ...)."""
        return self.endpoint.stats

    def start_episode(self, seed: int | None = None) -> None:
        """Start the episode now (frame 0 at the vehicles' current state)."""
        if self.started:
            raise RuntimeError("the radio episode has already started")
        self.started = True
        self.start_time_s = self.fleet.time_s
        self.endpoint.start_episode(self.seed if seed is None else int(seed))
        self.clock.running()

    def _present(self) -> list[int]:
        """The UAVs that still have a companion (all of them unless some were set absent)."""
        absent = self.endpoint.engine.absent
        return [k for k in range(len(self.fleet.autopilots)) if k not in absent]

    def poll(self) -> int:
        return self.endpoint.poll()

    def set_absent(self, uav: int) -> None:
        """UAV `uav`'s companion is gone: lockstep frames stop waiting for its beacon."""
        self.endpoint.set_absent(uav)

    def after_step(self) -> None:
        """Every physics step: the automatic episode start, the radio's deadlines, the records
        when the episode ends."""
        if not self.started and self.start_rule.due(self._present()):
            self.start_episode()
        self.endpoint.tick()
        if self.done and not self._written_done and self.config.records_path is not None:
            self._written_done = True
            self.write_records(self.config.records_path)

    def write_records(self, path: str | Path) -> None:
        write_records(path, self.records)

    def close(self) -> None:
        """Close the sockets (idempotent; the records stay readable); write the records file
        if configured."""
        if self.closed:
            return
        self.closed = True
        self.endpoint.close()
        if self.config.records_path is not None:
            self.write_records(self.config.records_path)
