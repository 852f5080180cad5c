"""`uasnet experiment run FILE --out DIR` (the grid on Ray Tune, resumable) and
`uasnet experiment check FILE` (validate and list the trials, no Ray)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _budget(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--budget-scale", type=float, default=1.0, metavar="F",
        help="multiply every training episode budget by F (a quick look; the evaluation keeps "
        "its episodes; recorded in the results)",
    )  # fmt: skip
    p.add_argument(
        "--max-seeds", type=int, metavar="K",
        help="train only the first K training seeds of the file (a quick look; recorded)",
    )  # fmt: skip


def add_check_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="experiment YAML file (experiments/*.yaml)")
    _budget(p)


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="experiment YAML file (experiments/*.yaml)")
    p.add_argument("--out", required=True, help="results folder (the same one resumes)")
    p.add_argument(
        "--address", default=None,
        help="Ray cluster to join: auto or ray://HOST:PORT (default: a local Ray instance); "
        "OUT (and --store) must then lie on storage every node sees",
    )  # fmt: skip
    p.add_argument("--cpus", type=int, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--max-concurrent", type=int, metavar="N", help="trials at once")
    p.add_argument("--cpus-per-trial", type=float, default=1.0)
    p.add_argument("--gpus-per-trial", type=float, default=0.0,
                   help="a GPU share per trial (> 0: the trials train on CUDA)")  # fmt: skip
    p.add_argument("--store", help="trial store (default OUT/trials); share it between "
                   "experiments to reuse their common trials")  # fmt: skip
    _budget(p)


def _plan(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from uasnet.commands.learners import runs_module

    runs_module()  # the clear message when torch is missing
    from uasnet.experiment.grid import plan

    return plan(args.file, args.budget_scale, args.max_seeds)


def run_check(args: argparse.Namespace) -> int:
    from uasnet.experiment.driver import describe

    p = _plan(args)
    keys = {t.key for t in p.trials}
    sys.stdout.write(
        f"{args.file}: experiment {p.experiment.name!r}, {len(p.variants)} variant(s) x "
        f"{len(p.experiment.policies)} policies, {len(p.trials)} trials ({len(keys)} distinct), "
        f"budget scale {p.budget_scale:g}\n"
    )
    for t in p.trials:
        episodes = t.record.get("train_episodes")
        budget = f"{episodes} training episodes" if episodes else "heuristic"
        sys.stdout.write(f"  {t.key}  {describe(t)}  ({budget})\n")
    return 0


def run_run(args: argparse.Namespace) -> int:
    from scenarios.errors import UserError

    for name in ("cpus", "max_concurrent"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise UserError(f"--{name.replace('_', '-')} must be at least 1, got {value}")
    if not 0 < args.cpus_per_trial <= 1024:  # nan fails too
        raise UserError(f"--cpus-per-trial must be in (0, 1024], got {args.cpus_per_trial}")
    if not 0 <= args.gpus_per_trial <= 64:
        raise UserError(f"--gpus-per-trial must be in [0, 64], got {args.gpus_per_trial}")
    if args.address is not None and args.cpus is not None:
        raise UserError("--cpus sizes a local Ray instance; a cluster (--address) has its own")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    p = _plan(args)
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise UserError(
            "experiments run on Ray Tune, which is not installed: "
            "pip install -c constraints.txt -e '.[experiments]'"
        )
    from uasnet.experiment.aggregate import aggregate
    from uasnet.experiment.driver import RaySettings, check_reachable, run_trials

    if args.address is not None:
        check_reachable(args.address)
    elif args.gpus_per_trial > 0:
        import torch

        if not torch.cuda.is_available():
            raise UserError(
                f"--gpus-per-trial {args.gpus_per_trial:g}: this machine has no CUDA GPU for "
                "the local Ray instance (leave it out to train on the CPUs)"
            )

    from scenarios.files import output_folder

    output_folder(out)
    store = output_folder(args.store, "--store") if args.store else out / "trials"
    settings = RaySettings(
        address=args.address, cpus=args.cpus, max_concurrent=args.max_concurrent,
        cpus_per_trial=args.cpus_per_trial, gpus_per_trial=args.gpus_per_trial,
    )  # fmt: skip
    run_trials(p, store, out, settings)
    written = aggregate(p, store, out)
    sys.stdout.write("wrote " + ", ".join(str(w) for w in written) + "\n")
    return 0
