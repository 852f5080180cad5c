"""Small experiment files for the tests: the demo scenario cut short, tiny learners."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from tests.learn.conftest import TINY_CONFIG


def tiny_experiment(**changes: Any) -> dict[str, Any]:
    """A 2-variant x 2-policy x 1-seed grid on a 20-frame demo: seconds per trial."""
    data: dict[str, Any] = {
        "name": "tiny",
        "claim": "MADRL-SA loses fewer packets than CHSA (test grid)",
        "thesis": "none: a test",
        "scenario": "demo",
        "overrides": {"time.duration_s": 20},
        "sweep": {"sensors.count": [10, 20]},
        "policies": [
            {"name": "madrl_sa", "algo": "madrl_sa", "episodes": 32, "config": TINY_CONFIG},
            {"name": "chsa", "heuristic": "chsa"},
        ],
        "seeds": [0],
        "evaluation": {"episodes": 4, "seed": 1000},
        "figure": {"kind": "line", "x": "sensors.count", "y": "packet_loss"},
        "checks": [
            {
                "text": "MADRL-SA against CHSA at J=20",
                "metric": "packet_loss",
                "of": {"policy": "madrl_sa", "sensors.count": 20},
                "against": {"policy": "chsa", "sensors.count": 20},
                "thesis_change_pct": -40,
            }
        ],
    }
    data.update(changes)
    return data


def write_experiment(folder: Path, data: dict[str, Any], name: str = "tiny.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path
