"""The sensor radio hosted by the SITL fleet: one process serves the vehicles and their radios.

`Fleet(scenario, config, radio=FleetRadioConfig(...))` opens one `RadioEndpoint`
(sitl/radio/, docs/radio.md) over the fleet's ground truth: its provider hands the
radio copies of `fleet.position_ned_m` / `fleet.velocity_ned_m_s` (area-frame NED), its
clock is the fleet's simulated time, and the fleet polls its sockets and ticks it every
physics step.

Episode start (`FleetRadioConfig.start`): `"airborne"` (default) starts it after the first
physics step at which every vehicle is in the air within `altitude_tolerance_m` of the
scenario's `fleet.altitude_m`; `"now"` when the fleet is created; `"manual"` only through
`FleetRadio.start_episode()`. The seed is `FleetRadioConfig.seed` (default: the
scenario's `run.seed`).

Lockstep (`FleetRadioConfig.lockstep`, for `Fleet.tick` / `Fleet.run_for`): while the radio
holds a frame (some UAV has not beaconed) the fleet's time does not move; `run_for`
returns early then (see `Fleet.run_for`, `Fleet.await_radio`). Real time
(`lockstep=False`, for `Fleet.run_realtime`): frames also resolve when the beacon window
closes, and time never waits.

The frame records (`FrameRecord`: frame, time_s, action, FrameResult, beaconed) are
written as JSON lines, atomically (`write_records` / `read_records`), so that a mission
orchestrator in another process can compute the metrics.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from scenarios.files import atomic_write
from sitl.model.arrays import FloatArray
from sitl.model.interface import Action
from sitl.model.world import FrameResult
from sitl.radio.endpoint import DEFAULT_BASE_PORT, RadioConfig, RadioEndpoint
from sitl.radio.frames import DEFAULT_WINDOW_FRACTION, FrameRecord, RadioStats

if TYPE_CHECKING:
    from sitl.fleet import Fleet

EpisodeStart = Literal["airborne", "offboard", "now", "manual"]
EPISODE_STARTS: tuple[EpisodeStart, ...] = ("airborne", "offboard", "now", "manual")
OFFBOARD_SETTLE_S = 2.0
"""'offboard' start: how long every vehicle must have been in OFFBOARD (simulated seconds),
so that the last companion to take control has seen it in a heartbeat (1 Hz) and is waiting
for the first scan."""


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

    def __init__(self, fleet: Fleet, config: FleetRadioConfig) -> None:
        self.fleet = fleet
        self.config = config
        self.clock = FleetTime(lambda: fleet.time_s, fleet.physics_step_s)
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
        self._offboard_since: float | None = None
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
        return [k for k in range(self.fleet.n) if k not in absent]

    def under_control(self) -> bool:
        """Airborne, and every vehicle in OFFBOARD for at least OFFBOARD_SETTLE_S (vehicles
        whose companion is gone do not count)."""
        from mavproto.px4_modes import Px4Mode

        aps = self.fleet.autopilots
        if not (self.airborne() and all(aps[k].mode is Px4Mode.OFFBOARD for k in self._present())):
            self._offboard_since = None
            return False
        if self._offboard_since is None:
            self._offboard_since = self.fleet.time_s
        return self.fleet.time_s - self._offboard_since >= OFFBOARD_SETTLE_S

    def airborne(self) -> bool:
        """Every vehicle in the air at (nearly) the mission altitude (vehicles whose companion
        is gone do not count)."""
        alt = self.fleet.scenario.fleet.altitude_m - self.config.altitude_tolerance_m
        present = self._present()
        if not present or not all(self.fleet.autopilots[k].in_air for k in present):
            return False
        return bool(np.all(-self.fleet.position_ned_m[present, 2] >= alt))

    def poll(self) -> int:
        return self.endpoint.poll()

    def set_absent(self, uav: int) -> None:
        """UAV `uav`'s companion is gone: lockstep frames stop waiting for its beacon."""
        self.endpoint.set_absent(uav)

    def after_step(self) -> None:
        """Every physics step: the automatic episode start, the radio's deadlines, the records
        when the episode ends."""
        if not self.started:
            start = self.config.start
            if (start == "airborne" and self.airborne()) or (
                start == "offboard" and self.under_control()
            ):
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


# ------------------------------------------------------------------ records
def record_to_dict(rec: FrameRecord) -> dict[str, Any]:
    """One frame record as JSON-able data, the batch dimension (1) dropped."""
    return {
        "frame": rec.frame,
        "time_s": rec.time_s,
        "beaconed": list(rec.beaconed),
        "action": {f.name: getattr(rec.action, f.name)[0].tolist() for f in fields(Action)},
        "result": {f.name: getattr(rec.result, f.name)[0].tolist() for f in fields(FrameResult)},
    }


def _array(value: Any) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype.kind in "iub":
        return a.astype(np.int64)[None]
    return a.astype(np.float64)[None]


def record_from_dict(data: dict[str, Any]) -> FrameRecord:
    """The inverse of record_to_dict (arrays shaped (1, ...) again, int64 / float64)."""
    act, res = data["action"], data["result"]
    return FrameRecord(
        frame=int(data["frame"]),
        time_s=float(data["time_s"]),
        action=Action(**{f.name: _array(act[f.name]) for f in fields(Action)}),
        result=FrameResult(**{f.name: _array(res[f.name]) for f in fields(FrameResult)}),
        beaconed=tuple(bool(b) for b in data["beaconed"]),
    )


def write_records(path: str | Path, records: list[FrameRecord]) -> None:
    """JSON lines, one frame record per line, written to a temp file and renamed into place
    (a reader never sees a partial file). Non-finite floats as Python's json writes them."""

    def write(fh: Any) -> None:
        for rec in records:
            fh.write(json.dumps(record_to_dict(rec)) + "\n")

    atomic_write(path, write)


def read_records(path: str | Path) -> list[FrameRecord]:
    with Path(path).open(encoding="utf-8") as fh:
        return [record_from_dict(json.loads(line)) for line in fh if line.strip()]
