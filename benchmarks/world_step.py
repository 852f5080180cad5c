"""World-model speed: world-frames per second of the vectorised World vs the plain
per-object reference (tests/reference_world.py) on the same work. Prints JSON.

Targets (issue 2, one core, not asserted in tests): >= 10,000 world-frames/s for
B=64, I=20, J=100, and >= 30x the plain reference.

    python benchmarks/world_step.py [--seconds S]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scenarios import load_scenario, scenario_from_dict  # noqa: E402
from sitl.model.interface import Action  # noqa: E402
from sitl.model.world import World  # noqa: E402
from tests.reference_world import ReferenceWorld  # noqa: E402

CONFIGS = [(1, 10, 100), (64, 20, 100), (16, 30, 400)]


def scenario(n_uav: int, n_sensor: int):
    base = load_scenario(ROOT / "scenarios" / "mfhppo_paper.yaml").model_dump(mode="json")
    base["fleet"]["count"] = n_uav
    base["sensors"]["count"] = n_sensor
    base["time"]["duration_s"] = 1_000_000.0
    base["channel"]["coverage_radius_m"] = 400.0
    return scenario_from_dict(base)


def random_actions(rng: np.random.Generator, b: int, i: int, j: int, n: int) -> list[Action]:
    return [
        Action.aoi(rng.integers(-1, j, (b, i)), rng.normal(0.0, 8.0, (b, i, 2)), 5)
        for _ in range(n)
    ]


def time_vectorised(sc, b: int, actions: list[Action], seconds: float) -> float:
    world = World(sc)
    world.reset(list(range(b)))
    for a in actions[:3]:  # warm-up
        world.step(a)
    best = float("inf")
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline:
        t0 = time.perf_counter()
        for a in actions:
            world.step(a)
        best = min(best, (time.perf_counter() - t0) / len(actions))
    return b / best


def time_reference(sc, b: int, actions: list[Action], seconds: float) -> float:
    worlds = [ReferenceWorld(sc, seed) for seed in range(b)]
    frames = 0
    t0 = time.perf_counter()
    while True:
        a = actions[frames % len(actions)]
        for k, w in enumerate(worlds):
            w.step(
                a.sensor[k].tolist(),
                a.modulation[k].tolist(),
                a.speed_m_s[k].tolist(),
                [tuple(v) for v in a.velocity_ne_m_s[k].tolist()],
            )
        frames += 1
        if time.perf_counter() - t0 > seconds:
            break
    return frames * b / (time.perf_counter() - t0)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    args = p.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for b, i, j in CONFIGS:
        sc = scenario(i, j)
        actions = random_actions(rng, b, i, j, 10)
        fast = time_vectorised(sc, b, actions, args.seconds)
        slow = time_reference(sc, b, actions, args.seconds)
        rows.append(
            {
                "B": b,
                "I": i,
                "J": j,
                "vectorised_world_frames_per_s": round(fast, 1),
                "reference_world_frames_per_s": round(slow, 1),
                "speedup": round(fast / slow, 1),
            }
        )
    target = next(r for r in rows if (r["B"], r["I"], r["J"]) == (64, 20, 100))
    out = {
        "benchmark": "world_step",
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpu": platform.processor() or platform.machine(),
        },
        "substeps": scenario(1, 1).time.train_substeps,
        "results": rows,
        "targets": {
            "B64_I20_J100_world_frames_per_s": {
                "target": 10_000,
                "measured": target["vectorised_world_frames_per_s"],
            },
            "speedup_vs_reference": {"target": 30, "measured": target["speedup"]},
        },
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
