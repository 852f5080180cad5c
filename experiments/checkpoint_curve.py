"""The greedy policy of each checkpoint of a training run, on the evaluation episodes:

    python experiments/checkpoint_curve.py RUN_DIR --out FILE.json [--png FILE.png] \\
        [--scenario S]... [--baseline NAME]... [--every N] [--episodes 16] [--seed 1000] \\
        [--export-best FILE.onnx]

A run's training curve (metrics.csv) is the sampled play of its training episodes, each
on its own seed; what a deployed policy does is the greedy play `uasnet eval` flies. This
exports each checkpoint (those at a multiple of N training episodes, and the last; default
every one) to ONNX, as `uasnet export RUN --checkpoint K` does, and plays the file on
`uasnet eval`'s episodes of each scenario (default: the run's own), so each point is the
figure `uasnet eval --policy FILE.onnx --episodes E --seed S` prints. The baselines
(policy names such as rstd and max_aoi) are played on the same episodes. The metric is the
mean AoI (s) on an AoI scenario and the packet loss per episode on a packet-loss one.

The JSON is rewritten (atomically) after every evaluation; a rerun with the same --out,
run and settings keeps what it holds and plays only what is missing, so a killed run
resumes and a run that has trained further is brought up to date. The PNG: the metric
(mean, and a band of +-1 sd over the episodes) against training episode, one line per
scenario; the run's training curve (trailing 40-episode mean) in grey; each baseline a
dashed line.

`--export-best FILE.onnx` also exports the checkpoint whose greedy play has the lowest
metric (the earliest of equals) on the one scenario played, and records it in the JSON as
`best`. The choice is made on the episodes of --seed, so a figure to report for the chosen
file comes from other episodes: choose on validation episodes (say --seed 2000), then play
the file with `uasnet eval --seed 1000` as every other policy is.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from policies.evaluate import run_episodes, summarise  # noqa: E402
from policies.learners import runs  # noqa: E402
from policies.learners.curves import moving_average  # noqa: E402
from policies.plots import save_png  # noqa: E402
from scenarios.errors import UserError  # noqa: E402
from scenarios.files import write_json  # noqa: E402
from scenarios.loader import load_scenario  # noqa: E402
from scenarios.schema import Problem, Scenario  # noqa: E402

FORMAT = "uasnet-checkpoint-curve/1"
WINDOW = 40
"""Episodes in the training curve's trailing mean."""


def metric(scenario: Scenario, log_summary: dict[str, Any]) -> dict[str, float]:
    """The evaluation's figure for `scenario`'s problem: mean and sd over its episodes."""
    if scenario.problem is Problem.AOI:
        aoi = log_summary["aoi"]
        return {"mean": aoi["mean_s"], "sd": aoi["mean_s_std"], "peak_aoi_s": aoi["peak_s"]}
    loss = log_summary["packet_loss"]
    return {"mean": loss["total"], "sd": loss["total_std"]}


def play(scenario: Scenario, policy: str, episodes: int, seed: int) -> dict[str, float]:
    """`uasnet eval`'s figures for `policy` (a file or a heuristic's name)."""
    return metric(scenario, summarise(run_episodes(scenario, policy, episodes, seed, False)))


def chosen_checkpoints(run_dir: Path, every: int) -> list[int]:
    """The run's checkpoints at a multiple of `every` episodes, and its newest."""
    found = runs.checkpoint_episodes(run_dir)
    if not found:
        raise UserError(f"{run_dir}: no checkpoints yet")
    return sorted({k for k in found if k % every == 0} | {found[-1]})


def training_costs(run_dir: Path) -> list[float]:
    """The training episodes' costs from metrics.csv, in episode order."""
    try:
        return [float(r["cost"]) for r in runs.read_metrics(run_dir)]
    except (KeyError, ValueError) as err:
        path = run_dir / "metrics.csv"
        raise UserError(f"{path}: cannot read the training curve ({err!r})") from None


def kept(previous: Any, header: dict[str, Any]) -> dict[str, Any]:
    """The entries of an earlier output worth keeping: those of the same run and settings,
    per scenario only where the scenario is unchanged."""
    if not isinstance(previous, dict) or {k: previous.get(k) for k in header} != header:
        return {}
    return {
        name: entry
        for name, entry in previous.get("scenarios", {}).items()
        if isinstance(entry, dict) and "scenario_hash" in entry
    }


def curve(
    run_dir: Path, scenarios: list[Scenario], baselines: list[str], every: int,
    episodes: int, seed: int, out: Path, progress: bool = True,
) -> dict[str, Any]:  # fmt: skip
    """Evaluate what is missing from `out` and return the whole report (written to `out`
    after each evaluation)."""
    spec = runs.read_run(run_dir)
    checkpoints = chosen_checkpoints(run_dir, every)
    header = {
        "format": FORMAT,
        "run_config_hash": spec.config_hash,
        "episodes": episodes,
        "seed": seed,
    }
    previous = None
    if out.is_file():
        try:
            previous = json.loads(out.read_text())
        except ValueError:
            previous = None  # not ours, or torn by hand: it is replaced
    entries = kept(previous, header)
    report: dict[str, Any] = {
        **header,
        "run_dir": str(run_dir),
        "algo": spec.algo,
        "training_seed": spec.seed,
        "training_scenario": spec.scenario.name,
        "training_cost_per_episode": training_costs(run_dir),
        "scenarios": {},
    }
    todo: list[tuple[Scenario, str, str]] = []
    for scenario in scenarios:
        digest = runs.scenario_hash(scenario)
        entry = entries.get(scenario.name, {})
        if entry.get("scenario_hash") != digest:
            entry = {}
        entry = {
            "scenario_hash": digest,
            "problem": str(scenario.problem),
            "checkpoints": dict(entry.get("checkpoints", {})),
            "baselines": dict(entry.get("baselines", {})),
        }
        report["scenarios"][scenario.name] = entry
        todo += [(scenario, "baselines", b) for b in baselines if b not in entry["baselines"]]
        todo += [(scenario, "checkpoints", str(k)) for k in checkpoints
                 if str(k) not in entry["checkpoints"]]  # fmt: skip
    write_json(out, report)
    with tempfile.TemporaryDirectory() as tmp:
        for scenario, kind, name in tqdm(todo, desc="evaluations", disable=not progress):
            if kind == "baselines":
                figures = play(scenario, name, episodes, seed)
            else:
                policy = Path(tmp) / f"episode_{name}.onnx"
                if not policy.is_file():
                    runs.export(run_dir, policy, int(name))
                figures = play(scenario, str(policy), episodes, seed)
            report["scenarios"][scenario.name][kind][name] = figures
            write_json(out, report)
    return report


def best_checkpoint(report: dict[str, Any]) -> tuple[int, float]:
    """The checkpoint (training episode) with the lowest mean on the report's one scenario,
    the earliest of equals, and that mean."""
    (entry,) = report["scenarios"].values()
    points = ((int(k), f["mean"]) for k, f in entry["checkpoints"].items())
    return min(points, key=lambda point: (point[1], point[0]))


def export_best(run_dir: Path, report: dict[str, Any], policy: Path, out: Path) -> int:
    """Export the best checkpoint to `policy` and record it in the report at `out`."""
    episode, mean = best_checkpoint(report)
    runs.export(run_dir, policy, episode)
    report["best"] = {"checkpoint": episode, "mean": mean, "policy": str(policy)}
    write_json(out, report)
    return episode


def draw(report: dict[str, Any], out: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4.8))
    costs = report["training_cost_per_episode"]
    if costs:
        ax.plot(np.arange(1, len(costs) + 1), moving_average(costs, WINDOW), color="0.6",
                label=f"training ({report['training_scenario']}, sampled)")  # fmt: skip
    problem = "aoi"
    for k, (name, entry) in enumerate(report["scenarios"].items()):
        problem = entry["problem"]
        points = sorted((int(e), f) for e, f in entry["checkpoints"].items())
        x = np.array([e for e, _ in points])
        mean = np.array([f["mean"] for _, f in points])
        sd = np.array([f["sd"] for _, f in points])
        ax.plot(x, mean, "o-", color=f"C{k}", markersize=3, label=f"greedy on {name}")
        ax.fill_between(x, mean - sd, mean + sd, color=f"C{k}", alpha=0.15)
        for j, (baseline, f) in enumerate(sorted(entry["baselines"].items())):
            style = ["--", ":", "-."][j % 3]
            ax.axhline(f["mean"], color=f"C{k}", linestyle=style, linewidth=1,
                       label=f"{baseline} on {name}")  # fmt: skip
    ax.set_xlabel("training episode")
    ax.set_ylabel("mean AoI (s)" if problem == "aoi" else "packet loss per episode")
    ax.set_title(
        f"{report['algo']} (training seed {report['training_seed']}): greedy policy per "
        f"checkpoint, {report['episodes']} evaluation episodes, seed {report['seed']}",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("run_dir", help="a `uasnet train` folder")
    ap.add_argument("--out", required=True, help="the JSON report (kept and extended on rerun)")
    ap.add_argument("--png", help="also draw the curve to this PNG")
    ap.add_argument("--scenario", action="append", default=[],
                    help="scenario to play (repeatable; default: the run's own)")  # fmt: skip
    ap.add_argument("--baseline", action="append", default=[],
                    help="a policy name (such as rstd) played on the same episodes")  # fmt: skip
    ap.add_argument("--every", type=int, default=1, help="only checkpoints at multiples of N")
    ap.add_argument("--episodes", type=int, default=16, help="evaluation episodes")
    ap.add_argument("--seed", type=int, default=1000, help="evaluation seed (uasnet eval's)")
    ap.add_argument("--export-best", metavar="FILE.onnx",
                    help="export the checkpoint with the best metric (one scenario)")  # fmt: skip
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    try:
        if args.episodes < 1:
            raise UserError(f"--episodes {args.episodes}: expected at least 1")
        if args.every < 1:
            raise UserError(f"--every {args.every}: expected at least 1")
        run_dir = Path(args.run_dir)
        spec = runs.read_run(run_dir)
        scenarios = [load_scenario(s) for s in args.scenario] or [spec.scenario]
        if args.export_best and len(scenarios) > 1:
            raise UserError(
                f"--export-best: chooses on one scenario, got {len(scenarios)} (--scenario)"
            )
        if args.export_best and Path(args.export_best).is_dir():
            raise UserError(f"--export-best {args.export_best}: is a folder; give a file path")
        report = curve(run_dir, scenarios, args.baseline, args.every, args.episodes,
                       args.seed, Path(args.out), not args.quiet)  # fmt: skip
        best = None
        if args.export_best:
            best = export_best(run_dir, report, Path(args.export_best), Path(args.out))
    except UserError as exc:
        print(f"checkpoint_curve: {exc}", file=sys.stderr)
        return 2
    if args.png:
        draw(report, Path(args.png))
    points = sum(len(e["checkpoints"]) for e in report["scenarios"].values())
    print(f"{points} checkpoint evaluations in {args.out}")
    if best is not None:
        print(f"best: checkpoint {best} ({report['best']['mean']:.4g}) -> {args.export_best}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
