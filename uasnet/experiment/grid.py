"""An experiment file expanded into its trials: every (variant, policy, seed), each with its
resolved scenario and config and the key that names its folder in the trial store.

A trial's key is a hash of everything its result depends on (the resolved scenario, the
policy's algorithm and full config or the heuristic, the seed, the training and evaluation
budgets), not of its names: the same trial in two experiments, or under another policy name,
is one folder, trained once.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scenarios.errors import UserError
from scenarios.loader import load_scenario, scenario_from_dict
from scenarios.point_files import check_point_files
from scenarios.schema import Problem, Scenario
from uasnet.experiment.spec import (
    MAX_TRIALS,
    POLICY_FIELD,
    Experiment,
    ExperimentError,
    PolicyEntry,
    apply_overrides,
    read_experiment,
)

TRIAL_FORMAT = "uasnet-trial/1"
MAX_BUDGET_SCALE = 100.0


def scaled(episodes: int, budget_scale: float) -> int:
    return max(1, round(episodes * budget_scale))


def _hash(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Trial:
    key: str
    policy: str
    """The policy's name in the experiment file."""
    cell: dict[str, Any]
    """The grid fields naming this trial: the sweep values and `policy`."""
    seed: int | None
    """The training seed (None: a heuristic, evaluated once per variant)."""
    record: dict[str, Any] = field(repr=False)
    """What the trial runs (trial.json): see Plan.trials."""


@dataclass
class Plan:
    path: Path
    experiment: Experiment
    budget_scale: float
    seeds: list[int]
    """The training seeds run: the file's, or its first few (--max-seeds)."""
    problem: Problem
    trials: list[Trial]
    variants: list[dict[str, Any]]

    @property
    def reduced(self) -> bool:
        """Run at less than the file's budget (episodes or seeds)."""
        return self.budget_scale != 1.0 or self.seeds != self.experiment.seeds

    @property
    def sweep_fields(self) -> list[str]:
        return list(self.experiment.sweep)


def base_scenario(experiment: Experiment, path: Path) -> Scenario:
    """The experiment's scenario: relative to the experiment file, else a shipped name."""
    local = path.parent / experiment.scenario
    try:
        return load_scenario(local if local.is_file() else experiment.scenario)
    except UserError as exc:
        raise ExperimentError(f"{path}: field 'scenario': {exc}") from None


def _variant_scenario(
    base: dict[str, Any], changes: dict[str, Any], source_dir: str | None, where: str
) -> Scenario:
    data = apply_overrides(base, changes, where)
    data.pop("source_dir", None)
    scenario = scenario_from_dict(
        data, source=where, source_dir=Path(source_dir) if source_dir else None
    )
    check_point_files(scenario)
    return scenario


def scenario_key_data(scenario: Scenario) -> dict[str, Any]:
    """The scenario as it enters a trial key: where the file lay does not change a result."""
    data = scenario.model_dump(mode="json")
    data.pop("source_dir", None)
    return data


def _learner_config(entry: PolicyEntry, k: int, scenario: Scenario, where: str) -> Any:
    from dataclasses import asdict

    from policies.learners import runs

    assert entry.algo is not None
    source = f"{where}: policies[{k}] ({entry.name})"
    try:
        algo = runs.algorithm(entry.algo, scenario)
    except UserError as exc:
        raise ExperimentError(f"{source}: {exc}") from None
    cfg = runs.make_config(algo, entry.config, f"{source} config")
    runs.check_fits(algo, scenario, cfg, source)
    return algo.name, asdict(cfg)


def _heuristic(entry: PolicyEntry, k: int, scenario: Scenario, where: str) -> str:
    from policies.runtime.catalogue import is_policy_file, policy_problem

    assert entry.heuristic is not None
    field = f"policies[{k}].heuristic"
    if is_policy_file(entry.heuristic):
        raise ExperimentError(
            f"{where}: {field}: expected a heuristic name, not a file (a trained policy is a "
            "learner of the grid: give its 'algo')"
        )
    why = policy_problem(scenario, entry.heuristic, field)
    if why is not None:
        raise ExperimentError(f"{where}: {why}")
    return entry.heuristic.strip().lower()


def plan(path: str | Path, budget_scale: float = 1.0, max_seeds: int | None = None) -> Plan:
    """Read, validate and expand the experiment file at `path` (with `max_seeds`: only the
    first training seeds of its list)."""
    path = Path(path)
    if max_seeds is not None and max_seeds < 1:
        raise ExperimentError(f"--max-seeds must be at least 1, got {max_seeds}")
    if not 0 < budget_scale <= MAX_BUDGET_SCALE:
        raise ExperimentError(
            f"--budget-scale must be in (0, {MAX_BUDGET_SCALE:g}], got {budget_scale}"
        )
    experiment = read_experiment(path)
    seeds = experiment.seeds[:max_seeds]
    base = base_scenario(experiment, path)
    base_data = base.model_dump(mode="json")
    source_dir = base_data.get("source_dir")
    fixed = apply_overrides(base_data, experiment.overrides, f"{path}: overrides")
    sweep = experiment.sweep
    combos = list(itertools.product(*sweep.values())) if sweep else [()]
    n_trials = len(combos) * sum(len(seeds) if p.learned else 1 for p in experiment.policies)
    if n_trials > MAX_TRIALS:
        raise ExperimentError(f"{path}: {n_trials} trials, more than {MAX_TRIALS}")
    evaluation = {
        "episodes": experiment.evaluation.episodes,
        "seed": experiment.evaluation.seed,
    }
    trials: list[Trial] = []
    variants: list[dict[str, Any]] = []
    for combo in combos:
        values = dict(zip(sweep, combo, strict=True))
        label = ", ".join(f"{k}={v}" for k, v in values.items()) or "the base scenario"
        where = f"{path}: variant {label}"
        scenario = _variant_scenario(fixed, values, source_dir, where)
        if scenario.problem is not base.problem:
            raise ExperimentError(f"{where}: the sweep cannot change the problem")
        variants.append(values)
        key_scenario = scenario_key_data(scenario)
        resolved = scenario.model_dump(mode="json")
        for k, entry in enumerate(experiment.policies):
            cell = {**values, POLICY_FIELD: entry.name}
            if entry.learned:
                assert entry.episodes is not None
                algo, config = _learner_config(entry, k, scenario, where)
                for seed in seeds:
                    episodes = scaled(entry.episodes, budget_scale)
                    keyed = {
                        "format": TRIAL_FORMAT, "scenario": key_scenario, "algo": algo,
                        "config": config, "seed": seed, "train_episodes": episodes,
                        "evaluation": evaluation,
                    }  # fmt: skip
                    record = {**keyed, "scenario": resolved, "config_overrides": entry.config}
                    trials.append(Trial(_hash(keyed), entry.name, cell, seed, record))
            else:
                heuristic = _heuristic(entry, k, scenario, where)
                keyed = {
                    "format": TRIAL_FORMAT, "scenario": key_scenario, "heuristic": heuristic,
                    "evaluation": evaluation,
                }  # fmt: skip
                record = {**keyed, "scenario": resolved}
                trials.append(Trial(_hash(keyed), entry.name, cell, None, record))
    return Plan(path, experiment, budget_scale, seeds, base.problem, trials, variants)
