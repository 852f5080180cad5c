"""Experiment files: a grid of scenario variants x policies x training seeds, its evaluation
and the figure it draws (docs/experiments.md).

An experiment file is YAML read like a scenario file (scenarios.yaml_file: no aliases,
bounded size and depth) and validated here with pydantic (unknown fields are errors).
Everything a run would trip over later is checked at load: every variant is a valid scenario,
every policy exists and solves the scenario's problem, every learner config field exists and
fits every variant.
"""

from __future__ import annotations

import re
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from scenarios.errors import UserError
from scenarios.loader import describe_error
from scenarios.yaml_file import read_yaml_file

MAX_EXPERIMENT_BYTES = 256 * 1024
MAX_TRIALS = 10_000
NAME_RE = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
POLICY_FIELD = "policy"
"""The grid dimension of the policies, beside the sweep's scenario fields (figure series,
check selections)."""


class ExperimentError(UserError):
    """An experiment file that cannot run; the message names file, field and expectation."""


class Metric(StrEnum):
    """What a figure's y axis and a check measure: means over the evaluation episodes
    (`uasnet eval`'s metrics), or `cost`, the training cost per episode (learning curves)."""

    PACKET_LOSS = "packet_loss"
    FADING = "fading"
    OVERFLOW = "overflow"
    OVERFLOW_RATE = "overflow_rate"
    DELIVERED = "delivered"
    AOI_MEAN_S = "aoi_mean_s"
    AOI_PEAK_S = "aoi_peak_s"
    SENSOR_ENERGY_J = "sensor_energy_j"
    UAV_ENERGY_J = "uav_energy_j"
    COST = "cost"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PolicyEntry(_Model):
    """One policy of the grid: a learner trained per (variant, seed), or a heuristic."""

    name: Annotated[str, Field(pattern=NAME_RE)]
    algo: str | None = None
    """A learner of `uasnet train --algo` (madrl_sa, drl_sa, mf_hppo, ...)."""
    heuristic: str | None = None
    """A heuristic of `uasnet eval --policy` (rsa, chsa, lqca, rstd, max_aoi, ...)."""
    config: dict[str, Any] = {}
    """Learner config fields changed from the algorithm's preset (as in `--config FILE`)."""
    episodes: Annotated[int, Field(ge=1, le=1_000_000)] | None = None
    """Training episodes at budget scale 1 (learners only)."""

    @model_validator(mode="after")
    def _one_kind(self) -> PolicyEntry:
        if (self.algo is None) == (self.heuristic is None):
            raise ValueError("give exactly one of 'algo' (a learner) or 'heuristic'")
        if self.algo is not None and self.episodes is None:
            raise ValueError("a learner needs 'episodes' (its training budget)")
        if self.heuristic is not None and (self.config or self.episodes is not None):
            raise ValueError("a heuristic takes no 'config' or 'episodes'")
        return self

    @property
    def learned(self) -> bool:
        return self.algo is not None


class Evaluation(_Model):
    episodes: Annotated[int, Field(ge=1, le=100_000)] = 16
    """Evaluation episodes per trial at budget scale 1."""
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 1000
    """Run seed of the evaluation (the same episodes for every trial)."""


class Figure(_Model):
    kind: Literal["line", "curve", "trajectories"] = "line"
    """line: y against a sweep field; curve: training cost per episode (mean of the seeds);
    trajectories: one panel of UAV tracks per trial (the first evaluation episode)."""
    x: str | None = None
    """line: the sweep field on the x axis."""
    y: Metric = Metric.PACKET_LOSS
    series: list[str] = [POLICY_FIELD]
    """The grid fields that make one line each: `policy` and sweep fields."""
    title: str = ""

    @model_validator(mode="after")
    def _axes(self) -> Figure:
        if self.kind == "line" and self.x is None:
            raise ValueError("a line figure needs 'x': one of the sweep fields")
        if self.kind == "curve" and self.y is not Metric.COST:
            raise ValueError("a curve figure plots the training 'cost' (set y: cost)")
        if self.kind != "curve" and self.y is Metric.COST:
            raise ValueError("y 'cost' (the training cost) is for curve figures")
        return self


class Check(_Model):
    """A thesis claim as a relative change of a metric between two cells of the grid."""

    text: str
    metric: Metric
    of: dict[str, Any]
    """The cell measured: grid fields (`policy`, sweep fields) and their values."""
    against: dict[str, Any]
    """The cell it is compared with."""
    thesis_change_pct: float | None = None
    """The thesis' relative change of `of` against `against`, in percent (where it gives one)."""
    expect: Literal["lower", "higher"] | None = None
    """The direction the thesis claims, where it gives no number."""

    @model_validator(mode="after")
    def _claimed(self) -> Check:
        if self.thesis_change_pct is None and self.expect is None:
            raise ValueError("give 'thesis_change_pct' or 'expect' (lower or higher)")
        if self.thesis_change_pct is not None and self.expect is not None:
            if (self.thesis_change_pct < 0) != (self.expect == "lower"):
                raise ValueError("'expect' contradicts the sign of 'thesis_change_pct'")
        return self

    @property
    def lower(self) -> bool:
        """The thesis claims `of` lower than `against`."""
        if self.thesis_change_pct is not None:
            return self.thesis_change_pct < 0
        return self.expect == "lower"


class Experiment(_Model):
    name: Annotated[str, Field(pattern=NAME_RE)]
    claim: Annotated[str, Field(min_length=1)]
    """The thesis' claim this experiment checks, in words, with its numbers."""
    thesis: str = ""
    """Where in the thesis (figure, table, section)."""
    scenario: str
    """The base scenario: a shipped name (demo, madrl_sa_paper, ...) or a path relative to
    the experiment file."""
    overrides: dict[str, Any] = {}
    """Scenario fields changed in every variant (dotted paths: `time.duration_s: 100`)."""
    sweep: dict[str, Annotated[list[Any], Field(min_length=1, max_length=1000)]] = {}
    """Scenario fields swept (dotted paths); the variants are every combination."""
    policies: Annotated[list[PolicyEntry], Field(min_length=1, max_length=100)]
    seeds: Annotated[list[Annotated[int, Field(ge=0, lt=2**31)]], Field(min_length=1)] = [0]
    """Training seeds of every learner (heuristics are evaluated once per variant)."""
    evaluation: Evaluation = Evaluation()
    figure: Figure
    checks: list[Check] = []

    @model_validator(mode="after")
    def _names(self) -> Experiment:
        names = [p.name for p in self.policies]
        if len(set(names)) != len(names):
            raise ValueError(f"policy names must differ, got {names}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must differ, got {self.seeds}")
        if POLICY_FIELD in self.sweep:
            raise ValueError(f"'{POLICY_FIELD}' is the policies' dimension, not a sweep field")
        fields = {POLICY_FIELD, *self.sweep}
        fig = self.figure
        if fig.x is not None and fig.x not in self.sweep:
            raise ValueError(f"figure.x {fig.x!r} is not a sweep field ({', '.join(self.sweep)})")
        for s in fig.series:
            if s not in fields:
                raise ValueError(f"figure.series {s!r}: expected one of {', '.join(fields)}")
        for k, check in enumerate(self.checks):
            for side in ("of", "against"):
                for key, value in getattr(check, side).items():
                    if key not in fields:
                        raise ValueError(
                            f"checks[{k}].{side}: {key!r} is not a grid field "
                            f"(expected one of {', '.join(sorted(fields))})"
                        )
                    # a value outside the grid would match no cell: the check would read
                    # n/a once every trial has run
                    grid = names if key == POLICY_FIELD else self.sweep[key]
                    if not any(value == g for g in grid):
                        raise ValueError(
                            f"checks[{k}].{side}.{key}: {value!r} is not in the grid "
                            f"(expected one of {', '.join(repr(g) for g in grid)})"
                        )
        return self


def _dotted(data: dict[str, Any], path: str, value: Any, where: str) -> None:
    keys = path.split(".")
    node: Any = data
    for depth, key in enumerate(keys[:-1]):
        if not isinstance(node, dict) or not isinstance(node.get(key), dict):
            raise ExperimentError(
                f"{where}: {'.'.join(keys[: depth + 1])!r} is not a section of the scenario"
            )
        node = node[key]
    if not isinstance(node, dict) or keys[-1] not in node:
        raise ExperimentError(f"{where}: {path!r} is not a scenario field")
    node[keys[-1]] = value


def apply_overrides(base: dict[str, Any], changes: dict[str, Any], where: str) -> dict[str, Any]:
    """A deep copy of the scenario mapping `base` with the dotted-path `changes` set."""
    import copy

    data = copy.deepcopy(base)
    for path, value in changes.items():
        if not re.fullmatch(r"[a-z_][a-z0-9_]*(\.[a-z_][a-z0-9_]*)*", path):
            raise ExperimentError(f"{where}: {path!r} is not a dotted scenario field path")
        _dotted(data, path, value, where)
    return data


def read_experiment(path: str | Path) -> Experiment:
    """Parse and validate the experiment file at `path` (schema only: see grid.load)."""
    data = read_yaml_file(path, "experiment file", MAX_EXPERIMENT_BYTES, ExperimentError)
    if not isinstance(data, dict):
        raise ExperimentError(
            f"{path}: expected a mapping of experiment fields, got {type(data).__name__}"
        )
    try:
        return Experiment.model_validate(data)
    except RecursionError:
        raise ExperimentError(f"{path}: nested too deeply") from None
    except ValidationError as exc:
        lines = [describe_error(e) for e in exc.errors()]
        raise ExperimentError(f"{path}: invalid experiment\n  " + "\n  ".join(lines)) from None
