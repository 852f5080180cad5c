"""The bridge tests' harness: an in-process SITL fleet on loopback, lockstep or real time, and
a whole lockstep mission in one process (`fly_lockstep`).

Lockstep: the bridge runs on `SimClock`, whose `wait` steps the fleet, so bridge
timeouts are simulated seconds and every run is deterministic. Real time: the
fleet ticks in a thread against sitl.clock.ScaledClock, the bridge on
time.monotonic. Ports are ephemeral (bound to 0 or probed free), 127.0.0.1 only.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from autopilot_bridge.connection import Connection
from autopilot_bridge.lockstep import LockstepClock
from autopilot_bridge.radio import RadioClient
from autopilot_bridge.runner import CompanionRunner, DecisionLog, RunnerOptions, RunReport
from autopilot_bridge.vehicle import Vehicle
from policies.runtime.loader import load_policy
from scenarios import Scenario
from sitl.clock import ScaledClock
from sitl.fleet import Fleet, FleetConfig
from sitl.fleet_radio import FleetRadioConfig
from sitl.lockstep import LockstepHub, bind_control
from sitl.radio.frames import FrameRecord
from tests.harness.ports import free_udp_block, free_udp_port
from tests.harness.sitl import make_scenario


class SimClock:
    """The bridge's clock in lockstep: now is the fleet's time, waiting steps the fleet."""

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet

    def now(self) -> float:
        return self.fleet.time_s

    def wait(self, seconds: float, fileno: int | None = None) -> None:
        self.fleet.run_for(max(seconds, self.fleet.physics_step_s))


class LockstepSim:
    """One lockstep vehicle whose API link sends to a bridge Connection bound to a free port."""

    def __init__(
        self, key: bytes | None = None, gps_noise_m: float = 0.3, scenario: Scenario | None = None
    ) -> None:
        self.port = free_udp_port()
        self.fleet = Fleet(
            scenario or make_scenario(),
            FleetConfig(
                api_base_port=self.port,
                api_local_base=0,
                gcs_link=False,
                signing_key=key,
                gps_noise_m=gps_noise_m,
            ),
        )
        self.clock = SimClock(self.fleet)
        self.ap = self.fleet.autopilots[0]
        self.api_link = self.fleet.endpoints[0].links[0]
        self.vehicles: list[Vehicle] = []
        self.connections: list[Connection] = []

    @property
    def url(self) -> str:
        return f"udpin://127.0.0.1:{self.port}"

    @property
    def vehicle_url(self) -> str:
        """udpout to the vehicle's own API port."""
        return f"udpout://127.0.0.1:{self.api_link.local[1]}"

    def truth_local(self) -> tuple[float, float, float]:
        return self.ap.local(self.ap.position_ned_m)

    def connect(self, url: str | None = None, timeout_s: float = 5.0, **kw: Any) -> Vehicle:
        v = Vehicle.connect(url or self.url, timeout_s, clock=self.clock, **kw)
        self.vehicles.append(v)
        return v

    def connection(self, url: str | None = None, **kw: Any) -> Connection:
        c = Connection(url or self.url, clock=self.clock, **kw)
        self.connections.append(c)
        return c

    def fly(self, v: Vehicle, altitude_m: float = 10.0) -> None:
        v.arm()
        v.takeoff(altitude_m)
        assert v.wait_until(
            lambda: (
                v.state.in_air and v.state.mode is not None and v.state.mode.name == "AUTO_LOITER"
            ),
            30.0,
        )
        v.conn.spin_for(0.5)

    def close(self) -> None:
        for v in self.vehicles:
            v.close()
        for c in self.connections:
            c.close()
        self.fleet.close()


class RealtimeSim:
    """A fleet ticking in its own thread in real time (x speedup)."""

    def __init__(self, speedup: float = 1.0, key: bytes | None = None) -> None:
        self.port = free_udp_port()
        self.fleet = Fleet(
            make_scenario(),
            FleetConfig(api_base_port=self.port, api_local_base=0, gcs_link=False, signing_key=key),
        )
        self.clock = ScaledClock(speedup)
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self.fleet.run_realtime, args=(self.clock, self._stop.is_set), daemon=True
        )
        self._thread.start()
        self.vehicles: list[Vehicle] = []

    @property
    def url(self) -> str:
        return f"udpin://127.0.0.1:{self.port}"

    def connect(self, timeout_s: float = 5.0, **kw: Any) -> Vehicle:
        v = Vehicle.connect(self.url, timeout_s, **kw)
        self.vehicles.append(v)
        return v

    def close(self) -> None:
        for v in self.vehicles:
            v.close()
        self._stop.set()
        self._thread.join(5.0)
        self.fleet.close()


@dataclass
class LockstepMission:
    """What an in-process lockstep mission left: per UAV the runner's report or its error, the
    radio's frame records, what each vehicle's API link streams LOCAL_POSITION_NED (32) at (us),
    and where each UAV's decision log is."""

    reports: dict[int, RunReport]
    errors: dict[int, Exception]
    records: list[FrameRecord]
    intervals: list[int]
    logs: dict[int, Path]

    def decisions(self, k: int) -> list[dict[str, Any]]:
        return [json.loads(x) for x in self.logs[k].read_text().splitlines()]


def fly_lockstep(
    sc: Scenario,
    policy: str,
    log_dir: Path,
    config: FleetConfig | None = None,
    radio: FleetRadioConfig | None = None,
    radio_sc: Scenario | None = None,
    join_s: float = 90.0,
    options: RunnerOptions | None = None,
    on_tick: Callable[[Fleet], None] | None = None,
) -> LockstepMission:
    """A lockstep mission in one process, as `uasnet mission run --lockstep` flies it in
    several: the fleet with its radios driven by a LockstepHub in a thread, one companion
    thread per UAV (CompanionRunner on the bridge's LockstepClock). `config` (default: the
    scenario's, on free ports) may say where; `radio` (default: lockstep, starting once every
    vehicle is in OFFBOARD) which episode; `radio_sc` gives the radio another scenario;
    `options` the companions' RunnerOptions (lockstep is set); `on_tick(fleet)` runs in the
    hub's thread after every physics step (fault injection at a simulated instant)."""
    n = sc.fleet.count
    base = free_udp_block(n)
    config = config or FleetConfig.from_scenario(sc)
    config = replace(config, api_base_port=base, api_local_base=0, gcs_link=False)
    radio = radio or FleetRadioConfig(base_port=0, lockstep=True, start="offboard")
    fleet = Fleet(radio_sc or sc, config, radio=radio)
    assert fleet.radio is not None
    control = bind_control("127.0.0.1", 0)
    hub = LockstepHub(fleet, control, expected=n)
    stop = threading.Event()
    hub_thread = threading.Thread(
        target=hub.serve, args=(stop.is_set,), kwargs={"on_tick": on_tick}, daemon=True
    )
    runner_options = replace(options or RunnerOptions(), lockstep=True)
    reports: dict[int, RunReport] = {}
    errors: dict[int, Exception] = {}
    logs = {k: log_dir / f"uav{k}.jsonl" for k in range(n)}

    def companion(k: int, radio_at: tuple[str, int]) -> None:
        clock = LockstepClock(control.getsockname(), k)
        client = RadioClient(f"udpout://{radio_at[0]}:{radio_at[1]}", sysid=1 + k, clock=clock)
        try:
            with Vehicle.connect(f"udpin://127.0.0.1:{base + k}", timeout_s=20, clock=clock) as v:
                runner = CompanionRunner(
                    sc, k, v, client, load_policy(policy, sc), clock, DecisionLog(logs[k]),
                    runner_options,
                )  # fmt: skip
                reports[k] = runner.run()
        except Exception as exc:  # reported by the caller
            errors[k] = exc
        finally:
            client.close()
            clock.close()

    hub_thread.start()
    workers = [
        threading.Thread(target=companion, args=(k, fleet.radio.addresses[k])) for k in range(n)
    ]
    try:
        for w in workers:
            w.start()
        for w in workers:
            w.join(timeout=join_s)
    finally:
        stop.set()
        hub_thread.join(timeout=10)
        records = list(fleet.radio.records)
        intervals = [ep.streams[id(ep.links[0])].interval_us(32) for ep in fleet.endpoints]
        control.close()
        fleet.close()
    return LockstepMission(reports, errors, records, intervals, logs)
