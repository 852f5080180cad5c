"""The bridge tests' harness: an in-process SITL fleet on loopback, lockstep or real time.

Lockstep: the bridge runs on `SimClock`, whose `wait` steps the fleet, so bridge
timeouts are simulated seconds and every run is deterministic. Real time: the
fleet ticks in a thread against sitl.clock.ScaledClock, the bridge on
time.monotonic. Ports are ephemeral (bound to 0 or probed free), 127.0.0.1 only.
"""

from __future__ import annotations

import threading
from typing import Any

from autopilot_bridge.connection import Connection
from autopilot_bridge.vehicle import Vehicle
from scenarios import Scenario
from sitl.clock import ScaledClock
from sitl.fleet import Fleet, FleetConfig
from tests.harness.ports import free_udp_port
from tests.harness.sitl import make_scenario


class SimClock:
    """The bridge's clock in lockstep: now is the fleet's time, waiting steps the fleet."""

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet

    def now(self) -> float:
        return self.fleet.t

    def wait(self, seconds: float, fileno: int | None = None) -> None:
        self.fleet.run_for(max(seconds, self.fleet.dt))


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
        return self.ap.local(self.ap.pos)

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
