"""The sensor radio on its own, for vehicles it does not simulate: PX4 SITL, or our SITL run
without `--radio`. `uasnet radio serve SCENARIO --vehicles URL`.

The radio (sitl.radio.endpoint, the same frames and channel as everywhere) needs the
vehicles' positions; here they come from the vehicles' own MAVLink telemetry: every
GLOBAL_POSITION_INT of system first_sysid + k (default 1 + k) is UAV k's position (about
the scenario's area.home, which must be the vehicles' home, e.g. PX4_HOME_LAT / LON /
ALT) and velocity,
extrapolated along that velocity to the moment the radio asks. The radio runs in real
time x `speedup` (the vehicles' simulator's), with beacon windows as in a real-time
mission. Its episode starts once every UAV is airborne at fleet.altitude_m
("airborne"), also in OFFBOARD for 2 s ("offboard", from the heartbeat's PX4 custom
mode), or at once ("now", as soon as every UAV has reported a position).
"""

from __future__ import annotations

import selectors
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil

from scenarios.schema import Scenario
from sitl.clock import ScaledClock
from sitl.episode_start import OFFBOARD_SETTLE_S
from sitl.model.arrays import FloatArray
from sitl.model.geodesy import geodetic_to_ned
from sitl.radio.endpoint import RadioConfig, RadioEndpoint
from sitl.records import write_records

PX4_MAIN_MODE_OFFBOARD = 6
MAX_READS = 512
MAX_EXTRAPOLATION_S = 1.0
"""Beyond this age a position is held, not extrapolated (the vehicle's telemetry stopped)."""


@dataclass
class VehicleView:
    """What the radio knows of one vehicle from its telemetry."""

    position_ned_m: FloatArray = field(default_factory=lambda: np.zeros(3))
    velocity_ned_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))
    time_s: float | None = None
    """Radio clock time of the last GLOBAL_POSITION_INT (None: none yet)."""
    offboard: bool = False
    in_air: bool = False


class TelemetryPositions:
    """UAV positions from MAVLink telemetry: one or more links (pymavlink URLs such as
    udpin:0.0.0.0:14550), messages of system first_sysid + k are UAV k's."""

    def __init__(
        self,
        scenario: Scenario,
        urls: list[str],
        now: Callable[[], float],
        first_sysid: int = 1,
    ) -> None:
        if not 1 <= first_sysid <= 255 - scenario.fleet.count:
            raise ValueError(
                f"first system id {first_sysid}: the {scenario.fleet.count} vehicles need ids "
                "in 1..254"
            )
        self.first_sysid = first_sysid
        self.scenario = scenario
        self.n = scenario.fleet.count
        self.views = [VehicleView() for _ in range(self.n)]
        self._now = now
        self.links: list[Any] = []
        try:
            for url in urls:
                self.links.append(
                    mavutil.mavlink_connection(
                        url, source_system=255, source_component=158, dialect="common"
                    )
                )
        except Exception:
            self.close()
            raise
        self.messages = 0

    def filenos(self) -> list[int]:
        return [int(link.fd) for link in self.links if getattr(link, "fd", None) is not None]

    def poll(self) -> int:
        n = 0
        for link in self.links:
            for _ in range(MAX_READS):
                try:
                    msg = link.recv_msg()
                except (OSError, ValueError):
                    break
                if msg is None:
                    break
                n += 1
                self._take(msg)
        self.messages += n
        return n

    def _take(self, msg: Any) -> None:
        k = msg.get_srcSystem() - self.first_sysid
        if not 0 <= k < self.n or msg.get_srcComponent() != 1:
            return
        view = self.views[k]
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT":
            home = self.scenario.area.home
            n, e, d = geodetic_to_ned(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, home)
            view.position_ned_m = np.array([n, e, d])
            view.velocity_ned_m_s = np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64) / 100.0
            view.time_s = self._now()
        elif kind == "HEARTBEAT" and msg.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
            main = (int(msg.custom_mode) >> 16) & 0xFF
            view.offboard = main == PX4_MAIN_MODE_OFFBOARD
        elif kind == "EXTENDED_SYS_STATE":
            view.in_air = int(msg.landed_state) == mavutil.mavlink.MAV_LANDED_STATE_IN_AIR

    @property
    def all_seen(self) -> bool:
        return all(v.time_s is not None for v in self.views)

    def provider(self) -> tuple[FloatArray, FloatArray]:
        """(I, 3) positions (extrapolated to now) and velocities, area NED."""
        now = self._now()
        pos = np.zeros((self.n, 3))
        vel = np.zeros((self.n, 3))
        for k, v in enumerate(self.views):
            age = 0.0 if v.time_s is None else min(max(now - v.time_s, 0.0), MAX_EXTRAPOLATION_S)
            pos[k] = v.position_ned_m + v.velocity_ned_m_s * age
            vel[k] = v.velocity_ned_m_s
        return pos, vel

    def close(self) -> None:
        for link in self.links:
            try:
                link.close()
            except OSError:
                pass
        self.links = []


class StandaloneRadio:
    """A RadioEndpoint fed by TelemetryPositions, in real time x speedup."""

    def __init__(
        self,
        scenario: Scenario,
        vehicle_urls: list[str],
        speedup: float = 1.0,
        base_port: int = 24600,
        start: str = "airborne",
        seed: int | None = None,
        records_path: Path | None = None,
        altitude_tolerance_m: float = 1.0,
        first_sysid: int = 1,
    ) -> None:
        if start not in ("airborne", "offboard", "now"):
            raise ValueError(f"radio start must be airborne, offboard or now, got {start!r}")
        self.scenario = scenario
        self.clock = ScaledClock(speedup)
        self.vehicles = TelemetryPositions(scenario, vehicle_urls, self.clock.now, first_sysid)
        try:
            self.endpoint = RadioEndpoint(
                scenario,
                self.vehicles.provider,
                self.clock,
                RadioConfig(base_port=base_port, lockstep=False),
            )
        except BaseException:
            self.vehicles.close()
            raise
        self.start = start
        self.seed = int(scenario.run.seed if seed is None else seed)
        self.records_path = records_path
        self.altitude_tolerance_m = altitude_tolerance_m
        self.started = False
        self._offboard_since: float | None = None
        self._written = False

    def _ready(self) -> bool:
        v = self.vehicles
        if not v.all_seen:
            return False
        if self.start == "now":
            return True
        alt = self.scenario.fleet.altitude_m - self.altitude_tolerance_m
        pos, _ = v.provider()
        airborne = all(view.in_air for view in v.views) and bool(np.all(-pos[:, 2] >= alt))
        if self.start == "airborne" or not airborne:
            self._offboard_since = None
            return airborne
        if not all(view.offboard for view in v.views):
            self._offboard_since = None
            return False
        now = self.clock.now()
        if self._offboard_since is None:
            self._offboard_since = now
        return now - self._offboard_since >= OFFBOARD_SETTLE_S

    def step(self) -> None:
        """Read the vehicles and the companions, start the episode when due, meet deadlines."""
        self.vehicles.poll()
        if not self.started and self._ready():
            self.started = True
            self.endpoint.start_episode(self.seed)
        self.endpoint.poll()
        if self.endpoint.done and not self._written and self.records_path is not None:
            self._written = True
            write_records(self.records_path, self.endpoint.records)

    def serve(self, should_stop: Callable[[], bool], max_wait_s: float = 0.002) -> None:
        sel = selectors.DefaultSelector()
        for s in self.endpoint.sockets:
            sel.register(s, selectors.EVENT_READ)
        for fd in self.vehicles.filenos():
            sel.register(fd, selectors.EVENT_READ)
        try:
            while not should_stop():
                sel.select(timeout=max_wait_s)
                self.step()
        finally:
            sel.close()

    def close(self) -> None:
        try:
            self.endpoint.close()
            if self.records_path is not None:
                write_records(self.records_path, self.endpoint.records)
        finally:
            self.vehicles.close()


def pymavlink_url(url: str) -> str:
    """udpin://HOST:PORT / udpout://HOST:PORT / udp:// (= udpin) -> pymavlink's form."""
    for scheme, kind in (("udpin://", "udpin"), ("udp://", "udpin"), ("udpout://", "udpout")):
        if url.startswith(scheme):
            host, sep, port = url[len(scheme) :].rpartition(":")
            if sep and host and port.isdigit() and 0 <= int(port) <= 65535:
                return f"{kind}:{host}:{port}"
    raise ValueError(
        f"vehicle link {url!r}: expected udpin://HOST:PORT or udpout://HOST:PORT "
        "(e.g. udpin://0.0.0.0:14550, where PX4 SITL sends every vehicle's GCS link)"
    )
