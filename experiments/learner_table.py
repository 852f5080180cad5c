"""The learners' results of docs/results.md (issues 10 and 11): train each algorithm on a
scenario for several seeds (`uasnet train`, resumable: a finished run is kept, a killed one
resumes), evaluate every learned policy and every heuristic of the scenario's problem on the
same evaluation seeds (`uasnet eval`, 16 episodes), and write the table (mean +- sd over
training seeds x evaluation episodes), the learning curves and the ablation as JSON,
Markdown and PNG.

    python experiments/learner_table.py demo --episodes 1000 --seeds 0,1,2 \
        --algos madrl_sa,madrl_sa_thesis,drl_sa --out results/madrl_sa_demo
    python experiments/learner_table.py demo --ablation --episodes 1000 --seeds 0,1,2 \
        --out results/madrl_sa_demo_ablation
    python experiments/learner_table.py aoi_demo --episodes 800 --seeds 0,1,2 \
        --algos mf_hppo,mf_hppo_no_lstm,ppo,madqn \
        --variant mf_hppo_clip03 mf_hppo clip=0.3 --out results/aoi_demo

A variant (`--variant NAME ALGO FIELD=VALUE ...`, repeatable) is an algorithm with config
fields changed (values read as YAML); `--config FILE` changes fields of every learned row.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from policies.learners.curves import plot_learning_curves  # noqa: E402
from policies.learners.runs import COST_LABEL, read_config_file, read_metrics  # noqa: E402
from scenarios.errors import UserError  # noqa: E402
from scenarios.files import write_json, write_text  # noqa: E402
from scenarios.loader import load_scenario  # noqa: E402
from scenarios.schema import Problem  # noqa: E402

HEURISTICS = {Problem.PACKET_LOSS: ("rsa", "chsa", "lqca"), Problem.AOI: ("rstd", "max_aoi")}
EVAL_SEED = 1000
ABLATION: dict[Problem, dict[str, tuple[str, dict[str, Any]]]] = {
    Problem.PACKET_LOSS: {
        "madrl_sa": ("madrl_sa", {}),
        "team_cost": ("madrl_sa", {"cost_signal": "team"}),
        "no_masking": ("madrl_sa", {"mask_unreachable": False}),
        "idling_allowed": ("madrl_sa", {"work_conserving": False}),
        "branching_head": ("madrl_sa", {"head": "branching"}),
        "no_double": ("madrl_sa", {"double_dqn": False}),
        "one_step": ("madrl_sa", {"n_step": 1}),
        "own_networks": ("madrl_sa", {"share_parameters": False}),
    },
    Problem.AOI: {
        "mf_hppo": ("mf_hppo", {}),
        "no_lstm": ("mf_hppo", {"lstm": False}),
        "ppo": ("mf_hppo", {"lstm": False, "mean_field": False}),
        "team_reward": ("mf_hppo", {"reward_signal": "team"}),
        "separate_ratios": ("mf_hppo", {"joint_ratio": False}),
        "no_value_norm": ("mf_hppo", {"value_norm": False}),
        "shared_parameters": ("mf_hppo", {"share_parameters": True}),
    },
}
"""Each variant changes one switch of the problem's default learner. (`batching` is not among
them: vmap and the loop compute the same numbers; benchmarks/train_throughput.py times them.)"""


def summary(problem: Problem, episodes: list[dict]) -> dict:
    def stat(get) -> dict:
        v = np.array([get(e) for e in episodes], dtype=float)
        return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0}

    if problem is Problem.AOI:
        return {
            "n": len(episodes),
            "aoi_mean_s": stat(lambda e: e["aoi"]["mean_s"]),
            "aoi_peak_s": stat(lambda e: e["aoi"]["peak_s"]),
        }
    return {
        "n": len(episodes),
        "total": stat(lambda e: e["packet_loss"]["total"]),
        "fading": stat(lambda e: e["packet_loss"]["fading"]),
        "overflow": stat(lambda e: e["packet_loss"]["overflow"]),
    }


COLUMNS = {
    Problem.PACKET_LOSS: (("packet loss", "total"), ("fading", "fading"), ("overflow", "overflow")),
    Problem.AOI: (("mean AoI (s)", "aoi_mean_s"), ("peak AoI (s)", "aoi_peak_s")),
}


def uasnet(*args: str) -> None:
    """Its own error message is already on stderr when it fails."""
    code = subprocess.run([sys.executable, "-m", "uasnet", *args], cwd=ROOT).returncode
    if code != 0:
        raise UserError(f"`uasnet {' '.join(args)}` ended with exit status {code}")


def train(scenario: str, algo: str, seed: int, episodes: int, run: Path, changes: dict) -> None:
    """`changes`: config fields set by a file beside the run (none: the preset)."""
    if (run / "policy.onnx").is_file():
        return
    cmd = ["train", scenario, "--algo", algo, "--episodes", str(episodes), "--seed", str(seed),
           "--out", str(run), "--device", "cpu", "--quiet"]  # fmt: skip
    if changes:
        cfg = run.parent / f"{run.name}.config.yaml"
        write_text(cfg, yaml.safe_dump(changes))
        cmd += ["--config", str(cfg)]
    if (run / "config.json").is_file():
        cmd.append("--resume")
    uasnet(*cmd)


def evaluate(scenario: str, policy: str, episodes: int, out: Path) -> list[dict]:
    if not (out / "metrics.json").is_file():
        uasnet("eval", scenario, "--policy", policy, "--episodes", str(episodes),
               "--seed", str(EVAL_SEED), "--out", str(out), "--quiet")  # fmt: skip
    return json.loads((out / "metrics.json").read_text())["per_episode"]


def wall_s(run: Path) -> float:
    rows = read_metrics(run)
    return float(rows[-1]["wall_s"]) if rows else 0.0


def parse_variant(spec: list[str]) -> tuple[str, str, dict[str, Any]]:
    if len(spec) < 2:
        raise UserError(f"--variant needs NAME ALGO [FIELD=VALUE ...], got {spec}")
    name, algo, *pairs = spec
    changes: dict[str, Any] = {}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        if not eq:
            raise UserError(f"--variant {name}: expected FIELD=VALUE, got {pair!r}")
        changes[key] = yaml.safe_load(value)
    return name, algo, changes


def parse_seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",")]
    except ValueError:
        raise UserError(f"--seeds {text!r}: expected comma-separated integers") from None
    return seeds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("scenario")
    ap.add_argument("--episodes", type=int, default=400, help="training episodes per run")
    ap.add_argument("--seeds", default="0,1,2", help="training seeds")
    ap.add_argument("--algos", default="", help="comma-separated algorithms, each a row")
    ap.add_argument("--variant", nargs="+", action="append", default=[], metavar="ARG",
                    help="NAME ALGO FIELD=VALUE ...: a row, ALGO with fields changed")  # fmt: skip
    ap.add_argument("--config", help="YAML file of config fields changed in every learned row")
    ap.add_argument("--eval-episodes", type=int, default=16)
    ap.add_argument("--ablation", action="store_true", help="the default learner's switches")
    ap.add_argument("--no-heuristics", action="store_true")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    try:
        table(args)
    except UserError as exc:
        print(f"learner_table: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


def table(args: argparse.Namespace) -> None:
    out = Path(args.out)
    seeds = parse_seeds(args.seeds)
    problem = load_scenario(args.scenario).problem
    common = read_config_file(args.config) if args.config else {}
    variants: dict[str, tuple[str, dict[str, Any]]] = (
        dict(ABLATION[problem])
        if args.ablation
        else {a: (a, {}) for a in args.algos.split(",") if a}
    )
    for spec in args.variant:
        name, algo, changes = parse_variant(spec)
        variants[name] = (algo, changes)
    rows: dict[str, dict] = {}
    curves: dict[str, list[float]] = {}
    for name, (algo, changes) in variants.items():
        changes = {**common, **changes}
        episodes, walls = [], []
        seed_curves: list[list[float]] = []
        for seed in seeds:
            run = out / "runs" / f"{name}_s{seed}"
            train(args.scenario, algo, seed, args.episodes, run, changes)
            episodes += evaluate(args.scenario, str(run / "policy.onnx"), args.eval_episodes,
                                 out / "eval" / f"{name}_s{seed}")  # fmt: skip
            walls.append(wall_s(run))
            seed_curves.append([float(r["cost"]) for r in read_metrics(run)])
        n = min(len(c) for c in seed_curves)
        curves[name] = np.mean([c[:n] for c in seed_curves], axis=0).tolist()
        rows[name] = {**summary(problem, episodes), "train_wall_s": walls, "algo": algo,
                      "changes": changes}  # fmt: skip
    if not (args.ablation or args.no_heuristics):
        for h in HEURISTICS[problem]:
            rows[h] = summary(
                problem, evaluate(args.scenario, h, args.eval_episodes, out / "eval" / h)
            )
    write_json(out / "results.json", {"scenario": args.scenario, "seeds": seeds,
                                      "train_episodes": args.episodes, "eval_seed": EVAL_SEED,
                                      "rows": rows})  # fmt: skip
    plot_learning_curves(curves, out / "learning_curves.png",
                         f"{args.scenario}: cost per training episode (mean of seeds "
                         f"{', '.join(map(str, seeds))})",
                         COST_LABEL[problem])  # fmt: skip
    cols = COLUMNS[problem]
    lines = ["| policy | " + " | ".join(c for c, _ in cols) + " | training wall time (s) |",
             "|---|" + "---|" * len(cols) + "---|"]  # fmt: skip
    for name, r in rows.items():
        wall = ", ".join(f"{w:.0f}" for w in r.get("train_wall_s", [])) or "-"
        cells = " | ".join(f"{r[k]['mean']:.2f} ± {r[k]['sd']:.2f}" for _, k in cols)
        lines.append(f"| {name} | {cells} | {wall} |")
    write_text(out / "table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    raise SystemExit(main())
