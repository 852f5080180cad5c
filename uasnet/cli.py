"""The `uasnet` command: argument parsing and the one error handler.

Building the parser imports only the standard library and `uasnet.commands` (each
subcommand's module imports its work when it runs), so `uasnet scenario check` loads no
MAVLink, SITL, scipy or matplotlib (tests/test_cli_imports.py).

Every error a user can cause ends in one line on stderr, `uasnet: FILE: what was wrong`, and
a non-zero exit: 2 for bad input (scenarios.errors.UserError and its kin), 1 when the
command ran and the vehicle, radio or a file operation failed, 130 when interrupted.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from scenarios.errors import UserError
from uasnet.commands import (
    companion,
    evaluate,
    experiment,
    export,
    mission,
    radio,
    scenario,
    sitl,
    sweep,
    train,
)

PROG = "uasnet"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="MAVLink-linked SITL flight stack for UAV-assisted sensor networks.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sc = sub.add_parser("scenario", help="scenario files")
    sc_sub = sc.add_subparsers(dest="scenario_command", required=True, metavar="ACTION")
    check = sc_sub.add_parser("check", help="validate a scenario and print it resolved")
    scenario.add_check_arguments(check)
    check.set_defaults(func=scenario.run_check)

    ev = sub.add_parser("eval", help="run episodes in-process and write metrics and plots")
    evaluate.add_arguments(ev)
    ev.set_defaults(func=evaluate.run)

    sw = sub.add_parser("sweep", help="cost vs cruise speed and modulation (does each matter?)")
    sweep.add_arguments(sw)
    sw.set_defaults(func=sweep.run)

    tr = sub.add_parser("train", help="train a learner (MADRL-SA, MF-HPPO, ...) into a run folder")
    train.add_arguments(tr)
    tr.set_defaults(func=train.run)

    ex = sub.add_parser("export", help="a training run's policy as an ONNX file")
    export.add_arguments(ex)
    ex.set_defaults(func=export.run)

    xp = sub.add_parser("experiment", help="grids of trainings and evaluations on Ray Tune")
    xp_sub = xp.add_subparsers(dest="experiment_command", required=True, metavar="ACTION")
    xrun = xp_sub.add_parser("run", help="run an experiment file's grid (resumable), draw it")
    experiment.add_run_arguments(xrun)
    xrun.set_defaults(func=experiment.run_run)
    xcheck = xp_sub.add_parser("check", help="validate an experiment file and list its trials")
    experiment.add_check_arguments(xcheck)
    xcheck.set_defaults(func=experiment.run_check)

    mi = sub.add_parser("mission", help="SITL missions")
    mi_sub = mi.add_subparsers(dest="mission_command", required=True, metavar="ACTION")
    mrun = mi_sub.add_parser("run", help="fly a scenario: fleet + one companion per UAV")
    mission.add_arguments(mrun)
    mrun.set_defaults(func=mission.run)

    comp = sub.add_parser("companion", help="fly one UAV with a policy (companion computer)")
    companion.add_arguments(comp)
    comp.set_defaults(func=companion.run)

    si = sub.add_parser("sitl", help="the simulated MAVLink fleet")
    si_sub = si.add_subparsers(dest="sitl_command", required=True, metavar="ACTION")
    serve = si_sub.add_parser("serve", help="serve the scenario's fleet over MAVLink/UDP")
    sitl.add_serve_arguments(serve)
    serve.set_defaults(func=sitl.run_serve)

    ra = sub.add_parser("radio", help="the simulated sensor radio on its own")
    ra_sub = ra.add_subparsers(dest="radio_command", required=True, metavar="ACTION")
    rserve = ra_sub.add_parser(
        "serve", help="serve the sensor radios for vehicles simulated elsewhere (PX4 SITL)"
    )
    radio.add_serve_arguments(rserve)
    rserve.set_defaults(func=radio.run_serve)
    return p


def error_line(exc: BaseException) -> tuple[str, int]:
    """The one line (without the newline) and the exit status that report `exc` to a user;
    exit status 0 means `exc` is no user error (a bug: let the traceback show)."""
    if isinstance(exc, UserError):
        return f"{PROG}: {exc}", exc.exit_code
    if isinstance(exc, KeyboardInterrupt):
        return f"{PROG}: interrupted", 130
    if isinstance(exc, OSError):
        filename = getattr(exc, "filename", None)
        where = f"{filename}: " if filename else ""
        return f"{PROG}: {where}{exc.strerror or exc}", 1
    return "", 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, KeyboardInterrupt, OSError) as exc:
        line, code = error_line(exc)
        sys.stderr.write(line + "\n")
        return code


if __name__ == "__main__":
    raise SystemExit(main())
