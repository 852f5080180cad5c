"""The learning curves of the packet-loss learners on madrl_sa_paper (docs/results.md, "The
paper scenario at a reduced budget" and "... at the thesis' budget"), drawn from the
training costs kept in the raw figures:

    python experiments/paper_learning_curves.py [--budget reduced|thesis] \\
        [--figures docs/figures] [--out FILE.png]

`--budget reduced` (the default) draws the 400-episode runs at a quarter of the replay ratio
and the earlier variants, to docs/figures/madrl_sa_paper_learning_curves.png; `--budget
thesis` the 1,000-episode runs at the presets' own ratio, MADRL-SA against DRL-SA, to
docs/figures/madrl_sa_paper_thesis_budget_learning_curves.png. Each run's cost per training
episode is drawn as its trailing mean (20 episodes, 40 at the thesis' budget; seed 0 also
faint, unsmoothed); a variant's seeds share a colour, seed 1 dashed, seed 2 dotted. The
runs come from figures/madrl_sa_work_conserving.json (`madrl_sa_paper`) and, for the runs
before `work_conserving`, figures/madrl_sa_paper_results.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from policies.learners.curves import moving_average  # noqa: E402
from policies.plots import save_png  # noqa: E402

WINDOW = {"reduced": 20, "thesis": 40}
"""Episodes in the trailing mean, by budget."""

VARIANTS = [  # label, its seeds' label, colour, the run of each seed (file, key) in seed order
    ("MADRL-SA, work-conserving, additive head (today's preset)", "MADRL-SA, additive head", "C0",
     [("wc", "work_conserving_additive_head"), ("wc", "work_conserving_additive_head_seed_1"),
      ("wc", "work_conserving_additive_head_seed_2")]),
    ("DRL-SA, work-conserving, additive head (today's preset)", "DRL-SA, additive head", "C1",
     [("wc", "drl_sa_additive_head"), ("wc", "drl_sa_additive_head_seed_1"),
      ("wc", "drl_sa_additive_head_seed_2")]),
    ("MADRL-SA, work-conserving, branching head", "MADRL-SA, branching head", "C2",
     [("wc", "work_conserving_branching_head"), ("wc", "work_conserving_branching_head_seed_1")]),
    ("MADRL-SA, work-conserving, flat head", "MADRL-SA, flat head", "C3",
     [("wc", "work_conserving"), ("wc", "work_conserving_seed_1")]),
    ("DRL-SA, work-conserving, flat head", "", "C4", [("wc", "drl_sa")]),
    ("MADRL-SA, idling allowed, flat head", "", "C5", [("paper", "madrl_sa")]),
    ("DRL-SA, idling allowed (200 of 400)", "", "C6", [("paper", "drl_sa")]),
    ("MADRL-SA, team cost (128 of 200)", "", "C7", [("paper", "madrl_sa_team_cost")]),
]  # fmt: skip
THESIS_BUDGET = [  # the same, for the 1,000-episode runs
    ("MADRL-SA (madrl_sa)", "MADRL-SA", "C0",
     [("wc", "thesis_budget_seed_0"), ("wc", "thesis_budget_seed_1"),
      ("wc", "thesis_budget_seed_2")]),
    ("DRL-SA (drl_sa)", "DRL-SA", "C1",
     [("wc", "drl_sa_thesis_budget_seed_0"), ("wc", "drl_sa_thesis_budget_seed_1"),
      ("wc", "drl_sa_thesis_budget_seed_2")]),
]  # fmt: skip
TITLES = {
    "reduced": "madrl_sa_paper, quarter replay ratio: cost per training episode",
    "thesis": "madrl_sa_paper, the thesis' 1,000 episodes: cost per training episode",
}
DEFAULT_OUT = {
    "reduced": "madrl_sa_paper_learning_curves.png",
    "thesis": "madrl_sa_paper_thesis_budget_learning_curves.png",
}
STYLES = ["-", "--", ":"]


def curves(figures: Path) -> dict[str, dict[str, list[float]]]:
    """file ("wc" or "paper") -> run key -> cost per training episode, for every run that has
    one."""
    wc = json.loads((figures / "madrl_sa_work_conserving.json").read_text())["madrl_sa_paper"]
    paper = json.loads((figures / "madrl_sa_paper_results.json").read_text())
    return {
        "wc": {
            k: v["training_cost_per_episode"]
            for k, v in wc.items()
            if isinstance(v, dict) and "training_cost_per_episode" in v
        },
        "paper": paper["training_cost_per_episode"],
    }


def draw(runs: dict[str, dict[str, list[float]]], out: Path, budget: str = "reduced") -> int:
    """The figure of `budget`'s runs; returns the number of runs drawn."""
    fig, ax = plt.subplots(figsize=(11, 4.6))
    drawn = 0
    for label, seeds_label, colour, seeds in VARIANTS if budget == "reduced" else THESIS_BUDGET:
        for seed, (file, key) in enumerate(seeds):
            cost = runs[file].get(key)
            if cost is None:
                continue
            x = np.arange(len(cost))
            if seed == 0:
                ax.plot(x, cost, color=colour, alpha=0.2, linewidth=0.8)
            name = label if seed == 0 else f"{seeds_label}, seed {seed}"
            ax.plot(
                x,
                moving_average(cost, WINDOW[budget]),
                color=colour,
                linestyle=STYLES[seed],
                label=name,
            )
            drawn += 1
    ax.set_xlabel("episode")
    ax.set_ylabel("packet loss per episode")
    ax.set_title(f"{TITLES[budget]} (seed 0; dashed: seed 1; dotted: seed 2)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    fig.tight_layout()
    save_png(fig, out)
    return drawn


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures"), help="raw figures folder")
    ap.add_argument("--budget", choices=sorted(TITLES), default="reduced",
                    help="the 400-episode runs (reduced) or the 1,000-episode ones")  # fmt: skip
    ap.add_argument("--out", help="the PNG (default: docs/figures/, named by the budget)")
    args = ap.parse_args(argv)
    figures = Path(args.figures)
    out = Path(args.out or ROOT / "docs" / "figures" / DEFAULT_OUT[args.budget])
    try:
        runs = curves(figures)
    except (OSError, KeyError, ValueError) as err:
        print(f"error: {figures}: cannot read the raw figures ({err})", file=sys.stderr)
        return 2
    print(f"{draw(runs, out, args.budget)} runs drawn to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
