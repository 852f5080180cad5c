"""In-process evaluation: run N episodes of a scenario under a policy and summarise them.

Episodes run as batches of independent worlds (the world model is vectorised over
the batch), episode e seeded from SeedSequence(seed) child e, so results do not
depend on the batch size.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from scenarios.schema import Scenario
from sitl.model.seeds import episode_seeds
from sitl.model.world import World

MAX_BATCH = 64

# FrameResult fields summed over an episode.
COUNT_FIELDS = (
    "fading_loss",
    "overflow",
    "generated",
    "delivered",
    "transmissions",
    "failed_packets",
    "collisions",
    "energy_outages",
)
SUM_FIELDS = (*COUNT_FIELDS, "sensor_energy_j", "uav_energy_j")


@dataclass
class EpisodeLog:
    """Per-frame records of a set of episodes (leading dim: episode)."""

    policy: str
    seeds: list[int]
    per_frame: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    """name -> (episodes, frames)."""
    initial_queued: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    queued_at_end: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    positions_ned_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0, 0, 3)))
    """(episodes, frames + 1, I, 3) UAV positions at each frame boundary."""
    sensor_ne_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    waypoints_ne_m: NDArray[np.float64] | None = None


def run_episodes(
    scenario: Scenario,
    policy_name: str | None,
    episodes: int,
    seed: int,
    progress: bool = True,
    substeps: int | None = None,
) -> EpisodeLog:
    """Play `episodes` episodes of `scenario` with the named policy (None: the scenario's
    own policy.default / policy.per_uav)."""
    from policies.runtime.loader import scenario_policy

    policy = scenario_policy(scenario, policy_name)
    seeds = episode_seeds(seed, episodes)
    world = World(scenario, substeps=substeps)
    frames = world.frames
    names = (*SUM_FIELDS, "aoi_mean_s", "aoi_max_s")
    rec = {n: np.zeros((episodes, frames)) for n in names}
    positions = np.zeros((episodes, frames + 1, world.n_uav, 3))
    initial = np.zeros(episodes, dtype=np.int64)
    final = np.zeros(episodes, dtype=np.int64)
    bar = tqdm(
        total=episodes * frames,
        desc=f"{policy.name} on {scenario.name}",
        unit="frame",
        delay=1.0,
        disable=not progress,
        leave=False,
    )
    with bar:
        for start in range(0, episodes, MAX_BATCH):
            chunk = seeds[start : start + MAX_BATCH]
            sl = slice(start, start + len(chunk))
            world.reset(chunk)
            policy.reset(chunk)
            initial[sl] = world.queue.sum(axis=1)
            positions[sl, 0] = world.pos
            for k in range(frames):
                result = world.step(policy.act(world.observe()))
                for n in names:
                    rec[n][sl, k] = getattr(result, n)
                positions[sl, k + 1] = world.pos
                bar.update(len(chunk))
            final[sl] = world.queue.sum(axis=1)
    return EpisodeLog(
        policy=policy.name,
        seeds=seeds,
        per_frame=rec,
        initial_queued=initial,
        queued_at_end=final,
        positions_ned_m=positions,
        sensor_ne_m=world.sensors_ne,
        waypoints_ne_m=world.waypoints,
    )


def summarise(log: EpisodeLog) -> dict[str, Any]:
    """The metrics of `uasnet eval` (means over episodes of per-episode totals)."""
    pf = log.per_frame
    tot = {n: pf[n].sum(axis=1) for n in SUM_FIELDS}
    episodes = []
    for e, s in enumerate(log.seeds):
        gen = int(tot["generated"][e])
        episodes.append(
            {
                "seed": s,
                "packet_loss": {
                    "fading": int(tot["fading_loss"][e]),
                    "overflow": int(tot["overflow"][e]),
                    "total": int(tot["fading_loss"][e] + tot["overflow"][e]),
                },
                "overflow_rate": float(tot["overflow"][e] / gen) if gen else 0.0,
                "generated": gen,
                "delivered": int(tot["delivered"][e]),
                "dropped": int(tot["overflow"][e]),
                "initial_queued": int(log.initial_queued[e]),
                "queued_at_end": int(log.queued_at_end[e]),
                "transmissions": int(tot["transmissions"][e]),
                "failed_packets": int(tot["failed_packets"][e]),
                "collisions": int(tot["collisions"][e]),
                "energy_outages": int(tot["energy_outages"][e]),
                "sensor_energy_j": float(tot["sensor_energy_j"][e]),
                "uav_energy_j": float(tot["uav_energy_j"][e]),
                "aoi": {
                    "mean_s": float(pf["aoi_mean_s"][e].mean()),
                    "peak_s": float(pf["aoi_max_s"][e].max()),
                },
            }
        )

    def mean(key: str, sub: str | None = None) -> float:
        vals = [ep[key][sub] if sub else ep[key] for ep in episodes]
        return float(np.mean(vals))

    def std(key: str, sub: str | None = None) -> float:
        vals = [ep[key][sub] if sub else ep[key] for ep in episodes]
        return float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0

    generated = float(tot["generated"].sum())
    return {
        "episodes": len(episodes),
        "frames_per_episode": int(pf["generated"].shape[1]),
        "packet_loss": {
            "fading": mean("packet_loss", "fading"),
            "overflow": mean("packet_loss", "overflow"),
            "total": mean("packet_loss", "total"),
            "total_std": std("packet_loss", "total"),
        },
        "overflow_rate": float(tot["overflow"].sum() / generated) if generated else 0.0,
        "generated": mean("generated"),
        "delivered": mean("delivered"),
        "dropped": mean("dropped"),
        "initial_queued": mean("initial_queued"),
        "queued_at_end": mean("queued_at_end"),
        "transmissions": mean("transmissions"),
        "failed_packets": mean("failed_packets"),
        "collisions": mean("collisions"),
        "energy_outages": mean("energy_outages"),
        "sensor_energy_j": mean("sensor_energy_j"),
        "uav_energy_j": mean("uav_energy_j"),
        "aoi": {
            "mean_s": mean("aoi", "mean_s"),
            "mean_s_std": std("aoi", "mean_s"),
            "peak_s": mean("aoi", "peak_s"),
        },
        "per_frame": {
            "packet_loss": (pf["fading_loss"] + pf["overflow"]).mean(axis=0).tolist(),
            "fading_loss": pf["fading_loss"].mean(axis=0).tolist(),
            "failed_packets": pf["failed_packets"].mean(axis=0).tolist(),
            "overflow": pf["overflow"].mean(axis=0).tolist(),
            "aoi_mean_s": pf["aoi_mean_s"].mean(axis=0).tolist(),
        },
        "per_episode": episodes,
    }
