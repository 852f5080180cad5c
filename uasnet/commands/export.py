"""`uasnet export`: a training run's policy as a uasnet-policy/1 ONNX file."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", help="a training run folder (uasnet train --out)")
    p.add_argument("--checkpoint", type=int, help="the checkpoint's episode (default: newest)")
    p.add_argument("--out", required=True, help="the ONNX file to write")


def run(args: argparse.Namespace) -> int:
    from uasnet.commands.learners import runs_module

    export = runs_module().export

    path = export(args.run_dir, args.out, args.checkpoint)
    print(path)
    return 0
