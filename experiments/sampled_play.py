"""Greedy against sampled play of an MF-HPPO-family run, on the same evaluation episodes.

    python experiments/sampled_play.py RUN_DIR [--checkpoint K] [--scenario S] \\
        [--episodes 16] [--seed 1000] [--out FILE.json]

`uasnet eval` flies a learner's greedy policy: the most likely sensor and the Gaussian's
mean velocity. Training samples both. This plays the checkpoint's policy four ways (five
for a recurrent one) on the episodes that `uasnet eval --seed` draws:
- greedy: what `uasnet eval` measures, to the same figures;
- sampled: the sensor by Gumbel-max over the masked logits, the velocity fraction drawn
  from the Gaussian, as in training;
- sensor_sampled and velocity_sampled: one part sampled, the other greedy;
- greedy_state_zeroed (recurrent policies only): greedy with the LSTM state zeroed before
  every frame instead of carried, the network read as a memoryless policy: a diagnostic of
  what the carried state does to greedy play, not a policy any run exports.
The Gaussian is centred on the exported mean (its norm capped at v_max, as the env caps
it); every way draws the same noise, so the mixed ways share the sampled way's draws.
Besides the mean AoI, per way: deliveries and collisions per episode, the share of
"nobody" choices, the share of sensor choices that repeat the UAV's choice of the frame
before, and the share of UAV-frames within 5 m of the area's edge. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from policies.envs.spaces import aoi_velocity_m_s  # noqa: E402
from policies.evaluate import MAX_BATCH  # noqa: E402
from policies.learners import runs  # noqa: E402
from policies.learners.export import TorchGreedyPolicy  # noqa: E402
from scenarios.errors import UserError  # noqa: E402
from scenarios.files import write_text  # noqa: E402
from scenarios.loader import load_scenario  # noqa: E402
from scenarios.schema import Scenario  # noqa: E402
from sitl.model.interface import NO_SENSOR, Action  # noqa: E402
from sitl.model.seeds import episode_seeds  # noqa: E402
from sitl.model.world import World  # noqa: E402

WAYS = {
    "greedy": (False, False),
    "sampled": (True, True),
    "sensor_sampled": (True, False),
    "velocity_sampled": (False, True),
}
"""way -> (sample the sensor, sample the velocity)."""
EDGE_M = 5.0
"""A UAV this close to the area's boundary counts as at the edge."""
NOISE_SEED = 0x5A3D
"""Seed of the sampling noise (the same draws for every way)."""


def play(
    learner: Any, scenario: Scenario, episodes: int, seed: int, sample_sensor: bool,
    sample_velocity: bool, zero_state: bool = False,
) -> dict[str, float]:  # fmt: skip
    """`episodes` evaluation episodes (`uasnet eval`'s seeds) of the learner's policy with
    the chosen parts sampled (and, with `zero_state`, its recurrent state zeroed before every
    frame); the way's figures."""
    module = runs.greedy_module(learner)
    policy = TorchGreedyPolicy(module, scenario, "sampled_play", getattr(learner, "state_width", 0))
    std = learner.log_std.detach().exp().cpu().numpy().astype(np.float64)
    v_max_m_s = float(scenario.fleet.limits.v_max_m_s)
    j = scenario.sensors.count
    size_m = np.asarray(scenario.area.size_m, dtype=np.float64)
    rng = np.random.default_rng(NOISE_SEED)
    world = World(scenario)
    seeds = episode_seeds(seed, episodes)
    aoi = np.zeros((episodes, world.frames))
    delivered = collisions = 0.0
    nobody, repeats, at_edge = [], [], []
    for start in range(0, episodes, MAX_BATCH):
        chunk = seeds[start : start + MAX_BATCH]
        world.reset(chunk)
        policy.reset(chunk)
        previous: np.ndarray | None = None
        for k in range(world.frames):
            if zero_state:
                policy.reset(chunk)
            obs = world.observe()
            uav = np.asarray(obs.uav_index, dtype=np.int64).reshape(-1)
            out = policy.raw_outputs(obs)
            logits = np.asarray(out["sensor_logits"], dtype=np.float64)
            velocity_m_s = np.asarray(out["velocity_ne_m_s"], dtype=np.float64)
            u = np.clip(rng.random(logits.shape), 1e-12, 1 - 1e-12)
            noise = rng.standard_normal(velocity_m_s.shape)
            pick = (logits - np.log(-np.log(u)) if sample_sensor else logits).argmax(axis=-1)
            if sample_velocity:
                row_std = std[uav] if len(std) == learner.n_agents else std[[0]]
                fraction = velocity_m_s / v_max_m_s + row_std * noise
                velocity_m_s = aoi_velocity_m_s(scenario, fraction)
            sensor = np.where(pick >= j, NO_SENSOR, pick).reshape(obs.batch_shape)
            action = Action.aoi(
                sensor, velocity_m_s.reshape(*obs.batch_shape, 2), scenario.aoi_modulation
            )
            result = world.step(action)
            aoi[start : start + len(chunk), k] = result.aoi_mean_s
            delivered += float(np.sum(result.delivered))
            collisions += float(np.sum(result.collisions))
            nobody.append(pick >= j)
            if previous is not None:
                repeats.append((pick == previous)[pick < j])
            previous = pick
            ne = world.pos[..., :2]
            at_edge.append(np.any((ne < EDGE_M) | (size_m - ne < EDGE_M), axis=-1).ravel())
    per_episode = aoi.mean(axis=1)
    return {
        "mean_aoi_s": float(per_episode.mean()),
        "mean_aoi_sd_s": float(per_episode.std()),
        "delivered_per_episode": delivered / episodes,
        "collisions_per_episode": collisions / episodes,
        "nobody_share": float(np.concatenate(nobody).mean()),
        "same_sensor_as_last_frame_share": float(np.concatenate(repeats).mean()),
        "uav_frames_at_edge_share": float(np.concatenate(at_edge).mean()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("run_dir", help="a `uasnet train` folder of an MF-HPPO-family run")
    ap.add_argument("--checkpoint", type=int, help="episode of the checkpoint (default: newest)")
    ap.add_argument("--scenario", help="scenario to play (default: the run's own)")
    ap.add_argument("--episodes", type=int, default=16, help="evaluation episodes per way")
    ap.add_argument("--seed", type=int, default=1000, help="evaluation seed (uasnet eval's)")
    ap.add_argument("--out", help="also write the JSON to this file")
    args = ap.parse_args(argv)
    try:
        if args.episodes < 1:
            raise UserError(f"--episodes {args.episodes}: expected at least 1")
        spec, learner = runs.load_run_learner(args.run_dir, args.checkpoint)
        if not hasattr(learner, "log_std"):
            raise UserError(
                f"{args.run_dir}: a {spec.algo} run has no Gaussian velocity to sample; "
                "expected an MF-HPPO-family run (mf_hppo, mf_hppo_thesis, mf_hppo_no_lstm, ppo)"
            )
        scenario = load_scenario(args.scenario) if args.scenario else spec.scenario
        if (scenario.sensors.count, scenario.fleet.count) != (
            spec.scenario.sensors.count, spec.scenario.fleet.count
        ):  # fmt: skip
            raise UserError(
                f"--scenario {args.scenario}: {scenario.fleet.count} UAVs and "
                f"{scenario.sensors.count} sensors, the run's policy is for "
                f"{spec.scenario.fleet.count} and {spec.scenario.sensors.count}"
            )
    except UserError as exc:
        print(f"sampled_play: {exc}", file=sys.stderr)
        return 2
    report: dict[str, Any] = {
        "run_dir": str(args.run_dir),
        "algo": spec.algo,
        "checkpoint_episodes": learner.episodes_done,
        "scenario": scenario.name,
        "episodes": args.episodes,
        "seed": args.seed,
        "log_std_mean": float(learner.log_std.detach().mean()),
    }
    for way, (sample_sensor, sample_velocity) in WAYS.items():
        report[way] = play(
            learner, scenario, args.episodes, args.seed, sample_sensor, sample_velocity
        )
    if getattr(learner, "state_width", 0):
        report["greedy_state_zeroed"] = play(
            learner, scenario, args.episodes, args.seed, False, False, zero_state=True
        )
    text = json.dumps(report, indent=2)
    if args.out:
        write_text(Path(args.out), text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
