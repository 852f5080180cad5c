"""An experiment's figure (PNG): a metric against a sweep field, learning curves, or UAV
tracks per trial with their speeds."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from policies.evaluate import EpisodeLog
from policies.learners.curves import moving_average
from policies.plots import draw_trajectories
from scenarios.files import atomic_path
from scenarios.loader import scenario_from_dict
from uasnet.experiment.aggregate import mean_sd, spread_values
from uasnet.experiment.grid import Plan
from uasnet.experiment.trial import TRIAL, read_json

LABELS = {
    "packet_loss": "packet loss per episode",
    "fading": "fading loss per episode",
    "overflow": "overflow per episode",
    "overflow_rate": "overflow rate",
    "delivered": "packets delivered per episode",
    "aoi_mean_s": "mean AoI (s)",
    "aoi_peak_s": "peak AoI (s)",
    "sensor_energy_j": "sensor energy per episode (J)",
    "uav_energy_j": "UAV energy per episode (J)",
    "cost": "training cost per episode",
}


def _series_label(plan: Plan, cell: dict[str, Any]) -> str:
    return ", ".join(
        str(cell[f]) if f == "policy" else f"{f.split('.')[-1]}={cell[f]}"
        for f in plan.experiment.figure.series
    )


def _title(plan: Plan) -> str:
    ex = plan.experiment
    scale = "" if plan.budget_scale == 1.0 else f" (budget x{plan.budget_scale:g})"
    if plan.seeds != ex.seeds:
        scale += f" (seeds {', '.join(map(str, plan.seeds))} of {len(ex.seeds)})"
    return (ex.figure.title or ex.name) + scale


def _save(fig: Any, target: Path) -> Path:
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return target


def _line(plan: Plan, entries: list[dict[str, Any]], target: Path) -> Path:
    fig_spec = plan.experiment.figure
    x_field, y = fig_spec.x, fig_spec.y.value
    assert x_field is not None
    series: dict[str, list[tuple[Any, float, float]]] = {}
    for e in entries:
        mu, sd = mean_sd(spread_values(e, y))
        series.setdefault(_series_label(plan, e["cell"]), []).append((e["cell"][x_field], mu, sd))
    fig, ax = plt.subplots(figsize=(7, 4.4))
    for label, points in series.items():
        points.sort(key=lambda p: p[0])
        xs = [p[0] for p in points]
        numeric = all(isinstance(x, int | float) for x in xs)
        pos = xs if numeric else list(range(len(xs)))
        ax.errorbar(pos, [p[1] for p in points], yerr=[p[2] for p in points], marker="o",
                    capsize=3, label=label)  # fmt: skip
        if not numeric:
            ax.set_xticks(pos, [str(x) for x in xs])
    ax.set_xlabel(x_field)
    ax.set_ylabel(LABELS[y])
    ax.set_title(_title(plan))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, target)


def _curve(plan: Plan, entries: list[dict[str, Any]], target: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4.4))
    for e in entries:
        curve = e["curve"]
        if not curve:
            continue
        x = np.arange(len(curve))
        (line,) = ax.plot(x, moving_average(curve, max(1, len(curve) // 20)),
                          label=_series_label(plan, e["cell"]))  # fmt: skip
        ax.plot(x, curve, color=line.get_color(), alpha=0.15, lw=0.8)
    ax.set_xlabel("training episode")
    ax.set_ylabel(LABELS["cost"] + " (mean of the seeds)")
    ax.set_title(_title(plan))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, target)


def _trajectories(plan: Plan, store: Path, entries: list[dict[str, Any]], target: Path) -> Path:
    n = len(entries)
    fig, axes = plt.subplots(2, n, figsize=(5.2 * n, 8.0), squeeze=False,
                             gridspec_kw={"height_ratios": [3, 1]})  # fmt: skip
    for k, e in enumerate(entries):
        key = e["trials"][0]
        record = read_json(store / key / TRIAL)
        data = dict(record["scenario"])
        data.pop("source_dir", None)
        scenario = scenario_from_dict(data, source=str(store / key / TRIAL))
        with np.load(store / key / "trajectory.npz") as npz:
            positions = npz["positions_ned_m"].astype(float)
            waypoints = npz["waypoints_ne_m"] if npz["waypoints_ne_m"].size else None
            log = EpisodeLog(
                policy=str(e["cell"]["policy"]), seeds=[0],
                positions_ned_m=positions[None], sensor_ne_m=npz["sensor_ne_m"],
                waypoints_ne_m=waypoints,
            )  # fmt: skip
        draw_trajectories(axes[0][k], log, scenario, 0, legend=k == 0)
        axes[0][k].set_title(_series_label(plan, e["cell"]), fontsize=10)
        dt = scenario.time.dt_frame_s
        speed = np.linalg.norm(np.diff(positions[:, :, :2], axis=0), axis=-1) / dt
        t = np.arange(speed.shape[0]) * dt
        colours = plt.cm.tab20(np.linspace(0, 1, max(speed.shape[1], 2)))  # as the tracks
        for i in range(speed.shape[1]):
            axes[1][k].plot(t, speed[:, i], lw=0.8, color=colours[i])
        axes[1][k].set_xlabel("time (s)")
        axes[1][k].set_ylabel("horizontal speed (m/s)")
        axes[1][k].grid(alpha=0.3)
    fig.suptitle(_title(plan) + ": UAV tracks (o = start) and speeds, evaluation episode 0")
    return _save(fig, target)


def draw(plan: Plan, store: Path, entries: list[dict[str, Any]], target: Path) -> Path:
    kind = plan.experiment.figure.kind
    if kind == "line":
        return _line(plan, entries, target)
    if kind == "curve":
        return _curve(plan, entries, target)
    return _trajectories(plan, store, entries, target)
