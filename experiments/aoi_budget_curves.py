"""The AoI learners at the thesis' budget of 3,000 episodes on mfhppo_paper (docs/results.md,
"MF-HPPO at the thesis' budget"), drawn from the runs kept in the raw figures:

    python experiments/aoi_budget_curves.py \\
        [--figures docs/figures] [--out docs/figures/aoi_paper_3000_learning_curves.png]

Left: each algorithm's training AoI per episode (the sampled training episodes on the
uniform layout), the mean of its seeds' 40-episode trailing means, and faint, the mean of
its seeds unsmoothed. Right: the greedy policy at episode 3,000 on the evaluation episodes of
each layout, a bar at the mean of the training seeds and a dot per seed, with max_aoi on the
same episodes as a dashed line over each layout. The runs come from
figures/aoi_paper_results.json (`mf_hppo_at_3000_episodes`): one entry per (algorithm, seed),
grouped by its `algo`.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from experiments.raw_figures import figure_main  # noqa: E402
from policies.learners.curves import moving_average  # noqa: E402
from policies.plots import save_png  # noqa: E402

WINDOW = 40
"""Episodes in the trailing mean."""
BLOCK = "mf_hppo_at_3000_episodes"
LAYOUTS = ("mfhppo_paper", "mfhppo_normal", "mfhppo_square")
LAYOUT_LABELS = ("uniform", "normal", "square")


@dataclass
class Learner:
    """One algorithm's runs, one per training seed, in seed order."""

    algo: str
    seeds: list[int] = field(default_factory=list)
    training_aoi_s: list[list[float]] = field(default_factory=list)
    greedy_aoi_s: dict[str, list[float]] = field(default_factory=dict)


def learners(results: dict) -> list[Learner]:
    """The algorithms in the order their first run appears."""
    grouped: dict[str, Learner] = {}
    for run in results[BLOCK]["runs"].values():
        ln = grouped.setdefault(run["algo"], Learner(run["algo"]))
        ln.seeds.append(int(run["seed"]))
        ln.training_aoi_s.append([float(x) for x in run["training_aoi_per_episode_s"]])
        for layout in LAYOUTS:
            ln.greedy_aoi_s.setdefault(layout, []).append(
                float(run[f"greedy_{layout}"]["mean_aoi_s"])
            )
    for ln in grouped.values():
        order = [int(k) for k in np.argsort(ln.seeds, kind="stable")]
        ln.seeds = [ln.seeds[k] for k in order]
        ln.training_aoi_s = [ln.training_aoi_s[k] for k in order]
        ln.greedy_aoi_s = {lay: [v[k] for k in order] for lay, v in ln.greedy_aoi_s.items()}
    return list(grouped.values())


def mean_curves(curves: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """The seeds' mean per episode and the mean of their trailing means, over the episodes
    every seed has."""
    length = min(len(c) for c in curves)
    raw = np.mean([c[:length] for c in curves], axis=0)
    smooth = np.mean([moving_average(c[:length], WINDOW) for c in curves], axis=0)
    return raw, smooth


def seeds_label(seeds: list[int]) -> str:
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    return "mean of seeds " + ", ".join(str(s) for s in seeds)


def draw(found: list[Learner], max_aoi_s: dict[str, float], out: Path) -> int:
    """The figure; returns the number of runs drawn."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.8), width_ratios=[1.3, 1])
    width = 0.8 / len(found)
    for k, ln in enumerate(found):
        raw, smooth = mean_curves(ln.training_aoi_s)
        x = np.arange(len(raw))
        left.plot(x, raw, color=f"C{k}", alpha=0.15, linewidth=0.7)
        left.plot(x, smooth, color=f"C{k}", label=f"{ln.algo}, {seeds_label(ln.seeds)}")
        for j, layout in enumerate(LAYOUTS):
            values = ln.greedy_aoi_s[layout]
            pos = j + (k - (len(found) - 1) / 2) * width
            right.bar(pos, np.mean(values), width * 0.9, color=f"C{k}", alpha=0.45,
                      label=ln.algo if j == 0 else None)  # fmt: skip
            right.plot([pos] * len(values), values, "o", color=f"C{k}", markersize=3.5)
    for j, layout in enumerate(LAYOUTS):
        if layout in max_aoi_s:
            right.hlines(max_aoi_s[layout], j - 0.45, j + 0.45, colors="k", linestyles="--",
                         linewidth=1, label="max_aoi" if j == 0 else None)  # fmt: skip
    left.set_xlabel("training episode")
    left.set_ylabel(f"training AoI (s), trailing {WINDOW}-episode mean")
    left.set_title("mfhppo_paper, 3,000 training episodes", fontsize=10)
    left.legend(fontsize=8)
    right.set_xticks(range(len(LAYOUTS)), LAYOUT_LABELS)
    right.set_ylabel("greedy policy at episode 3,000, mean AoI (s)")
    right.set_title("16 evaluation episodes per layout (dots: training seeds)", fontsize=10)
    right.legend(fontsize=7, loc="upper left")
    lowest = min(min(min(v) for v in ln.greedy_aoi_s.values()) for ln in found)
    right.set_ylim(bottom=max(0.0, min(lowest, *max_aoi_s.values()) - 1.0))
    for ax in (left, right):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_png(fig, out)
    return sum(len(ln.seeds) for ln in found)


def read(results: dict) -> tuple[list[Learner], dict[str, float]]:
    """The learners and max_aoi's mean AoI on each layout's evaluation episodes."""
    evaluation = results.get("evaluation", {})
    max_aoi_s = {lay: float(evaluation[lay]["max_aoi"]["mean_aoi_s"]) for lay in LAYOUTS
                 if "max_aoi" in evaluation.get(lay, {})}  # fmt: skip
    return learners(results), max_aoi_s


def main(argv: list[str] | None = None) -> int:
    return figure_main(__doc__, "aoi_paper_3000_learning_curves.png", BLOCK, read, draw, argv)


if __name__ == "__main__":
    raise SystemExit(main())
