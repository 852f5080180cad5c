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


TINY_HPPO = {
    "hidden": 32,
    "lstm_size": 16,
    "num_envs": 2,
    "epochs": 2,
    "minibatches": 2,
    "sequence_length": 5,
    "checkpoint_every": 2,
}
"""A small MF-HPPO network: about a second per round."""


def scenario_copy(tmp_path: Path, base: str, frames: int, name: str) -> Path:
    """scenarios/BASE.yaml renamed `name`, `frames` frames long, in tmp_path."""
    data = yaml.safe_load((ROOT / "scenarios" / f"{base}.yaml").read_text())
    data["name"] = name
    data["time"] = {"duration_s": float(frames)}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def demo_copy(tmp_path: Path, frames: int, name: str = "demo_short") -> Path:
    return scenario_copy(tmp_path, "demo", frames, name)


def aoi_copy(tmp_path: Path, frames: int, name: str = "aoi_short") -> Path:
    return scenario_copy(tmp_path, "aoi_demo", frames, name)


def write_config(
    tmp_path: Path, name: str = "tiny.yaml", base: dict | None = None, **changes: object
) -> Path:
    """A config file of `base` (default TINY_CONFIG) with `changes`."""
    path = tmp_path / name
    path.write_text(yaml.safe_dump({**(TINY_CONFIG if base is None else base), **changes}))
    return path


def write_hppo_config(tmp_path: Path, **changes: object) -> Path:
    return write_config(tmp_path, "hppo.yaml", TINY_HPPO, **changes)


@pytest.fixture
def short_demo(tmp_path: Path) -> Path:
    return demo_copy(tmp_path, 20)
