"""Small scenarios and configs that make training runs take seconds."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tests.harness.paths import ROOT

TINY_CONFIG = {
    "hidden": [64, 64],
    "sensor_hidden": [32, 32],
    "num_envs": 2,
    "batch_size": 32,
    "buffer_size": 4000,
    "learning_starts": 100,
    "target_update_every": 50,
    "checkpoint_every": 2,
}
"""A small network and memory: seconds per run."""


def demo_copy(tmp_path: Path, frames: int, name: str = "demo_short") -> Path:
    data = yaml.safe_load((ROOT / "scenarios" / "demo.yaml").read_text())
    data["name"] = name
    data["time"] = {"duration_s": float(frames)}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def write_config(tmp_path: Path, name: str = "tiny.yaml", **changes: object) -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump({**TINY_CONFIG, **changes}))
    return path


@pytest.fixture
def short_demo(tmp_path: Path) -> Path:
    return demo_copy(tmp_path, 20)
