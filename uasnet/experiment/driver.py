"""`uasnet experiment run`: the plan's unfinished trials as Ray Tune trials, then the
aggregation.

Ray runs locally by default (a fresh local instance, `address="local"`) or joins a cluster
(`--address auto` or `ray://host:port`); every worker must then see OUT on shared storage,
since each trial reads its trial.json and writes its folder there. Tune only schedules: what
a trial computed lives in its folder of the store, so a trial finished before (in this
experiment or, with `--store`, another) is never submitted again, and a trial killed midway
resumes from its training run's newest checkpoint when the same command runs again.

Ray's console output (its banners, Tune's status tables, the workers' logs) goes to
OUT/ray.log; the console shows one line per finished trial and an overall progress bar.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from tqdm import tqdm

from scenarios.errors import UserError
from uasnet.experiment.grid import Plan, Trial
from uasnet.experiment.trial import finished, write_trial


@dataclass(frozen=True)
class RaySettings:
    address: str | None = None
    """None: a fresh local Ray instance; else what ray.init takes (auto, ray://host:port)."""
    cpus: int | None = None
    """CPUs of the local instance (None: all of this machine's)."""
    max_concurrent: int | None = None
    """Trials at once (None: as many as the resources allow)."""
    cpus_per_trial: float = 1.0
    gpus_per_trial: float = 0.0
    max_failures: int = 2
    """Retries of a trial whose worker died (each resumes from its checkpoint)."""


class Interrupted(UserError):
    """The experiment stopped (Ctrl-C) before every trial finished."""

    exit_code = 130


def _trainable(config: dict[str, Any]) -> dict[str, Any]:
    from uasnet.experiment.trial import run_trial

    result = run_trial(Path(config["trial_dir"]), device=config["device"])
    return {"key": result["key"], "train_wall_s": result["train_wall_s"]}


@contextmanager
def _console_to(log_path: Path) -> Iterator[tuple[IO[str], IO[str]]]:
    """Send this process's stdout and stderr (file descriptors 1 and 2: Ray's native
    processes inherit them) to `log_path`; yield the real console's two streams."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    out = os.fdopen(os.dup(saved[0]), "w", buffering=1)
    err = os.fdopen(os.dup(saved[1]), "w", buffering=1)
    with log_path.open("ab") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield out, err
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            out.close()
            err.close()


CONNECT_TIMEOUT_S = 10.0


def check_reachable(address: str) -> None:
    """A clear error, not Ray's minutes of retries, when nothing listens at a HOST:PORT (or
    ray://HOST:PORT) address; `auto` is left to Ray, which looks for a cluster on this node."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        if address != "auto":
            raise UserError(f"--address {address}: expected auto, HOST:PORT or ray://HOST:PORT")
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise UserError(
            f"--address {address}: no Ray cluster answers there ({exc.strerror or exc}); start "
            "one with `ray start --head`, or leave --address out for a local instance"
        ) from None


def shown_metric(plan: Plan) -> str:
    """The metric of a finished trial's console line: the figure's, or the problem's main
    one when the figure plots training curves."""
    y = plan.experiment.figure.y.value
    return (
        y
        if y != "cost"
        else ("packet_loss" if plan.problem.value == "packet_loss" else "aoi_mean_s")
    )


def describe(trial: Trial) -> str:
    seed = f", seed {trial.seed}" if trial.seed is not None else ""
    return ", ".join(f"{k}={v}" for k, v in trial.cell.items()) + seed


def _ray_trials(plan: Plan, store: Path, settings: RaySettings, out: Path, console: Any) -> None:
    import ray
    from ray import tune

    device = "cuda" if settings.gpus_per_trial > 0 else "cpu"
    try:
        ray.init(
            address=settings.address or "local",
            num_cpus=settings.cpus if settings.address is None else None,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.ERROR,
        )
    except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ValueError here
        where = f"--address {settings.address}" if settings.address else "a local Ray instance"
        raise UserError(f"{where}: Ray did not start ({type(exc).__name__}: {exc})") from None
    todo = {t.key: t for t in plan.trials if finished(store / t.key) is None}
    by_dir = {str((store / k).resolve()): t for k, t in todo.items()}
    bar_total = len({t.key for t in plan.trials})
    stdout, stderr = console
    bar = tqdm(
        total=bar_total, initial=bar_total - len(todo), desc=plan.experiment.name,
        unit="trial", file=stderr, dynamic_ncols=True,
    )  # fmt: skip
    failures: list[str] = []

    class Progress(tune.Callback):
        """One console line per finished trial, and the bar. Tune pickles its callbacks
        with the experiment state: this one's state (streams, the bar) stays behind."""

        def __init__(self, state: dict[str, Any]) -> None:
            self.state = state

        def __getstate__(self) -> dict[str, Any]:
            return {"state": {}}

        def on_trial_complete(self, iteration: int, trials: Any, trial: Any, **info: Any) -> None:
            s = self.state
            t = s["by_dir"][trial.config["trial_dir"]]
            result = finished(s["store"] / t.key) or {}
            value = result.get("metrics", {}).get(s["y"])
            shown = f"{s['y']} {value:.2f}" if isinstance(value, float) else "done"
            s["bar"].write(
                f"trial {t.key}: {describe(t)}: {shown} "
                f"(train {result.get('train_wall_s', 0):.0f} s)",
                file=s["stdout"],
            )
            s["bar"].update(1)

        def on_trial_error(self, iteration: int, trials: Any, trial: Any, **info: Any) -> None:
            s = self.state
            t = s["by_dir"][trial.config["trial_dir"]]
            s["failures"].append(f"{describe(t)} (see {s['store'] / t.key} and {s['log']})")
            s["bar"].write(f"trial {t.key}: {describe(t)}: FAILED", file=s["stdout"])

    progress = Progress(
        {"by_dir": by_dir, "store": store, "y": shown_metric(plan), "bar": bar,
         "stdout": stdout, "failures": failures, "log": out / "ray.log"}
    )  # fmt: skip

    try:
        resources = {"cpu": settings.cpus_per_trial, "gpu": settings.gpus_per_trial}
        tuner = tune.Tuner(
            tune.with_resources(_trainable, resources),
            param_space={"trial_dir": tune.grid_search(list(by_dir)), "device": device},
            tune_config=tune.TuneConfig(
                max_concurrent_trials=settings.max_concurrent or 0, reuse_actors=True
            ),
            run_config=tune.RunConfig(
                name=f"{plan.experiment.name}-{time.strftime('%Y%m%d-%H%M%S')}",
                storage_path=str((out / "ray_results").resolve()),
                verbose=0,
                callbacks=[progress],
                failure_config=tune.FailureConfig(max_failures=settings.max_failures),
            ),
        )
        with bar:
            tuner.fit()
    finally:
        ray.shutdown()
    if failures:
        raise UserError(
            f"{len(failures)} trial(s) failed: "
            + "; ".join(failures)
            + " (the finished ones are kept: fix and run the same command again)"
        )


def run_trials(plan: Plan, store: Path, out: Path, settings: RaySettings) -> int:
    """Run every unfinished trial of `plan` on Ray; returns how many were run."""
    for t in plan.trials:
        write_trial(store / t.key, t.record)
    todo = {t.key for t in plan.trials if finished(store / t.key) is None}
    total = len({t.key for t in plan.trials})
    all_seeds = plan.experiment.seeds
    sys.stdout.write(
        f"{plan.experiment.name}: {total} trials, {total - len(todo)} finished before, "
        f"{len(todo)} to run (budget scale {plan.budget_scale:g}"
        + (f", seeds {plan.seeds} of {plan.experiment.seeds}" if plan.seeds != all_seeds else "")
        + ")\n"
    )
    sys.stdout.flush()
    if not todo:
        return 0
    with _console_to(out / "ray.log") as console:
        _ray_trials(plan, store, settings, out, console)
    left = [t for t in plan.trials if finished(store / t.key) is None]
    if left:
        raise Interrupted(
            f"interrupted: {len(left)} of {total} trials unfinished; run the same command to "
            "resume them"
        )
    return len(todo)
