"""Does every decision matter? Cost vs cruise speed and vs modulation (docs/model.md section 10).

A simple greedy scheduler (best measured channel in range, like CHSA) flies the
packet-loss scenario at each fixed speed level with each fixed modulation; the
sweep reports the fading and overflow parts of the cost for every pair. If a
decision dimension stops changing the cost, the model or its defaults are wrong.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from tqdm import tqdm

from scenarios.schema import Problem, Scenario
from sitl.model.interface import NO_SENSOR, Action
from sitl.model.seeds import episode_seeds
from sitl.model.world import World


def sweep_speed_modulation(
    scenario: Scenario, episodes: int, seed: int, progress: bool = True
) -> dict[str, Any]:
    """Mean per-episode fading loss, overflow and deliveries for every (modulation, speed)."""
    if scenario.problem is not Problem.PACKET_LOSS:
        raise ValueError("the speed/modulation sweep needs a packet_loss scenario")
    speeds = list(scenario.fleet.speed_levels_m_s)
    mods = list(range(1, scenario.channel.max_modulation + 1))
    seeds = episode_seeds(seed, episodes)
    world = World(scenario)
    rows = []
    for phi in tqdm(mods, desc="modulations", disable=not progress, leave=False):
        for v in speeds:
            world.reset(seeds)
            fading = overflow = delivered = 0.0
            while not world.done:
                obs = world.observe()
                gains = np.where(obs.in_range, obs.channel_gain_db, -np.inf)
                sensor = np.where(obs.in_range.any(-1), gains.argmax(-1), NO_SENSOR)
                r = world.step(Action.packet_loss(sensor, phi, v))
                fading += r.fading_loss.mean()
                overflow += r.overflow.mean()
                delivered += r.delivered.mean()
            rows.append(
                {
                    "modulation": phi,
                    "speed_m_s": v,
                    "fading": fading,
                    "overflow": overflow,
                    "total": fading + overflow,
                    "delivered": delivered,
                }
            )
    return {"scenario": scenario.name, "episodes": episodes, "seed": seed, "rows": rows}


def plot_sweep(result: dict[str, Any], target: Any) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from scenarios.files import atomic_path

    rows = result["rows"]
    mods = sorted({r["modulation"] for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for phi in mods:
        rs = [r for r in rows if r["modulation"] == phi]
        v = [r["speed_m_s"] for r in rs]
        axes[0].plot(v, [r["total"] for r in rs], "o-", label=f"phi={phi}")
        axes[1].plot(v, [r["fading"] for r in rs], "o--", label=f"fading, phi={phi}")
        axes[1].plot(v, [r["overflow"] for r in rs], "s-", alpha=0.6, label=f"overflow, phi={phi}")
    axes[0].set_title(f"{result['scenario']}: packet loss per episode")
    axes[1].set_title("by component")
    for ax in axes:
        ax.set_xlabel("cruise speed (m/s)")
        ax.set_ylabel("cost per episode")
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=6, ncol=2)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
