"""Training runs: the run folder, checkpoints, resume and export, for every algorithm.

RUN_DIR/
  config.json        algorithm, every config field, seed, episode budget, device asked for,
                     the resolved scenario and the hashes a resume is checked against
  metrics.csv        one row per episode: cost and its parts (packet loss: fading and
                     overflow; AoI: the episode's mean AoI), epsilon or entropy, loss, wall
                     time
  learning_curve.png cost per episode
  checkpoints/       episode_NNNNNN.pt (networks, optimiser, counters, every RNG state) and
                     replay_NNNNNN.pt (a DQN's replay memory, when under the size limit), each
                     written atomically; loaded with torch.load(weights_only=True)
  policy.onnx        the final greedy policy (uasnet-policy/1)

A run killed at any point resumes (`--resume`) from its newest checkpoint and, with the
replay memory in the checkpoint, ends with exactly the weights of an uninterrupted run.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import re
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from policies.envs.vector import UasnetVectorEnv
from policies.learners import dqn, mf_hppo
from policies.learners.allocator import keep_freed_memory
from policies.learners.curves import plot_learning_curves
from policies.learners.export import TorchGreedyPolicy, policy_metadata, write_onnx
from scenarios.errors import UserError
from scenarios.files import atomic_path, versions, write_json, write_text
from scenarios.loader import load_scenario, scenario_from_dict
from scenarios.schema import Problem, Scenario
from scenarios.yaml_file import read_yaml_file

CHECKPOINT_FORMAT = "uasnet-checkpoint/1"
MAX_CONFIG_BYTES = 256 * 1024
"""Largest `--config FILE.yaml` read (a config is a few dozen fields)."""
CHECKPOINT_RE = re.compile(r"^episode_(\d{6,})\.pt$")
METRIC_FIELDS = (
    "episode", "episode_seed", "cost", "fading_loss", "overflow", "aoi_mean_s", "epsilon",
    "entropy", "loss", "updates", "env_steps", "wall_s",
)  # fmt: skip
COST_LABEL = {
    Problem.PACKET_LOSS: "packet loss per episode",
    Problem.AOI: "mean AoI per episode (s)",
}


@dataclass(frozen=True)
class Algorithm:
    name: str
    problem: Problem
    config_type: type
    preset: dict[str, Any]
    description: str
    learner_type: Any = dqn.DqnLearner
    """(scenario, config, seed, device) -> the learner (play_round, state_dict, ...)."""
    greedy_type: Any = dqn.DqnGreedyModule
    """learner -> the torch module `uasnet export` writes."""


ALGORITHMS: dict[str, Algorithm] = {
    "madrl_sa": Algorithm(
        "madrl_sa", Problem.PACKET_LOSS, dqn.DqnConfig, dqn.PRESETS["madrl_sa"],
        "MADRL-SA, the best variant (per-sensor net, additive head, own cost, masking, double "
        "DQN, shared net)",
    ),
    "madrl_sa_thesis": Algorithm(
        "madrl_sa_thesis", Problem.PACKET_LOSS, dqn.DqnConfig, dqn.PRESETS["madrl_sa_thesis"],
        "MADRL-SA exactly as thesis Algorithm 1 (flat head, epsilon 0.05, 1 world)",
    ),
    "drl_sa": Algorithm(
        "drl_sa", Problem.PACKET_LOSS, dqn.DqnConfig, dqn.PRESETS["drl_sa"],
        "DRL-SA, the thesis' single-agent baseline (no visit records)",
    ),
    "madqn": Algorithm(
        "madqn", Problem.AOI, dqn.DqnConfig, dqn.PRESETS["madqn"],
        "MADQN, the thesis' ch. 4 baseline: the MADRL-SA DQN choosing sensor, heading, speed",
    ),
    **{
        name: Algorithm(
            name, Problem.AOI, mf_hppo.HppoConfig, mf_hppo.PRESETS[name], text,
            mf_hppo.HppoLearner, mf_hppo.HppoGreedyModule,
        )
        for name, text in (
            ("mf_hppo", "MF-HPPO, the best variant (LSTM, mean field, value normalisation)"),
            ("mf_hppo_thesis", "MF-HPPO as in the thesis' table (K1 0.2, K2 3, mini batch 4)"),
            ("mf_hppo_no_lstm", "MF-HPPO without the LSTM layer (thesis baseline)"),
            ("ppo", "single-agent PPO: independent hybrid PPO per UAV, no mean field, no LSTM"),
        )
    },
}  # fmt: skip


ALGORITHMS_BY_LEARNER: dict[type, Any] = {
    a.learner_type: a.greedy_type for a in ALGORITHMS.values()
}
"""The export module of each learner type."""


def algorithm(name: str, scenario: Scenario | None = None) -> Algorithm:
    key = name.strip().lower()
    if key not in ALGORITHMS:
        raise UserError(f"unknown algorithm {name!r}: expected one of {', '.join(ALGORITHMS)}")
    algo = ALGORITHMS[key]
    if scenario is not None and algo.problem is not scenario.problem:
        fits = [n for n, a in ALGORITHMS.items() if a.problem is scenario.problem]
        raise UserError(
            f"algorithm {name!r} solves the {algo.problem.value} problem, scenario "
            f"{scenario.name!r} poses {scenario.problem.value}"
            + (f": use one of {', '.join(fits)}" if fits else " (no learner for it yet)")
        )
    return algo


def _coerce(name: str, value: Any, default: Any, source: str) -> Any:
    def bad(expected: str) -> UserError:
        return UserError(f"{source}: field {name!r}: expected {expected}, got {value!r}")

    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return value
    if isinstance(default, float):
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise bad("a finite number")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if isinstance(default, tuple) and all(isinstance(v, float) for v in default):
        if not isinstance(value, list | tuple) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        ):
            raise bad("a list of numbers")
        return tuple(float(v) for v in value)
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            raise bad("a list of integers")
        return tuple(value)
    raise bad(type(default).__name__)


def make_config(algo: Algorithm, overrides: dict[str, Any], source: str) -> Any:
    """The algorithm's preset with `overrides` (from a YAML file) applied and checked."""
    cls = algo.config_type
    known = {f.name: f for f in fields(cls)}
    values = dict(algo.preset)
    for name, value in overrides.items():
        if name not in known:
            raise UserError(
                f"{source}: unknown field {name!r} for {algo.name}: expected one of "
                f"{', '.join(known)}"
            )
        default = values.get(name, known[name].default)
        values[name] = _coerce(name, value, default, source)
    try:
        return cls(**values)
    except ValueError as exc:
        raise UserError(f"{source}: {exc}") from None


def check_fits(algo: Algorithm, scenario: Scenario, config: Any, source: str) -> None:
    """A UserError naming `source` when `config` cannot learn on `scenario` (e.g. more sensors
    than a fixed network input)."""
    check = getattr(algo.learner_type, "check_fits", None)
    if check is not None:
        try:
            check(scenario, config)
        except ValueError as exc:
            raise UserError(f"{source}: {exc}") from None


def read_config_file(path: str | Path) -> dict[str, Any]:
    data = read_yaml_file(path, "config file", MAX_CONFIG_BYTES)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UserError(f"{path}: expected a mapping of config fields, got {type(data).__name__}")
    return data


def _hash(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def scenario_hash(scenario: Scenario) -> str:
    return _hash(scenario.model_dump(mode="json"))


def resolve_device(device: str) -> str:
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: no CUDA GPU is available here (use auto or cpu)")
    if device not in ("cpu", "cuda"):
        raise UserError(f"--device must be auto, cpu or cuda, got {device!r}")
    return device


@dataclass
class RunSpec:
    algo: str
    config: Any
    seed: int
    episodes: int
    device: str
    scenario: Scenario

    def settings(self) -> dict[str, Any]:
        return {
            "algo": self.algo,
            "config": asdict(self.config),
            "seed": self.seed,
            "episodes": self.episodes,
        }

    @property
    def config_hash(self) -> str:
        """The hash of settings(), without the config fields at their neutral value (fields
        added after runs were made: a run from before them keeps its hash)."""
        settings = self.settings()
        neutral = dqn.neutral_values(type(self.config))
        settings["config"] = {
            k: v for k, v in settings["config"].items() if k not in neutral or v != neutral[k]
        }
        return _hash(settings)


def _checkpoints(run_dir: Path) -> dict[int, Path]:
    folder = run_dir / "checkpoints"
    if not folder.is_dir():
        return {}
    return {int(m.group(1)): p for p in folder.iterdir() if (m := CHECKPOINT_RE.match(p.name))}


def checkpoint_episodes(run_dir: str | Path) -> list[int]:
    """The training episodes at which RUN_DIR holds a checkpoint, in order."""
    return sorted(_checkpoints(Path(run_dir)))


def load_checkpoint(path: Path, spec: RunSpec) -> dict[str, Any]:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file: torch raises several kinds
        raise UserError(f"{path}: not a readable checkpoint ({type(exc).__name__})") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise UserError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint")
    if state.get("scenario_hash") != scenario_hash(spec.scenario):
        raise UserError(
            f"{path}: checkpoint of another scenario (hash {state.get('scenario_hash')}, "
            f"this run's is {scenario_hash(spec.scenario)})"
        )
    if state.get("config_hash") != spec.config_hash:
        raise UserError(
            f"{path}: checkpoint of another configuration (config hash "
            f"{state.get('config_hash')}, this run's is {spec.config_hash})"
        )
    return state


def _write_checkpoint(run_dir: Path, learner: Any, spec: RunSpec, wall_s: float) -> None:
    folder = run_dir / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    e = learner.episodes_done
    with_replay = learner.replay_fits_checkpoint()
    state = learner.state_dict(include_replay=False)
    if with_replay:
        replay = learner.state_dict(include_replay=True)["replay"]
        with atomic_path(folder / f"replay_{e:06d}.pt") as tmp:
            torch.save({"format": CHECKPOINT_FORMAT, "episodes_done": e, "replay": replay}, tmp)
    state.update(
        format=CHECKPOINT_FORMAT,
        algo=spec.algo,
        scenario_hash=scenario_hash(spec.scenario),
        config_hash=spec.config_hash,
        wall_s=wall_s,
        replay_file=f"replay_{e:06d}.pt" if with_replay else "",
    )
    with atomic_path(folder / f"episode_{e:06d}.pt") as tmp:
        torch.save(state, tmp)
    for old in folder.glob("replay_*.pt"):  # only the newest checkpoint's memory is kept
        if old.name != state["replay_file"]:
            old.unlink(missing_ok=True)


def _write_metrics(run_dir: Path, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(METRIC_FIELDS), lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: r.get(k, "") for k in METRIC_FIELDS} for r in rows)
    write_text(run_dir / "metrics.csv", buf.getvalue())


def read_metrics(run_dir: str | Path, upto: int | None = None) -> list[dict[str, str]]:
    """RUN_DIR's metrics.csv rows in the order the run wrote them (episode order), those
    before episode `upto` where given; none before the run's first episode."""
    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        return []
    try:
        with path.open(encoding="utf-8", newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise UserError(f"{path}: cannot read the run's metrics ({exc})") from None
    return [
        dict(r)
        for r in rows
        if (r.get("episode") or "").isdigit() and (upto is None or int(r["episode"]) < upto)
    ]


def make_learner(spec: RunSpec) -> Any:
    algo = ALGORITHMS[spec.algo]
    try:
        return algo.learner_type(spec.scenario, spec.config, spec.seed, spec.device)
    except ValueError as exc:
        raise UserError(f"{spec.algo} on {spec.scenario.name}: {exc}") from None


def greedy_module(learner: Any) -> torch.nn.Module:
    greedy: torch.nn.Module = ALGORITHMS_BY_LEARNER[type(learner)](learner)
    return greedy


def greedy_policy(learner: Any, name: str) -> TorchGreedyPolicy:
    return TorchGreedyPolicy(
        greedy_module(learner), learner.scenario, name, getattr(learner, "state_width", 0)
    )


def export_learner(learner: Any, spec: RunSpec, out: str | Path) -> Path:
    frames = learner.env_steps * spec.config.num_envs
    meta = policy_metadata(
        spec.scenario, spec.algo, frames, {"training_seed": str(spec.seed),
                                           "config_hash": spec.config_hash},
    )  # fmt: skip
    return write_onnx(
        greedy_module(learner), spec.scenario, meta, out, getattr(learner, "state_width", 0)
    )


def read_run(run_dir: str | Path) -> RunSpec:
    """The RunSpec recorded in RUN_DIR/config.json."""
    run_dir = Path(run_dir)
    path = run_dir / "config.json"
    if not path.is_file():
        raise UserError(f"{run_dir}: not a training run folder (no config.json)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        algo = algorithm(data["algo"])
        scenario = scenario_from_dict(data["scenario"], source=str(path))
        # fields added since the run was written: the value that reproduces the code before
        recorded = {**dqn.neutral_values(algo.config_type), **data["config"]}
        cfg = make_config(algo, recorded, f"{path} config")
        return RunSpec(
            algo.name, cfg, int(data["seed"]), int(data["episodes"]), data["device"], scenario
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: damaged run configuration ({exc})") from None


def train(
    scenario_path: str,
    algo_name: str,
    out: str | Path,
    config_path: str | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    device: str = "auto",
    resume: bool = False,
    progress: bool = True,
) -> Path:
    """`uasnet train`: run (or resume) a training run in `out`; returns its policy.onnx."""
    run_dir = Path(out)
    scenario = load_scenario(scenario_path)
    if resume:
        spec = read_run(run_dir)
        if scenario_hash(spec.scenario) != scenario_hash(scenario):
            raise UserError(
                f"--resume {run_dir}: the run was started on scenario {spec.scenario.name!r} "
                f"(hash {scenario_hash(spec.scenario)}), not {scenario_path} "
                f"(hash {scenario_hash(scenario)})"
            )
        for flag, given, recorded in [
            ("--algo", algo_name, spec.algo), ("--seed", seed, spec.seed),
            ("--episodes", episodes, spec.episodes),
        ]:  # fmt: skip
            if given is not None and given != recorded:
                raise UserError(
                    f"--resume {run_dir}: {flag} {given} differs from the run's {recorded} "
                    "(a resume takes its settings from config.json)"
                )
        if config_path is not None:
            given_cfg = make_config(
                algorithm(spec.algo), read_config_file(config_path), config_path
            )
            if asdict(given_cfg) != asdict(spec.config):
                raise UserError(
                    f"--resume {run_dir}: --config {config_path} differs from the run's"
                )
        spec.device = resolve_device(device)
    else:
        if (run_dir / "config.json").exists():
            raise UserError(
                f"--out {run_dir}: holds a training run already (resume it with --resume, or "
                "choose another folder)"
            )
        if run_dir.exists() and not run_dir.is_dir():
            raise UserError(f"--out {run_dir}: exists and is not a folder")
        algo = algorithm(algo_name, scenario)
        overrides = read_config_file(config_path) if config_path else {}
        cfg = make_config(algo, overrides, config_path or algo.name)
        check_fits(algo, scenario, cfg, config_path or algo.name)
        n = episodes if episodes is not None else 200
        if not 1 <= n <= 1_000_000:
            raise UserError(f"--episodes must be in 1..1000000, got {n}")
        seed = seed if seed is not None else 0
        if not 0 <= seed < 2**63:
            raise UserError(f"--seed must be in 0..{2**63 - 1}, got {seed}")
        spec = RunSpec(algo.name, cfg, seed, n, "", scenario)
        spec.device = resolve_device(device)
        command = (
            f"uasnet train {scenario_path} --algo {algo.name} --episodes {n} "
            f"--seed {spec.seed}" + (f" --config {config_path}" if config_path else "")
        )
        _start_run(spec, run_dir, device, command)
    return _run(spec, run_dir, resume, progress)


def _start_run(spec: RunSpec, run_dir: Path, device_asked: str, command: str) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(
        run_dir / "config.json",
        {
            **spec.settings(),
            "device": device_asked,
            "scenario": spec.scenario.model_dump(mode="json"),
            "scenario_hash": scenario_hash(spec.scenario),
            "config_hash": spec.config_hash,
            "config_docs": dqn.config_docs(type(spec.config)),
            "command": command,
            "versions": versions(),
        },
    )


def train_spec(spec: RunSpec, run_dir: str | Path, command: str, progress: bool = False) -> Path:
    """Train `spec` in `run_dir`, or resume it there (a run folder of this very spec), or
    return its policy when it is finished; for callers that build the scenario themselves
    (`uasnet experiment run`). `spec.device` is what was asked: auto, cpu or cuda."""
    run_dir = Path(run_dir)
    asked = spec.device
    spec.device = resolve_device(asked)
    if (run_dir / "config.json").is_file():
        recorded = read_run(run_dir)
        if (recorded.config_hash, scenario_hash(recorded.scenario)) != (
            spec.config_hash,
            scenario_hash(spec.scenario),
        ):
            raise UserError(f"{run_dir}: holds a training run of another configuration")
        if (run_dir / "policy.onnx").is_file() and max(_checkpoints(run_dir), default=-1) >= (
            spec.episodes
        ):
            return run_dir / "policy.onnx"
        return _run(spec, run_dir, True, progress)
    _start_run(spec, run_dir, asked, command)
    return _run(spec, run_dir, False, progress)


def _run(spec: RunSpec, run_dir: Path, resume: bool, progress: bool) -> Path:
    keep_freed_memory()
    cfg = spec.config
    torch.manual_seed(spec.seed)
    learner = make_learner(spec)
    env = UasnetVectorEnv(spec.scenario, num_envs=cfg.num_envs, seed=spec.seed)
    rows: list[dict[str, Any]] = []
    wall_before = 0.0
    checkpoints = _checkpoints(run_dir)
    if resume and checkpoints:
        path = checkpoints[max(checkpoints)]
        state = load_checkpoint(path, spec)
        replay_file = state.get("replay_file", "")
        if replay_file:
            replay = torch.load(path.parent / replay_file, map_location="cpu", weights_only=True)
            state["replay"] = replay["replay"]
        learner.load_state_dict(state)
        wall_before = float(state.get("wall_s", 0.0))
        rows = read_metrics(run_dir, learner.episodes_done)
    env.core.next_episode = learner.episodes_done
    rounds_per_checkpoint = max(1, math.ceil(cfg.checkpoint_every / cfg.num_envs))
    agents = spec.scenario.fleet.count
    started = time.monotonic()
    trained = math.ceil(spec.episodes / cfg.num_envs) * cfg.num_envs  # whole rounds
    bar = tqdm(
        total=trained,
        initial=min(learner.episodes_done, trained),
        desc=f"train {spec.algo} on {spec.scenario.name}",
        unit="ep",
        disable=not progress,
        dynamic_ncols=True,
    )
    with bar:
        round_index = learner.episodes_done // cfg.num_envs
        while learner.episodes_done < spec.episodes:
            steps_before = learner.env_steps
            t0 = time.monotonic()
            new = learner.play_round(env, spec.episodes)
            elapsed = time.monotonic() - t0
            wall = wall_before + time.monotonic() - started
            for r in new:
                r.update(env_steps=learner.env_steps, wall_s=round(wall, 3))
            rows.extend(new)
            round_index += 1
            _write_metrics(run_dir, rows)
            if round_index % rounds_per_checkpoint == 0 or learner.episodes_done >= spec.episodes:
                _write_checkpoint(run_dir, learner, spec, wall)
            rate = (learner.env_steps - steps_before) * cfg.num_envs * agents / max(elapsed, 1e-9)
            explore = (
                {"eps": f"{new[0]['epsilon']:.2f}"}
                if "epsilon" in new[0]
                else {"entropy": f"{new[0]['entropy']:.2f}"}
            )
            bar.set_postfix(
                cost=f"{sum(r['cost'] for r in new) / len(new):.1f}", **explore,
                steps_s=f"{rate:.0f}",
            )  # fmt: skip
            bar.update(min(len(new), trained - bar.n))
    plot_learning_curves(
        {spec.algo: [float(r["cost"]) for r in rows]},
        run_dir / "learning_curve.png",
        f"{spec.algo} on {spec.scenario.name} (seed {spec.seed})",
        COST_LABEL[spec.scenario.problem],
    )
    return export_learner(learner, spec, run_dir / "policy.onnx")


def load_run_learner(run_dir: str | Path, checkpoint: int | None = None) -> tuple[RunSpec, Any]:
    """The RunSpec of RUN_DIR and its learner (on the CPU) at the checkpoint of episode
    `checkpoint` (default: the newest)."""
    run_dir = Path(run_dir)
    spec = read_run(run_dir)
    spec.device = "cpu"
    checkpoints = _checkpoints(run_dir)
    if not checkpoints:
        raise UserError(f"{run_dir}: no checkpoints yet")
    if checkpoint is None:
        checkpoint = max(checkpoints)
    if checkpoint not in checkpoints:
        raise UserError(
            f"{run_dir}: no checkpoint at episode {checkpoint} (there are: "
            f"{', '.join(str(k) for k in sorted(checkpoints))})"
        )
    learner = make_learner(spec)
    learner.load_state_dict(load_checkpoint(checkpoints[checkpoint], spec))
    return spec, learner


def export(run_dir: str | Path, out: str | Path, checkpoint: int | None = None) -> Path:
    """`uasnet export`: the policy of a run's checkpoint (default: the newest) as ONNX."""
    if Path(out).is_dir():
        raise UserError(f"--out {out}: is a folder; give the path of the ONNX file to write")
    spec, learner = load_run_learner(run_dir, checkpoint)
    return export_learner(learner, spec, out)
