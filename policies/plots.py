"""Result plots (matplotlib, PNG, written atomically)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from policies.evaluate import EpisodeLog
from scenarios.files import atomic_path
from scenarios.schema import Problem, Scenario


def save_png(fig: plt.Figure, target: Path) -> None:
    """Write `fig` to `target` as PNG in one rename, then close it."""
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)


def draw_trajectories(
    ax: plt.Axes, log: EpisodeLog, scenario: Scenario, episode: int = 0, legend: bool = True
) -> None:
    """UAV tracks of one episode over the sensor field on `ax` (east right, north up)."""
    s = log.sensor_ne_m
    ax.scatter(s[:, 1], s[:, 0], s=14, c="0.35", marker="s", label="sensors", zorder=2)
    pos = log.positions_ned_m[episode]
    colours = plt.cm.tab20(np.linspace(0, 1, max(pos.shape[1], 2)))
    for i in range(pos.shape[1]):
        ax.plot(pos[:, i, 1], pos[:, i, 0], lw=1.2, color=colours[i], zorder=3)
        ax.plot(pos[0, i, 1], pos[0, i, 0], "o", ms=4, color=colours[i], zorder=4)
    if log.waypoints_ne_m is not None:
        for i, wp in enumerate(log.waypoints_ne_m):
            ax.plot(wp[:, 1], wp[:, 0], "x", ms=3, color=colours[i], alpha=0.5, zorder=1)
    n, e = scenario.area.size_m
    ax.set_xlim(0, e)
    ax.set_ylim(0, n)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    if legend:
        ax.legend(loc="upper right", fontsize=8)


def plot_trajectories(log: EpisodeLog, scenario: Scenario, target: Path, episode: int = 0) -> None:
    """UAV tracks of one episode over the sensor field (east right, north up)."""
    fig, ax = plt.subplots(figsize=(6.5, 6.0))
    draw_trajectories(ax, log, scenario, episode)
    ax.set_title(f"{scenario.name}: UAV tracks, episode {episode} (o = start)")
    save_png(fig, target)


def plot_trajectory_panels(
    panels: list[tuple[EpisodeLog, Scenario, str]], target: Path, title: str, episode: int = 0
) -> None:
    """One panel of UAV tracks per (log, scenario, panel title), side by side (the thesis'
    Fig. 5: the same policy over several sensor layouts)."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 5.4), squeeze=False)
    for k, (ax, (log, scenario, name)) in enumerate(zip(axes[0], panels, strict=True)):
        draw_trajectories(ax, log, scenario, episode, legend=k == 0)
        ax.set_title(name, fontsize=10)
    fig.suptitle(title)
    save_png(fig, target)


def plot_costs(log: EpisodeLog, scenario: Scenario, target: Path, label: str) -> None:
    """Per-frame cost, mean over episodes: packet loss by component, and AoI."""
    pf = log.per_frame
    frames = np.arange(pf["generated"].shape[1])
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    ax = axes[0]
    ax.stackplot(
        frames,
        pf["fading_loss"].mean(axis=0),
        pf["overflow"].mean(axis=0),
        labels=["fading (failed transmissions)", "overflow (dropped packets)"],
        alpha=0.8,
    )
    ax.set_ylabel("cost / frame")
    ax.set_title(
        f"{scenario.name} under {label}: per-frame cost, mean of {len(log.seeds)} episodes"
    )
    ax.legend(loc="upper left", fontsize=8)
    ax = axes[1]
    ax.plot(frames, pf["aoi_mean_s"].mean(axis=0), label="mean AoI")
    ax.plot(frames, pf["aoi_max_s"].mean(axis=0), label="max AoI", alpha=0.6)
    ax.set_ylabel("AoI (s)")
    ax.set_xlabel(f"frame ({scenario.time.dt_frame_s:g} s)")
    ax.legend(loc="upper left", fontsize=8)
    if scenario.problem is Problem.AOI:
        axes[1].set_title("objective of this scenario: mean AoI")
    else:
        axes[0].set_title(axes[0].get_title() + "\nobjective: fading + overflow", fontsize=9)
    save_png(fig, target)
