"""The MADRL-SA results of docs/results.md (issue 10, part 6): train each learner on a
scenario for several seeds (`uasnet train`, resumable: a finished run is kept, a killed one
resumes), evaluate every learned policy and every heuristic on the same evaluation seeds
(`uasnet eval`, 16 episodes), and write the table (mean +- sd over training seeds x
evaluation episodes), the learning curves and the ablation as JSON, Markdown and PNG.

    python experiments/madrl_sa_table.py demo --episodes 400 --seeds 0,1,2 \
        --algos madrl_sa,madrl_sa_thesis,drl_sa --out results/madrl_sa_demo
    python experiments/madrl_sa_table.py demo --ablation --episodes 400 --seeds 0 \
        --out results/madrl_sa_demo_ablation
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from policies.learners.curves import plot_learning_curves  # noqa: E402
from scenarios.files import write_json, write_text  # noqa: E402

HEURISTICS = ("rsa", "chsa", "lqca")
EVAL_SEED = 1000
ABLATION = {
    "madrl_sa": {},
    "team_cost": {"cost_signal": "team"},
    "no_masking": {"mask_unreachable": False},
    "branching_head": {"head": "branching"},
    "no_double": {"double_dqn": False},
    "one_step": {"n_step": 1},
    "shared_parameters": {"share_parameters": True},
}
"""Each variant changes one switch of the default madrl_sa. (`batching` is not among them:
the per-sensor network is batched over the UAVs by construction, and for the mlp vmap and
the loop compute the same numbers; benchmarks/train_throughput.py times them.)"""


def uasnet(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "uasnet", *args], cwd=ROOT, check=True)


def train(scenario: str, algo: str, seed: int, episodes: int, run: Path, changes: dict) -> None:
    if (run / "policy.onnx").is_file():
        return
    cmd = ["train", scenario, "--algo", algo, "--episodes", str(episodes), "--seed", str(seed),
           "--out", str(run), "--device", "cpu", "--quiet"]  # fmt: skip
    if changes:
        cfg = run.parent / f"{run.name}.config.yaml"
        cfg.parent.mkdir(parents=True, exist_ok=True)
        cfg.write_text(yaml.safe_dump(changes))
        cmd += ["--config", str(cfg)]
    if (run / "config.json").is_file():
        cmd.append("--resume")
    uasnet(*cmd)


def evaluate(scenario: str, policy: str, episodes: int, out: Path) -> list[dict]:
    if not (out / "metrics.json").is_file():
        uasnet("eval", scenario, "--policy", policy, "--episodes", str(episodes),
               "--seed", str(EVAL_SEED), "--out", str(out), "--quiet")  # fmt: skip
    return json.loads((out / "metrics.json").read_text())["per_episode"]


def summary(episodes: list[dict]) -> dict:
    def stat(get) -> dict:
        v = np.array([get(e) for e in episodes], dtype=float)
        return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0}

    return {
        "n": len(episodes),
        "total": stat(lambda e: e["packet_loss"]["total"]),
        "fading": stat(lambda e: e["packet_loss"]["fading"]),
        "overflow": stat(lambda e: e["packet_loss"]["overflow"]),
    }


def wall_s(run: Path) -> float:
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    return float(rows[-1]["wall_s"]) if rows else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("scenario")
    ap.add_argument("--episodes", type=int, default=400, help="training episodes per run")
    ap.add_argument("--seeds", default="0,1,2", help="training seeds")
    ap.add_argument("--algos", default="madrl_sa,madrl_sa_thesis,drl_sa")
    ap.add_argument("--eval-episodes", type=int, default=16)
    ap.add_argument("--ablation", action="store_true", help="the madrl_sa switches instead")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    out = Path(args.out)
    seeds = [int(s) for s in args.seeds.split(",")]
    variants = (
        {name: ("madrl_sa", changes) for name, changes in ABLATION.items()}
        if args.ablation
        else {a: (a, {}) for a in args.algos.split(",")}
    )
    rows: dict[str, dict] = {}
    curves: dict[str, list[float]] = {}
    for name, (algo, changes) in variants.items():
        episodes, walls = [], []
        seed_curves: list[list[float]] = []
        for seed in seeds:
            run = out / "runs" / f"{name}_s{seed}"
            train(args.scenario, algo, seed, args.episodes, run, changes)
            episodes += evaluate(args.scenario, str(run / "policy.onnx"), args.eval_episodes,
                                 out / "eval" / f"{name}_s{seed}")  # fmt: skip
            walls.append(wall_s(run))
            costs = [float(r["cost"]) for r in csv.DictReader((run / "metrics.csv").open())]
            seed_curves.append(costs)
        n = min(len(c) for c in seed_curves)
        curves[name] = np.mean([c[:n] for c in seed_curves], axis=0).tolist()
        rows[name] = {**summary(episodes), "train_wall_s": walls, "algo": algo, "changes": changes}
    if not args.ablation:
        for h in HEURISTICS:
            rows[h] = summary(evaluate(args.scenario, h, args.eval_episodes, out / "eval" / h))
    write_json(out / "results.json", {"scenario": args.scenario, "seeds": seeds,
                                      "train_episodes": args.episodes, "eval_seed": EVAL_SEED,
                                      "rows": rows})  # fmt: skip
    plot_learning_curves(curves, out / "learning_curves.png",
                         f"{args.scenario}: cost per training episode (mean of seeds "
                         f"{', '.join(map(str, seeds))})",
                         "packet loss per episode")  # fmt: skip
    lines = ["| policy | packet loss | fading | overflow | training wall time (s) |",
             "|---|---|---|---|---|"]  # fmt: skip
    for name, r in rows.items():
        wall = ", ".join(f"{w:.0f}" for w in r.get("train_wall_s", [])) or "-"
        lines.append(
            f"| {name} | {r['total']['mean']:.1f} ± {r['total']['sd']:.1f} | "
            f"{r['fading']['mean']:.1f} ± {r['fading']['sd']:.1f} | "
            f"{r['overflow']['mean']:.1f} ± {r['overflow']['sd']:.1f} | {wall} |"
        )
    write_text(out / "table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
