"""The radio's frame engine: one shared World (batch 1), the frame clock, beacon collection and
resolution, ACK bookkeeping. No sockets here (sitl.radio.endpoint carries the messages).

Frame k starts at clock time start_s + k frame_s (start_s: when the episode started). At its start
the engine takes the vehicles' actual state from the provider, hands it to the
world (`set_vehicles` + `end_frame`, or `reset` + `set_vehicles` + `begin_frame` at
the episode start), so the frame's channels are drawn at the actual positions.
Beacons are collected until every UAV has beaconed (or said 'none'); in real-time
mode also until the beacon window closes at start_s + (k + window_fraction) frame_s, after
which the silent UAVs' frames are 'none'. Then all beacons are resolved together
with `World.play_frame` (collisions need them all at once).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mavproto.radio_dialect import MAX_TVR_UAVS, SENSOR_NONE
from scenarios.schema import Problem, Scenario
from sitl.model.arrays import FloatArray
from sitl.model.interface import NO_SENSOR, Action, Observation
from sitl.model.world import SUCCESS, FrameResult, World
from sitl.radio.messages import MessageBuilder

VehicleProvider = Callable[[], tuple[FloatArray, FloatArray]]
"""Returns the fleet's actual (position_ned_m (I, 3), velocity_ned_m_s (I, 3))."""
Message = Any

DEFAULT_WINDOW_FRACTION = 0.5
"""Real-time mode: the beacon window closes this fraction of a frame after the frame starts."""


@dataclass(frozen=True)
class Beacon:
    sensor: int
    """Sensor index or NO_SENSOR."""
    modulation: int
    speed_m_s: float
    velocity_ne_m_s: tuple[float, float]


@dataclass(frozen=True)
class FrameRecord:
    """One resolved frame: the action the beacons made and what the world made of it."""

    frame: int
    time_s: float
    action: Action
    """Shaped (1, I), as handed to World.play_frame."""
    result: FrameResult
    beaconed: tuple[bool, ...]


@dataclass
class RadioStats:
    frames: int = 0
    scans: int = 0
    beacons: int = 0
    duplicate_beacons: int = 0
    late_beacons: int = 0
    """Beacons for a frame other than the current one (or after the window closed)."""
    invalid_beacons: int = 0
    """Sensor id or modulation out of range, non-finite velocity: ignored."""
    missed_beacons: int = 0
    """UAV frames that were 'none' because the window closed without a beacon."""
    deliveries: int = 0
    acked: int = 0
    unacked: int = 0
    """Deliveries without an ACK by the end of the frame after them."""
    stray_acks: int = 0
    resends: int = 0


@dataclass
class _Frame:
    index: int
    obs: Observation
    beacons: dict[int, Beacon] = field(default_factory=dict)
    resolved: bool = False
    replies: dict[int, list[Message]] = field(default_factory=dict)


class FrameEngine:
    def __init__(
        self,
        scenario: Scenario,
        provider: VehicleProvider,
        builder: MessageBuilder,
        lockstep: bool = True,
        window_fraction: float = DEFAULT_WINDOW_FRACTION,
        on_frame: Callable[[FrameRecord], None] | None = None,
    ) -> None:
        if not 0.0 < window_fraction < 1.0:
            raise ValueError(f"beacon window fraction must be in (0, 1), got {window_fraction}")
        self.world = World(scenario)
        if self.world.n_uav > MAX_TVR_UAVS:
            raise ValueError(
                f"the radio's visit records cover at most {MAX_TVR_UAVS} UAVs, "
                f"the scenario has {self.world.n_uav}"
            )
        if self.world.n_sensor > min(builder.max_sensors(), SENSOR_NONE):
            raise ValueError(f"the radio dialect carries at most {builder.max_sensors()} sensors")
        self.scenario = scenario
        self.provider = provider
        self.builder = builder
        self.lockstep = lockstep
        self.window_fraction = window_fraction
        self.on_frame = on_frame
        self.frame_s = self.world.dt
        self.n_uav = self.world.n_uav
        self.stats = RadioStats()
        self.records: list[FrameRecord] = []
        self.start_s = 0.0
        self.current: _Frame | None = None
        self.absent: set[int] = set()
        """UAVs whose beacons no frame waits for (their companion is gone)."""
        self._deliveries: dict[tuple[int, int], int] = {}

    # ---------------------------------------------------------------- frames
    def start(self, seed: int, now: float) -> None:
        """Start an episode at clock time `now`: reset the world, vehicles from the provider."""
        w = self.world
        w.reset([seed])
        self._take_vehicles()
        w.begin_frame(draw_fading=False)
        self.start_s = now
        self.records = []
        self._deliveries = {}
        self._begin()

    def _take_vehicles(self) -> None:
        pos, vel = self.provider()
        I = self.n_uav
        self.world.set_vehicles(
            np.asarray(pos, dtype=np.float64).reshape(1, I, 3),
            np.asarray(vel, dtype=np.float64).reshape(1, I, 3),
        )

    def _begin(self) -> None:
        w = self.world
        self.current = None if w.done else _Frame(w.frame, w.observe())

    @property
    def done(self) -> bool:
        return self.world.batch > 0 and self.world.done

    @property
    def holding(self) -> bool:
        """Lockstep: the current frame waits for beacons; its driver must not move the clock
        past the frame boundary yet."""
        return self.lockstep and self.current is not None and not self.current.resolved

    def frame_start(self, k: int) -> float:
        return self.start_s + k * self.frame_s

    def next_deadline(self) -> float | None:
        """Clock time of the next thing the engine will do on its own."""
        f = self.current
        if f is None:
            return None
        if not f.resolved:  # lockstep: nothing happens until the beacons are in
            if self.lockstep:
                return None
            return self.frame_start(f.index) + self.window_fraction * self.frame_s
        return self.frame_start(f.index + 1)

    def advance(self, now: float) -> list[tuple[int, Message]]:
        """Whatever is due at `now`: close the beacon window, resolve, begin next frames.
        Returns the (uav, message) pairs to send."""
        out: list[tuple[int, Message]] = []
        while (f := self.current) is not None:
            k = f.index
            if not f.resolved:
                window_closed = now >= self.frame_start(k) + self.window_fraction * self.frame_s
                heard = len(f.beacons) + len(self.absent - f.beacons.keys())
                if heard >= self.n_uav or (not self.lockstep and window_closed):
                    out += self._resolve(f)
                else:
                    break
            if now < self.frame_start(k + 1):
                break
            self._expire_acks(k)
            self._take_vehicles()
            self.world.end_frame()
            self._begin()
        return out

    # --------------------------------------------------------------- beacons
    def scan(self, uav: int, min_frame: int) -> list[Message]:
        f = self.current
        if f is None or f.index < min_frame:
            return []
        self.stats.scans += 1
        return self.builder.scan_reply(f.index, f.obs.select((0, uav)))

    def beacon(self, uav: int, frame: int, b: Beacon) -> tuple[str, list[Message]]:
        """Take one beacon: returns what it was ('accepted', 'duplicate', 'resend', 'late',
        'invalid') and the messages to send at once (a resolved frame's result again).
        Resolution itself happens in `advance`."""
        f = self.current
        if f is None or frame != f.index:
            self.stats.late_beacons += 1
            return "late", []
        if f.resolved:  # a retransmit (its result was lost) or too late: send the result again
            if uav not in f.beacons:
                self.stats.late_beacons += 1
            self.stats.resends += 1
            return "resend", list(f.replies.get(uav, []))
        if uav in f.beacons:
            self.stats.duplicate_beacons += 1
            return "duplicate", []
        if not self._valid(b):
            self.stats.invalid_beacons += 1
            return "invalid", []
        f.beacons[uav] = b
        self.stats.beacons += 1
        return "accepted", []

    def _valid(self, b: Beacon) -> bool:
        w = self.world
        if not (b.sensor == NO_SENSOR or 0 <= b.sensor < w.n_sensor):
            return False
        if self.scenario.problem is Problem.AOI:
            return all(math.isfinite(v) for v in b.velocity_ne_m_s)
        return 1 <= b.modulation <= self.scenario.channel.max_modulation

    def set_absent(self, uav: int) -> None:
        if not 0 <= uav < self.n_uav:
            raise ValueError(f"UAV index {uav} is not in [0, {self.n_uav})")
        self.absent.add(uav)

    def force_resolve(self, now: float) -> list[tuple[int, Message]]:
        """Resolve the current frame now, the silent UAVs' frames 'none' (a driver that gives up
        waiting in lockstep)."""
        f = self.current
        if f is None or f.resolved:
            return []
        return self._resolve(f) + self.advance(now)

    def _action(self, f: _Frame) -> Action:
        I = self.n_uav
        sensor = np.full(I, NO_SENSOR, dtype=np.int64)
        phi = np.ones(I, dtype=np.int64)
        speed = np.zeros(I)
        vel = np.array(self.world.last_velocity_cmd[0], dtype=np.float64)  # silent: no news
        for i, b in f.beacons.items():
            sensor[i], phi[i], speed[i] = b.sensor, b.modulation, b.speed_m_s
            vel[i] = b.velocity_ne_m_s
        if self.scenario.problem is Problem.AOI:
            phi[:] = self.scenario.aoi_modulation
        else:
            vel[:] = 0.0
        return Action(sensor=sensor[None], modulation=phi[None], speed_m_s=speed[None],
                      velocity_ne_m_s=vel[None])  # fmt: skip

    def _resolve(self, f: _Frame) -> list[tuple[int, Message]]:
        w = self.world
        action = self._action(f)
        t = w.time_s
        result = w.play_frame(action)
        f.resolved = True
        beaconed = tuple(i in f.beacons for i in range(self.n_uav))
        self.stats.frames += 1
        self.stats.missed_beacons += beaconed.count(False)
        out: list[tuple[int, Message]] = []
        for i in range(self.n_uav):
            j = int(action.sensor[0, i])
            outcome, n = int(result.outcome[0, i]), int(result.packets[0, i])
            msgs = []
            if outcome == SUCCESS:
                msgs.append(
                    self.builder.sensor_data(
                        f.index,
                        j,
                        n,
                        w.rep_battery[0, i, j],
                        w.rep_queue[0, i, j],
                        float(w.t_gen[0, j]),
                        w.rep_tvr[0, i, j],
                        self.frame_s,
                    )
                )
                self._deliveries[(f.index, i)] = j
                self.stats.deliveries += 1
            msgs.append(self.builder.tx_status(f.index, j, outcome, n, beaconed[i]))
            f.replies[i] = msgs
            out += [(i, m) for m in msgs]
        record = FrameRecord(f.index, t, action, result, beaconed)
        self.records.append(record)
        if self.on_frame is not None:
            self.on_frame(record)
        return out

    # ------------------------------------------------------------------ acks
    def ack(self, uav: int, frame: int, sensor: int) -> None:
        if self._deliveries.get((frame, uav)) == sensor:
            del self._deliveries[(frame, uav)]
            self.stats.acked += 1
        else:
            self.stats.stray_acks += 1

    def _expire_acks(self, ending: int) -> None:
        """At the end of frame `ending`, deliveries of earlier frames are given up on."""
        old = [key for key in self._deliveries if key[0] < ending]
        for key in old:
            del self._deliveries[key]
        self.stats.unacked += len(old)

    def flush_acks(self) -> None:
        """Count every delivery still waiting for its ACK as unACKed (end of the mission)."""
        self.stats.unacked += len(self._deliveries)
        self._deliveries = {}
