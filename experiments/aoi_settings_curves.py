"""The thesis' settings one at a time on `mf_hppo` (docs/results.md, "Why the thesis'
configuration does not learn"), drawn from the runs kept in the raw figures:

    python experiments/aoi_settings_curves.py \\
        [--figures docs/figures] [--out docs/figures/aoi_paper_thesis_settings.png]

Left: each setting's training AoI per episode (the sampled training episodes), the mean of
its seeds' 20-episode trailing means. Right: each setting's greedy mean AoI on the
evaluation episodes, one dot per training seed and a bar at their mean, with RSTD and
max_aoi on the same episodes as lines. The runs come from
figures/aoi_paper_results.json (`thesis_settings_one_at_a_time_on_mf_hppo`): one entry per
(setting, seed), grouped by its `thesis_setting`.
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

WINDOW = 20
"""Episodes in the trailing mean."""
BLOCK = "thesis_settings_one_at_a_time_on_mf_hppo"
SCENARIO = "mfhppo_paper"


@dataclass
class Setting:
    """One thesis setting's runs, one per training seed."""

    label: str
    seeds: list[int] = field(default_factory=list)
    training_aoi_s: list[list[float]] = field(default_factory=list)
    greedy_aoi_s: list[float] = field(default_factory=list)


def settings(results: dict) -> list[Setting]:
    """The settings in the order their first run appears, each with its runs in seed order."""
    grouped: dict[str, Setting] = {}
    for run in results[BLOCK]["runs"].values():
        s = grouped.setdefault(run["thesis_setting"], Setting(run["thesis_setting"]))
        s.seeds.append(int(run["seed"]))
        s.training_aoi_s.append([float(x) for x in run["training_aoi_per_episode_s"]])
        s.greedy_aoi_s.append(float(run[f"greedy_{SCENARIO}"]["mean_aoi_s"]))
    for s in grouped.values():
        order = np.argsort(s.seeds, kind="stable")
        s.seeds = [s.seeds[k] for k in order]
        s.training_aoi_s = [s.training_aoi_s[k] for k in order]
        s.greedy_aoi_s = [s.greedy_aoi_s[k] for k in order]
    return list(grouped.values())


def mean_curve(curves: list[list[float]]) -> np.ndarray:
    """The seeds' trailing means, averaged over the episodes every seed has."""
    length = min(len(c) for c in curves)
    return np.mean([moving_average(c[:length], WINDOW) for c in curves], axis=0)


def draw(found: list[Setting], heuristics_s: dict[str, float], out: Path) -> int:
    """The figure; returns the number of runs drawn."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.8), width_ratios=[1.2, 1])
    for k, s in enumerate(found):
        curve = mean_curve(s.training_aoi_s)
        left.plot(np.arange(len(curve)), curve, color=f"C{k}", label=f"{s.label} ({len(s.seeds)})")
        right.bar(k, np.mean(s.greedy_aoi_s), color=f"C{k}", alpha=0.45)
        right.plot([k] * len(s.greedy_aoi_s), s.greedy_aoi_s, "o", color=f"C{k}", markersize=4)
    for name, style in (("rstd", ":"), ("max_aoi", "--")):
        if name in heuristics_s:
            for ax in (left, right):
                ax.axhline(heuristics_s[name], color="k", linestyle=style, linewidth=1)
            right.annotate(name, (len(found) - 0.5, heuristics_s[name]), fontsize=8,
                           va="bottom", ha="right")  # fmt: skip
    left.set_xlabel("training episode")
    left.set_ylabel("training AoI (s), trailing 20-episode mean")
    left.set_title(f"mf_hppo + one thesis setting on {SCENARIO} (number of seeds)", fontsize=10)
    left.legend(fontsize=7)
    right.set_xticks(range(len(found)), [s.label for s in found], rotation=35, ha="right",
                     fontsize=7)  # fmt: skip
    right.set_ylabel("greedy policy, mean AoI (s)")
    right.set_title("greedy policy at the last episode (dots: training seeds)", fontsize=10)
    for ax in (left, right):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_png(fig, out)
    return sum(len(s.seeds) for s in found)


def read(results: dict) -> tuple[list[Setting], dict[str, float]]:
    """The settings and RSTD's and max_aoi's mean AoI on the evaluation episodes."""
    evaluation = results.get("evaluation", {}).get(SCENARIO, {})
    heuristics_s = {h: float(evaluation[h]["mean_aoi_s"]) for h in ("rstd", "max_aoi")
                    if h in evaluation}  # fmt: skip
    return settings(results), heuristics_s


def main(argv: list[str] | None = None) -> int:
    return figure_main(__doc__, "aoi_paper_thesis_settings.png", BLOCK, read, draw, argv)


if __name__ == "__main__":
    raise SystemExit(main())
