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
from pathlib import Path
from types import FrameType

from scenarios import load_scenario
from scenarios.errors import UserError
from sitl.clock import ScaledClock
from sitl.control import fault_command
from sitl.fleet import Fleet, FleetConfig, FleetError
from sitl.fleet_radio import FleetRadioConfig
from sitl.lockstep import LockstepHub, bind_control

MAX_LOCKSTEP_STEP_S = 3600.0
RADIO_WAIT_S = 5.0
"""Lockstep with --radio: wall seconds a `step` waits at a frame for the beacons before it
answers `held T` (--radio-wait-s)."""


def _config(args: argparse.Namespace, scenario) -> FleetConfig:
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


def run(args: argparse.Namespace) -> int:
    """Serve the fleet until stopped; 0 on a clean stop. A user error raises UserError (or
    OSError), reported by uasnet.cli."""
    scenario = load_scenario(args.scenario)
    speedup = args.speedup if args.speedup is not None else scenario.run.speedup
    if not speedup > 0:
        raise UserError(f"--speedup must be > 0, got {speedup}")
    for name in ("api_base_port", "gcs_port", "control_port"):
        port = getattr(args, name)
        if port is not None and not 1 <= port <= 65535:
            raise UserError(f"--{name.replace('_', '-')} must be a UDP port (1-65535), got {port}")
    if not args.radio_wait_s >= 0:
        raise UserError(f"--radio-wait-s must be >= 0, got {args.radio_wait_s}")
    if args.records is not None and not args.radio:
        raise UserError("--records needs --radio")
    if args.companions is not None:
        if not args.lockstep:
            raise UserError("--companions needs --lockstep")
        if not 1 <= args.companions <= scenario.fleet.count:
            raise UserError(
                f"--companions must be in 1..{scenario.fleet.count} (the scenario's fleet), "
                f"got {args.companions}"
            )
    if not 0.0 <= args.link_loss < 1.0:
        raise UserError(f"--link-loss must be a probability in [0, 1), got {args.link_loss}")
    if not args.companion_timeout_s > 0:
        raise UserError(f"--companion-timeout-s must be > 0, got {args.companion_timeout_s}")
    radio = None
    if args.radio:
        last = args.radio_base_port + scenario.fleet.count - 1
        if args.radio_base_port != 0 and not (1 <= args.radio_base_port and last <= 65535):
            raise UserError(
                f"--radio-base-port must leave room for {scenario.fleet.count} UDP ports "
                f"(1-65535) or be 0, got {args.radio_base_port}"
            )
        radio = FleetRadioConfig(
            base_port=args.radio_base_port,
            lockstep=args.lockstep,
            start=args.radio_start,
            seed=args.radio_seed,
            records_path=Path(args.records) if args.records is not None else None,
        )
    try:
        config = _config(args, scenario)
        fleet = Fleet(scenario, config, radio=radio)
    except (FleetError, OSError, ValueError) as exc:
        raise UserError(str(exc)) from exc
    if args.link_loss > 0:
        for k in range(fleet.n):
            fleet.set_link_fault(
                k, loss=args.link_loss, seed=(scenario.run.seed & 0xFFFFFFFF) * 256 + k
            )
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        n = fleet.n
        api, gcs = config.api_base_port, config.gcs_port
        print(
            f"uasnet sitl: {n} vehicle(s) of scenario '{scenario.name}', system ids 1-{n}; "
            f"API link -> {config.peer_address}:{api}-{api + n - 1}, GCS link -> "
            f"{config.peer_address}:{gcs}; "
            + ("lockstep" if args.lockstep else f"speed-up {speedup:g}x")
            + (f"; losing {args.link_loss:.0%} of the datagrams" if args.link_loss else "")
            + (f"; tlogs in {config.tlog_dir}" if config.tlog_dir else ""),
            flush=True,
        )
        if fleet.radio is not None:
            ports = " ".join(f"{h}:{p}" for h, p in fleet.radio.addresses)
            when = {
                "now": "now",
                "airborne": f"once every vehicle is airborne at {scenario.fleet.altitude_m:g} m",
                "offboard": "once every vehicle is airborne and in OFFBOARD",
            }[args.radio_start]
            print(
                f"uasnet sitl: sensor radio ports {ports} (component 158); episode of "
                f"{scenario.frames} frames, seed {fleet.radio.seed}, starts {when}"
                + (f"; records -> {args.records}" if args.records else ""),
                flush=True,
            )
        port = args.control_port if args.control_port is not None else api - 1
        if args.lockstep and args.companions is not None:
            _serve_companions(fleet, config.bind_address, port, stop, args)
        elif args.lockstep:
            _serve_lockstep(
                fleet, config.bind_address, port, stop, args.duration, args.radio_wait_s
            )
        else:
            clock = ScaledClock(speedup)
            limit = args.duration

            def should_stop() -> bool:
                return stop.is_set() or (limit is not None and fleet.time_s >= limit)

            control = None
            if args.control_port is not None:  # real time: faults and time on request
                control = _control_thread(fleet, bind_control(config.bind_address, port), stop)
            try:
                fleet.run_realtime(clock, should_stop)
            finally:
                if control is not None:
                    stop.set()
                    control.join(2.0)
    except (OSError, FleetError) as exc:
        _close(fleet)
        raise UserError(str(exc)) from exc
    except BaseException:
        _close(fleet)
        raise
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    try:
        fleet.close()  # writes the radio's records, if asked for
    except OSError as exc:
        raise UserError(f"cannot write the frame records: {exc}") from exc
    radio_note = ""
    if fleet.radio is not None:
        radio_note = f"; radio: {len(fleet.radio.records)} frame(s) resolved"
        if args.records:
            radio_note += f", records in {args.records}"
    slipped = fleet.stats.slipped_s
    if slipped > 0:
        radio_note += f"; fell behind real time x speed-up by {slipped:.2f} s simulated"
    print(f"uasnet sitl: stopped at t = {fleet.time_s:.2f} s simulated{radio_note}", flush=True)
    return 0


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
