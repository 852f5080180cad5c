"""The SITL tests' harness: a lockstep fleet on loopback with a real pymavlink GCS (`Sim`), a
fleet ticking in real time for real clients (`RealtimeFleet`), mission-protocol helpers."""

from __future__ import annotations

import math
import struct
import threading
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from scenarios import Scenario, scenario_from_dict
from sitl.clock import ScaledClock
from sitl.fleet import Fleet, FleetConfig
from sitl.model.geodesy import ned_to_geodetic
from tests.harness.ports import free_udp_block, free_udp_port

M = mav


def make_scenario(count: int = 1, wind: float = 0.0, **fleet: Any) -> Scenario:
    """A 1 km AoI area, `count` vehicles starting at home, wind `wind` (m/sqrt(s))."""
    data = {
        "name": "sitl_test",
        "problem": "aoi",
        "area": {"size_m": [1000, 1000]},
        "fleet": {"count": count, "wind_sigma_m_sqrt_s": wind, "start": "home", **fleet},
    }
    return scenario_from_dict(data)


class Sim:
    """One lockstep fleet and a pymavlink GCS (udpin on the vehicle's API peer port)."""

    def __init__(
        self,
        scenario: Scenario | None = None,
        key: bytes | None = None,
        client_key: bytes | None = None,
        **cfg: Any,
    ) -> None:
        self.scenario = scenario or make_scenario()
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=255, source_component=190, dialect="common"
        )
        port = self.conn.port.getsockname()[1]
        cfg.setdefault("strict", True)
        config = FleetConfig(
            api_base_port=port,
            api_local_base=0,
            gcs_port=free_udp_port(),
            gcs_local_base=0,
            signing_key=key,
            **cfg,
        )
        self.fleet = Fleet(self.scenario, config)
        self.ap = self.fleet.autopilots[0]
        self.ep = self.fleet.endpoints[0]
        self.msgs: list[Any] = []  # everything received (history)
        self.queue: list[Any] = []  # received but not yet consumed by wait()
        self.step(0.05)
        self.drain()
        assert self.msgs, "no telemetry from the vehicle"
        if client_key is not None:
            # after the first frame: pymavlink re-creates its MAVLink object on switching to v2
            self.conn.setup_signing(
                client_key, sign_outgoing=True, allow_unsigned_callback=lambda mav, msgid: True
            )

    @property
    def mav(self) -> Any:
        return self.conn.mav

    def step(self, sim_s: float) -> None:
        self.fleet.run_for(sim_s)

    def drain(self) -> list[Any]:
        got = []
        while True:
            m = self.conn.recv_match(blocking=False)
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                got.append(m)
        self.msgs.extend(got)
        self.queue.extend(got)
        return got

    def wait(
        self,
        mtype: str | tuple[str, ...],
        cond: Callable[[Any], bool] = lambda m: True,
        timeout_s: float = 5.0,
        step_s: float = 0.02,
    ) -> Any:
        """Step simulated time until a message of that type satisfies cond (or fail)."""
        types = (mtype,) if isinstance(mtype, str) else mtype
        t_end = self.fleet.time_s + timeout_s
        while True:
            self.drain()
            for i, m in enumerate(self.queue):
                if m.get_type() in types and cond(m):
                    del self.queue[: i + 1]
                    return m
            self.queue.clear()
            if self.fleet.time_s >= t_end:
                raise AssertionError(f"no {types} within {timeout_s} s of simulated time")
            self.step(step_s)

    def until(self, cond: Callable[[], bool], timeout_s: float, step_s: float = 0.05) -> None:
        t_end = self.fleet.time_s + timeout_s
        while not cond():
            if self.fleet.time_s >= t_end:
                raise AssertionError(f"condition not met within {timeout_s} s of simulated time")
            self.step(step_s)
            self.drain()

    def clear(self) -> None:
        """Forget what was received so far."""
        self.drain()
        self.msgs.clear()
        self.queue.clear()

    def command(self, command: int, *params: float, timeout_s: float = 1.0) -> Any:
        self.drain()
        self.queue.clear()
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, command, 0, *p)
        return self.wait("COMMAND_ACK", lambda m: m.command == command, timeout_s, step_s=0.01)

    def command_int(
        self,
        command: int,
        frame: int,
        p1: float = 0,
        p2: float = 0,
        p3: float = 0,
        p4: float = 0,
        x: int = 0,
        y: int = 0,
        z: float = 0,
    ) -> Any:
        self.drain()
        self.queue.clear()
        self.mav.command_int_send(1, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)
        return self.wait("COMMAND_ACK", lambda m: m.command == command, 1.0, step_s=0.01)

    def set_mode(self, main: int, sub: int = 0) -> Any:
        return self.command(M.MAV_CMD_DO_SET_MODE, 1, main, sub)

    def arm(self, force: bool = False) -> Any:
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)

    def takeoff(self, alt_rel: float = math.nan) -> Any:
        amsl = math.nan if math.isnan(alt_rel) else self.scenario.area.home.alt_m + alt_rel
        return self.command(
            M.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan, amsl
        )

    def fly_to_altitude(self, alt: float = 10.0) -> None:
        self.set_param("MIS_TAKEOFF_ALT", alt)
        assert self.arm().result == M.MAV_RESULT_ACCEPTED
        assert self.takeoff().result == M.MAV_RESULT_ACCEPTED
        self.until(lambda: self.ap.mode.name == "AUTO_LOITER" and self.ap.in_air, 30)
        self.step(1.0)

    def set_param(self, name: str, value: float, ptype: int = M.MAV_PARAM_TYPE_REAL32) -> Any:
        """PARAM_SET; INT32 values are sent PX4-style (bytewise) and the echo is returned."""
        if ptype == M.MAV_PARAM_TYPE_INT32:
            value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        self.drain()
        self.queue.clear()
        self.mav.param_set_send(1, 1, name.encode(), value, ptype)
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name, 1.0, step_s=0.01)

    def local_pos(self) -> tuple[float, float, float]:
        return self.ap.local(self.ap.position_ned_m)

    def stream_velocity(
        self,
        vx: float,
        vy: float,
        vz: float,
        seconds: float,
        rate_hz: float = 20.0,
        yaw: float = math.nan,
    ) -> None:
        mask = 0b0000_1101_1100_0111 if math.isnan(yaw) else 0b0000_1001_1100_0111
        n = max(1, round(seconds * rate_hz))
        for _ in range(n):
            self.mav.set_position_target_local_ned_send(
                0,
                1,
                1,
                M.MAV_FRAME_LOCAL_NED,
                mask,
                0,
                0,
                0,
                vx,
                vy,
                vz,
                0,
                0,
                0,
                0 if math.isnan(yaw) else yaw,
                0,
            )
            self.step(1.0 / rate_hz)
            self.drain()

    def stream_position(
        self,
        x: float,
        y: float,
        z: float,
        seconds: float,
        rate_hz: float = 20.0,
        frame: int = M.MAV_FRAME_LOCAL_NED,
    ) -> None:
        mask = 0b0000_1101_1111_1000
        n = max(1, round(seconds * rate_hz))
        for _ in range(n):
            self.mav.set_position_target_local_ned_send(
                0, 1, 1, frame, mask, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0
            )
            self.step(1.0 / rate_hz)
            self.drain()

    def texts(self) -> list[str]:
        return [m.text for m in self.msgs if m.get_type() == "STATUSTEXT"]

    def close(self) -> None:
        self.fleet.close()
        self.conn.close()


class RealtimeFleet:
    """A fleet ticking in real time x speed-up in a background thread (for real clients).

    `on_tick(fleet)` runs in the fleet's thread after every physics step (Fleet.run_realtime):
    the place to sample the ground truth at simulated instants, whatever the scheduler does.
    """

    def __init__(
        self,
        scenario: Scenario,
        speedup: float = 1.0,
        on_tick: Callable[[Fleet], None] | None = None,
        **cfg: Any,
    ) -> None:
        self.api_port = cfg.pop("api_base_port", None) or free_udp_block(scenario.fleet.count)
        config = FleetConfig(
            api_base_port=self.api_port,
            api_local_base=cfg.pop("api_local_base", 0),
            gcs_port=cfg.pop("gcs_port", free_udp_port()),
            gcs_local_base=cfg.pop("gcs_local_base", 0),
            **cfg,
        )
        self.fleet = Fleet(scenario, config)
        self._stop = threading.Event()
        self._error: list[BaseException] = []

        def body() -> None:
            try:
                self.fleet.run_realtime(ScaledClock(speedup), self._stop.is_set, on_tick=on_tick)
            except BaseException as exc:  # surfaced by close()
                self._error.append(exc)

        self.thread = threading.Thread(target=body, name="sitl-fleet", daemon=True)
        self.thread.start()

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=10)
        self.fleet.close()
        if self._error:
            raise self._error[0]


def wp_item(
    sim: Sim,
    seq: int,
    n: float,
    e: float,
    alt: float,
    command: int = 16,
    p1: float = 0,
    p2: float = 0,
    mission_type: int = 0,
    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
) -> tuple:
    lat, lon, _ = ned_to_geodetic(n, e, 0, sim.scenario.area.home)
    return (
        1,
        1,
        seq,
        frame,
        command,
        0,
        1,
        p1,
        p2,
        0,
        math.nan,
        round(lat * 1e7),
        round(lon * 1e7),
        alt,
        mission_type,
    )


def do_item(seq: int, command: int, p1: float = 0, p2: float = 0) -> tuple:
    return (1, 1, seq, M.MAV_FRAME_MISSION, command, 0, 1, p1, p2, 0, 0, 0, 0, 0, 0)


def upload(sim: Sim, items: list[tuple], mission_type: int = 0) -> object:
    sim.mav.mission_count_send(1, 1, len(items), mission_type)
    while True:
        m = sim.wait(
            ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), timeout_s=3.0, step_s=0.01
        )
        if m.get_type() == "MISSION_ACK":
            return m
        assert m.get_type() == "MISSION_REQUEST_INT"
        assert m.mission_type == mission_type
        sim.mav.mission_item_int_send(*items[m.seq])


def square(sim: Sim, side: float = 30.0, alt: float = 10.0) -> list[tuple]:
    n0, e0 = sim.ap.origin_ned_m[0], sim.ap.origin_ned_m[1]
    pts = [(n0 + side, e0), (n0 + side, e0 + side), (n0, e0 + side), (n0, e0)]
    return [wp_item(sim, i, n, e, alt) for i, (n, e) in enumerate(pts)]
