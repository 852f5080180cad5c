"""`uasnet sitl serve SCENARIO`: the scenario's fleet as PX4-flavoured MAVLink vehicles.

Vehicle k (system id 1+k) sends its API link to 127.0.0.1:(api_base_port+k) and
listens on api_base_port+40+k; its GCS link goes to gcs_port and listens on
gcs_port+4020+k (the PX4 SITL layout: 14540+k / 14580+k, 14550 / 18570+k).
With --lockstep, simulated time only moves when a client says so, over a
small text protocol on the control port (UDP): "step SECONDS" -> "ok T",
"time" -> "ok T", "quit" -> "bye"; with --radio a step stops at a radio frame that
still waits for beacons after --radio-wait-s wall seconds: "held T".
With --lockstep --companions N, time is driven by N companion computers instead
(sitl.lockstep: "hello K", "wait U" -> "time T", "bye"; the mission runner's
`--lockstep`): it moves one physics step at a time while every companion waits.
With --radio the same process also serves each UAV's sensor radio (system id 1+k,
component 158) on 127.0.0.1:(radio_base_port+k) (docs/radio.md); --records PATH
writes the frame records (JSON lines) when the episode ends and at exit.
"""

from __future__ import annotations

import argparse
import signal
import socket
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

from scenarios import load_scenario
from scenarios.errors import UserError
from scenarios.schema import Scenario, speedup_option
from sitl.clock import ScaledClock
from sitl.control import fault_command
from sitl.fleet import Fleet, FleetConfig, FleetError
from sitl.fleet_radio import FleetRadio, FleetRadioConfig
from sitl.lockstep import LockstepHub, bind_control

MAX_LOCKSTEP_STEP_S = 3600.0
RADIO_WAIT_S = 5.0
"""Lockstep with --radio: wall seconds a `step` waits at a frame for the beacons before it
answers `held T` (--radio-wait-s)."""


def run(args: argparse.Namespace) -> int:
    """Serve the fleet until stopped; 0 on a clean stop. A user error raises UserError (or
    OSError), reported by uasnet.cli."""
    scenario = load_scenario(args.scenario)
    speedup = _speedup(args, scenario)
    _check_arguments(args, scenario.fleet.count)
    radio = _radio_config(args, scenario.fleet.count)
    config, fleet = _open_fleet(args, scenario, radio)
    if args.link_loss > 0:
        _lose_datagrams(fleet, args.link_loss, scenario.run.seed)
    stop = threading.Event()
    with _signals_stop(stop):
        _serve_until_stopped(fleet, config, args, speedup, stop)
    _close_writing_records(fleet)
    print(_summary(fleet, args.records), flush=True)
    return 0


# ------------------------------------------------------------------ arguments
def _speedup(args: argparse.Namespace, scenario: Scenario) -> float:
    return speedup_option(args.speedup if args.speedup is not None else scenario.run.speedup)


def _check_arguments(args: argparse.Namespace, fleet_count: int) -> None:
    """Every option's range and the options that need one another (the radio's: in
    `_radio_config`)."""
    _check_ports(args)
    if not args.radio_wait_s >= 0:
        raise UserError(f"--radio-wait-s must be >= 0, got {args.radio_wait_s}")
    if args.records is not None and not args.radio:
        raise UserError("--records needs --radio")
    if args.companions is not None:
        _check_companions(args.companions, args.lockstep, fleet_count)
    if not 0.0 <= args.link_loss < 1.0:
        raise UserError(f"--link-loss must be a probability in [0, 1), got {args.link_loss}")
    if args.duration is not None and not 0 < args.duration <= 1e9:
        raise UserError(f"--duration must be positive (simulated seconds), got {args.duration}")
    if not args.companion_timeout_s > 0:
        raise UserError(f"--companion-timeout-s must be > 0, got {args.companion_timeout_s}")


def _check_ports(args: argparse.Namespace) -> None:
    for name in ("api_base_port", "gcs_port", "control_port"):
        port = getattr(args, name)
        if port is not None and not 1 <= port <= 65535:
            raise UserError(f"--{name.replace('_', '-')} must be a UDP port (1-65535), got {port}")


def _check_companions(companions: int, lockstep: bool, fleet_count: int) -> None:
    if not lockstep:
        raise UserError("--companions needs --lockstep")
    if not 1 <= companions <= fleet_count:
        raise UserError(
            f"--companions must be in 1..{fleet_count} (the scenario's fleet), got {companions}"
        )


def _radio_config(args: argparse.Namespace, fleet_count: int) -> FleetRadioConfig | None:
    """The hosted radios' configuration (None without --radio)."""
    if not args.radio:
        return None
    base = args.radio_base_port
    if base != 0 and not (1 <= base and base + fleet_count - 1 <= 65535):
        raise UserError(
            f"--radio-base-port must leave room for {fleet_count} UDP ports (1-65535) or be 0, "
            f"got {base}"
        )
    return FleetRadioConfig(
        base_port=base,
        lockstep=args.lockstep,
        start=args.radio_start,
        seed=args.radio_seed,
        records_path=Path(args.records) if args.records is not None else None,
    )


def _fleet_config(args: argparse.Namespace, scenario: Scenario) -> FleetConfig:
    overrides: dict[str, object] = {}
    if args.api_base_port is not None:
        overrides["api_base_port"] = args.api_base_port
    if args.gcs_port is not None:
        overrides["gcs_port"] = args.gcs_port
    if args.bind is not None:
        overrides["bind_address"] = args.bind
    if not args.no_tlog:
        overrides["tlog_dir"] = (
            Path(args.tlog_dir) if args.tlog_dir else (Path(scenario.run.output_dir) / "tlogs")
        )
    return FleetConfig.from_scenario(scenario, **overrides)


# ---------------------------------------------------------------------- fleet
def _open_fleet(
    args: argparse.Namespace, scenario: Scenario, radio: FleetRadioConfig | None
) -> tuple[FleetConfig, Fleet]:
    try:
        config = _fleet_config(args, scenario)
        return config, Fleet(scenario, config, radio=radio)
    except (FleetError, OSError, ValueError) as exc:
        raise UserError(str(exc)) from exc


def _lose_datagrams(fleet: Fleet, loss: float, run_seed: int) -> None:
    """--link-loss: every vehicle's links lose that share of the datagrams, each its own
    seeded stream."""
    for k in range(fleet.n):
        fleet.set_link_fault(k, loss=loss, seed=(run_seed & 0xFFFFFFFF) * 256 + k)


@contextmanager
def _signals_stop(stop: threading.Event) -> Iterator[None]:
    """SIGINT and SIGTERM set `stop` (a clean stop) inside; the old handlers again after."""

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _serve_until_stopped(
    fleet: Fleet,
    config: FleetConfig,
    args: argparse.Namespace,
    speedup: float,
    stop: threading.Event,
) -> None:
    """The banner, then the chosen serve mode until it stops; on an error the fleet is
    closed (an OSError or FleetError is raised again as a UserError)."""
    try:
        print(_fleet_banner(fleet, config, args, speedup), flush=True)
        if fleet.radio is not None:
            print(_radio_banner(fleet.radio, fleet.scenario, args), flush=True)
        _serve_mode(fleet, config, args, speedup, stop)
    except (OSError, FleetError) as exc:
        _close(fleet)
        raise UserError(str(exc)) from exc
    except BaseException:
        _close(fleet)
        raise


def _fleet_banner(
    fleet: Fleet, config: FleetConfig, args: argparse.Namespace, speedup: float
) -> str:
    n = fleet.n
    api, gcs = config.api_base_port, config.gcs_port
    return (
        f"uasnet sitl: {n} vehicle(s) of scenario '{fleet.scenario.name}', system ids 1-{n}; "
        f"API link -> {config.peer_address}:{api}-{api + n - 1}, GCS link -> "
        f"{config.peer_address}:{gcs}; "
        + ("lockstep" if args.lockstep else f"speed-up {speedup:g}x")
        + (f"; losing {args.link_loss:.0%} of the datagrams" if args.link_loss else "")
        + (f"; tlogs in {config.tlog_dir}" if config.tlog_dir else "")
    )


def _radio_banner(radio: FleetRadio, scenario: Scenario, args: argparse.Namespace) -> str:
    ports = " ".join(f"{h}:{p}" for h, p in radio.addresses)
    when = {
        "now": "now",
        "airborne": f"once every vehicle is airborne at {scenario.fleet.altitude_m:g} m",
        "offboard": "once every vehicle is airborne and in OFFBOARD",
    }[args.radio_start]
    return (
        f"uasnet sitl: sensor radio ports {ports} (component 158); episode of "
        f"{scenario.frames} frames, seed {radio.seed}, starts {when}"
        + (f"; records -> {args.records}" if args.records else "")
    )


def _serve_mode(
    fleet: Fleet,
    config: FleetConfig,
    args: argparse.Namespace,
    speedup: float,
    stop: threading.Event,
) -> None:
    """Lockstep driven by companions, lockstep on control commands, or real time."""
    port = args.control_port if args.control_port is not None else config.api_base_port - 1
    if args.lockstep and args.companions is not None:
        _serve_companions(fleet, config.bind_address, port, stop, args)
    elif args.lockstep:
        _serve_lockstep(fleet, config.bind_address, port, stop, args.duration, args.radio_wait_s)
    else:
        control_port = port if args.control_port is not None else None
        _serve_realtime(fleet, config.bind_address, control_port, stop, args.duration, speedup)


def _serve_realtime(
    fleet: Fleet,
    bind: str,
    control_port: int | None,
    stop: threading.Event,
    duration: float | None,
    speedup: float,
) -> None:
    """Real time x speedup until stopped (or `duration` simulated seconds); with a control
    port, 'time', 'fault ...' and 'quit' are answered beside the loop."""

    def should_stop() -> bool:
        return stop.is_set() or (duration is not None and fleet.time_s >= duration)

    control = None
    if control_port is not None:
        control = _control_thread(fleet, bind_control(bind, control_port), stop)
    try:
        fleet.run_realtime(ScaledClock(speedup), should_stop)
    finally:
        if control is not None:
            stop.set()
            control.join(2.0)


def _close_writing_records(fleet: Fleet) -> None:
    try:
        fleet.close()  # writes the radio's records, if asked for
    except OSError as exc:
        raise UserError(f"cannot write the frame records: {exc}") from exc


def _summary(fleet: Fleet, records: str | None) -> str:
    note = ""
    if fleet.radio is not None:
        note = f"; radio: {len(fleet.radio.records)} frame(s) resolved"
        if records:
            note += f", records in {records}"
    slipped = fleet.stats.slipped_s
    if slipped > 0:
        note += f"; fell behind real time x speed-up by {slipped:.2f} s simulated"
    return f"uasnet sitl: stopped at t = {fleet.time_s:.2f} s simulated{note}"


def _close(fleet: Fleet) -> None:
    try:
        fleet.close()
    except OSError as exc:
        print(f"uasnet: cannot write the frame records: {exc}", file=sys.stderr, flush=True)


def _control_thread(fleet: Fleet, sock: socket.socket, stop: threading.Event) -> threading.Thread:
    """Real time: answer "time", "fault ..." and "quit" on the control port beside the loop."""
    print(
        f"uasnet sitl: control on udp {sock.getsockname()[0]}:{sock.getsockname()[1]} "
        "('time', 'fault K blackout S | loss P | clear', 'quit')",
        flush=True,
    )
    sock.settimeout(0.2)

    def serve() -> None:
        try:
            while not stop.is_set():
                try:
                    data, addr = sock.recvfrom(256)
                except (TimeoutError, BlockingIOError):
                    continue
                except OSError:
                    continue
                reply = _control(fleet, data.decode(errors="replace"), stop, realtime=True)
                try:
                    sock.sendto(reply.encode(), addr)
                except OSError:
                    pass
        finally:
            sock.close()

    th = threading.Thread(target=serve, name="sitl-control", daemon=True)
    th.start()
    return th


def _serve_companions(
    fleet: Fleet, bind: str, port: int, stop: threading.Event, args: argparse.Namespace
) -> None:
    sock = bind_control(bind, port)
    hub = LockstepHub(
        fleet,
        sock,
        args.companions,
        radio_wait_s=args.radio_wait_s,
        silence_s=args.companion_timeout_s,
        log=lambda line: print(f"uasnet sitl: {line}", flush=True),
    )
    print(
        f"uasnet sitl: lockstep control on udp {bind}:{port}, time driven by "
        f"{args.companions} companion(s) ('hello K', 'wait U', 'bye')",
        flush=True,
    )
    try:
        hub.serve(stop.is_set, args.duration)
    finally:
        sock.close()
    st = hub.stats
    print(
        f"uasnet sitl: lockstep: {st.steps} physics steps, {st.wakeups} companion wake-ups"
        + (f", {st.forced_frames} radio frame(s) forced" if st.forced_frames else ""),
        flush=True,
    )


def _serve_lockstep(
    fleet: Fleet,
    bind: str,
    port: int,
    stop: threading.Event,
    duration: float | None,
    radio_wait_s: float = RADIO_WAIT_S,
) -> None:
    ctl = bind_control(bind, port)
    ctl.settimeout(0.02)
    print(
        f"uasnet sitl: lockstep control on udp {bind}:{port} ('step SECONDS', 'time', 'quit')",
        flush=True,
    )
    try:
        while not stop.is_set() and (duration is None or fleet.time_s < duration):
            fleet.poll()
            try:
                data, addr = ctl.recvfrom(256)
            except (TimeoutError, BlockingIOError):
                continue
            except OSError:
                continue
            reply = _control(fleet, data.decode(errors="replace").strip(), stop, radio_wait_s)
            try:
                ctl.sendto(reply.encode(), addr)
            except OSError:
                pass
    finally:
        ctl.close()


def _control(
    fleet: Fleet,
    line: str,
    stop: threading.Event,
    radio_wait_s: float = RADIO_WAIT_S,
    realtime: bool = False,
) -> str:
    """One control-port command; real time: no 'step' (time runs by itself)."""
    parts = line.split()
    if not parts:
        return "error empty command"
    if parts[0] == "time":
        return f"ok {fleet.time_s:.6f}"
    if parts[0] == "quit":
        stop.set()
        return "bye"
    if parts[0] == "fault":
        return fault_command(fleet, parts[1:])
    if parts[0] == "step" and realtime:
        return "error real time: 'time', 'fault ...' or 'quit' (no 'step')"
    if parts[0] == "step" and len(parts) == 2:
        try:
            seconds = float(parts[1])
        except ValueError:
            return "error step needs a number of seconds"
        if not 0 < seconds <= MAX_LOCKSTEP_STEP_S:
            return f"error step must be in (0, {MAX_LOCKSTEP_STEP_S:g}] seconds"
        steps = max(1, round(seconds / fleet.physics_step_s))
        advanced = fleet.run_for(seconds, radio_wait_s=radio_wait_s)
        # stopped early at a radio frame still waiting for beacons after radio_wait_s
        early = advanced < (steps - 0.5) * fleet.physics_step_s
        return f"{'held' if early else 'ok'} {fleet.time_s:.6f}"
    return f"error unknown command {parts[0]!r}"
