"""The radio tests' harness: a fake fleet, an endpoint in a thread, the in-process reference."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from autopilot_bridge.knowledge import Knowledge
from autopilot_bridge.radio import RadioClient
from policies.runtime.loader import load_policy
from scenarios import Scenario, load_scenario
from sitl.clock import Clock, LockstepClock
from sitl.fleet import MAX_BURST
from sitl.fleet_radio import FleetRadio
from sitl.model.interface import Action, Observation
from sitl.model.world import FrameResult, World
from sitl.radio.endpoint import RadioConfig, RadioEndpoint
from tests.harness.paths import SCENARIO_DIR


def scenario(name: str, frames: int | None = None, sensors: int | None = None) -> Scenario:
    """A shipped scenario, shortened to `frames` and with `sensors` sensors if given."""
    sc = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    if sensors is not None:
        sc = sc.model_copy(update={"sensors": sc.sensors.model_copy(update={"count": sensors})})
    if frames is not None:
        sc = sc.model_copy(
            update={"time": sc.time.model_copy(update={"duration_s": frames * sc.time.dt_frame_s})}
        )
    return sc


class FakeFleet:
    """Vehicle states as a deterministic function of the frame: each UAV on its own circle
    across the area at altitude, the velocity tangent to it (what a SITL would hand over)."""

    def __init__(self, sc: Scenario, seed: int = 3) -> None:
        rng = np.random.default_rng(seed)
        n = sc.fleet.count
        size = np.asarray(sc.area.size_m, dtype=float)
        self.centre = rng.uniform(0.2, 0.8, (n, 2)) * size
        self.radius = rng.uniform(0.05, 0.2, n) * size.min()
        self.omega = rng.uniform(0.02, 0.1, n) * rng.choice([-1, 1], n)
        self.altitude = sc.fleet.altitude_m
        self.k = 0
        self.dt = sc.time.dt_frame_s

    def state(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        a = self.omega * k * self.dt
        n = len(a)
        pos = np.zeros((n, 3))
        pos[:, 0] = self.centre[:, 0] + self.radius * np.cos(a)
        pos[:, 1] = self.centre[:, 1] + self.radius * np.sin(a)
        pos[:, 2] = -self.altitude
        vel = np.zeros((n, 3))
        vel[:, 0] = -self.radius * self.omega * np.sin(a)
        vel[:, 1] = self.radius * self.omega * np.cos(a)
        return pos, vel

    def __call__(self) -> tuple[np.ndarray, np.ndarray]:
        return self.state(self.k)


class Recorded:
    """The states the radio was handed, replayed into the in-process reference."""

    def __init__(self, handed: list[tuple[np.ndarray, np.ndarray]]) -> None:
        self.handed = handed

    def state(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.handed[min(k, len(self.handed) - 1)]


@dataclass
class Run:
    results: list[FrameResult] = field(default_factory=list)
    observations: list[list[Observation]] = field(default_factory=list)
    actions: list[Action] = field(default_factory=list)


def reference_run(sc: Scenario, fleet: FakeFleet, policy_name: str, seed: int) -> Run:
    """In-process play without World.step: the same vehicle states, seed and policy."""
    w = World(sc)
    pol = load_policy(policy_name, sc)
    pol.reset([seed])
    w.reset([seed])
    pos, vel = fleet.state(0)
    w.set_vehicles(pos[None], vel[None])
    w.begin_frame(draw_fading=False)
    run = Run()
    for k in range(sc.frames):
        obs = w.observe()
        act = pol.act(obs)
        run.observations.append([obs.select((0, i)) for i in range(w.n_uav)])
        run.actions.append(act)
        run.results.append(w.play_frame(act))
        pos, vel = fleet.state(k + 1)
        w.set_vehicles(pos[None], vel[None])
        w.end_frame()
    return run


@contextmanager
def serving(
    sc: Scenario,
    provider: FakeFleet,
    clock: Clock | None = None,
    lockstep: bool = True,
    seed: int = 0,
    **cfg: object,
) -> Iterator[RadioEndpoint]:
    """A RadioEndpoint on ephemeral loopback ports, served by a background thread."""
    clock = clock if clock is not None else LockstepClock()
    ep = RadioEndpoint(
        sc,
        provider,
        clock,
        RadioConfig(base_port=0, lockstep=lockstep, strict=True, **cfg),  # type: ignore[arg-type]
    )
    ep.start_episode(seed)
    stop = threading.Event()
    th = threading.Thread(target=ep.serve, args=(stop.is_set,), daemon=True)
    th.start()
    try:
        yield ep
    finally:
        stop.set()
        th.join(5.0)
        ep.close()


def wait_until(cond: Callable[[], bool], timeout_s: float = 3.0) -> bool:
    """Poll cond (e.g. the endpoint thread has handled the last ACKs) for up to timeout_s."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def clients(ep: RadioEndpoint, timeout_s: float = 2.0) -> list[RadioClient]:
    return [
        RadioClient(f"udpout://{h}:{p}", sysid=1 + k, timeout_s=timeout_s)
        for k, (h, p) in enumerate(ep.addresses)
    ]


def knowledge_of(cs: list[RadioClient]) -> list[Knowledge]:
    out = []
    for c in cs:
        s = c.survey()
        assert s is not None, "no survey from the radio"
        out.append(Knowledge(s))
    return out


def assert_same(ref: Run, got: Run) -> None:
    assert len(ref.results) == len(got.results)
    for k, (a, b) in enumerate(zip(ref.results, got.results, strict=True)):
        for f in fields(FrameResult):
            np.testing.assert_array_equal(
                getattr(a, f.name), getattr(b, f.name), err_msg=f"frame {k}: {f.name}"
            )
    for k, (oa, ob) in enumerate(zip(ref.observations, got.observations, strict=True)):
        for i, (x, y) in enumerate(zip(oa, ob, strict=True)):
            for f in fields(x):
                u, v = np.asarray(getattr(x, f.name)), np.asarray(getattr(y, f.name))
                assert u.shape == v.shape, f"frame {k} UAV {i} {f.name}: {u.shape} vs {v.shape}"
                assert u.dtype == v.dtype, f"frame {k} UAV {i} {f.name}: {u.dtype} vs {v.dtype}"
                np.testing.assert_array_equal(u, v, err_msg=f"frame {k} UAV {i} {f.name}")


class TimedRadio(RadioClient):
    """A RadioClient that notes `now()` (e.g. the fleet's simulated time) right after each scan
    request and each frame's first beacon it sends: read after the send, never earlier than
    that time was when the datagram arrived."""

    def __init__(self, now: Callable[[], float], url: str, sysid: int, **kw: Any) -> None:
        super().__init__(url, sysid, **kw)
        self._now = now
        self.scan_sent: dict[int, list[float]] = {}
        """min_frame -> the time after each scan request for it."""
        self.beacon_sent: dict[int, float] = {}
        """frame -> the time after its first beacon."""

    def send(self, msg: Any) -> None:
        super().send(msg)
        t = self._now()
        kind = msg.get_type()
        if kind == "UASNET_RADIO_SCAN":
            self.scan_sent.setdefault(int(msg.frame_index), []).append(t)
        elif kind == "UASNET_BEACON":
            self.beacon_sent.setdefault(int(msg.frame_index), t)


def assert_real_time_frames_explained(fleet_radio: FleetRadio, uav: int, radio: TimedRadio) -> int:
    """A real-time fleet's radio frames as UAV `uav` (whose client is `radio`, on the fleet's
    time) lived them, checked against what the mechanism guarantees whatever the scheduler
    does: the fleet reads its sockets before every burst of at most MAX_BURST physics steps
    (sitl.fleet.run_realtime), so a datagram sent at fleet time s is handled before the
    fleet's time passes s + (MAX_BURST + 1) steps. Hence every beacon sent that long before its
    frame's beacon window closed was counted, and every frame the UAV did not beacon in (it
    skipped it) had gone, or nearly, when the UAV last asked for a scan of it or of an
    earlier frame (the radio answers with the newest frame). Returns how many
    beacons were sent that early."""
    records = fleet_radio.records
    t0 = fleet_radio.start_time_s
    assert t0 is not None, "the radio episode never started"
    dt = fleet_radio.fleet.scenario.time.dt_frame_s
    margin = (MAX_BURST + 1) * fleet_radio.fleet.physics_step_s
    window = fleet_radio.config.window_fraction * dt
    early = 0
    for r in records:
        f = r.frame
        sent = radio.beacon_sent.get(f)
        if sent is None:  # skipped: its last scan request for a frame <= f came too late
            asked = [t for m, ts in radio.scan_sent.items() if m <= f for t in ts]
            last = max(asked, default=-math.inf)
            assert last + margin > t0 + (f + 1) * dt, f"UAV {uav} skipped frame {f}, asked {last}"
            assert not r.beaconed[uav], f"UAV {uav} frame {f}: beaconed without a beacon"
        elif sent + margin <= t0 + f * dt + window:
            early += 1
            assert r.beaconed[uav], f"UAV {uav} frame {f}: beacon sent in time (t = {sent}), missed"
    return early
