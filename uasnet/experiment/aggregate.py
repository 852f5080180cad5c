"""The finished trials of a plan as OUT/results.csv (one row per trial), OUT/summary.md (mean
± sd over training seeds per grid cell, and the thesis' checks) and OUT/<name>.png."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.files import write_json, write_text
from uasnet.experiment.grid import Plan, Trial
from uasnet.experiment.spec import POLICY_FIELD, Check
from uasnet.experiment.trial import EPISODE_METRICS, finished

PROBLEM_METRICS = {
    "packet_loss": ("packet_loss", "fading", "overflow", "sensor_energy_j"),
    "aoi": ("aoi_mean_s", "aoi_peak_s", "uav_energy_j"),
}


def _results(plan: Plan, store: Path) -> list[tuple[Trial, dict[str, Any]]]:
    out = []
    for t in plan.trials:
        result = finished(store / t.key)
        if result is None:
            raise ValueError(f"trial {t.key} is not finished")
        out.append((t, result))
    return out


def _cell_key(plan: Plan, trial: Trial) -> tuple[Any, ...]:
    return tuple(trial.cell[f] for f in [*plan.sweep_fields, POLICY_FIELD])


def cells(plan: Plan, store: Path) -> list[dict[str, Any]]:
    """One entry per grid cell (variant x policy): its fields, the per-seed means of every
    metric, and the mean learning curve."""
    grouped: dict[tuple[Any, ...], list[tuple[Trial, dict[str, Any]]]] = {}
    for t, r in _results(plan, store):
        grouped.setdefault(_cell_key(plan, t), []).append((t, r))
    entries = []
    for members in grouped.values():
        trial = members[0][0]
        per_seed = {m: [r["metrics"][m] for _, r in members] for m in EPISODE_METRICS}
        episodes = {
            m: [v for _, r in members for v in r["per_episode"][m]] for m in EPISODE_METRICS
        }
        curves = [r["curve"] for _, r in members if r["curve"]]
        n = min((len(c) for c in curves), default=0)
        entries.append(
            {
                "cell": trial.cell,
                "learned": trial.seed is not None,
                "seeds": [t.seed for t, _ in members],
                "trials": [t.key for t, _ in members],
                "per_seed": per_seed,
                "per_episode": episodes,
                "curve": np.mean([c[:n] for c in curves], axis=0).tolist() if n else [],
            }
        )
    return entries


def spread_values(entry: dict[str, Any], metric: str) -> list[float]:
    """What a cell's ± is over: its training seeds' means, or, for a heuristic or a single
    seed, its evaluation episodes."""
    if entry["learned"] and len(entry["seeds"]) > 1:
        return list(entry["per_seed"][metric])
    return list(entry["per_episode"][metric])


def mean_sd(values: list[float]) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def _matches(cell: dict[str, Any], selection: dict[str, Any]) -> bool:
    return all(cell.get(k) == v for k, v in selection.items())


def check_result(check: Check, entries: list[dict[str, Any]]) -> dict[str, Any]:
    """The measured relative change of `check`, and whether its direction and magnitude hold
    (magnitude: within a factor of two of the thesis' change)."""
    m = check.metric.value

    def value(selection: dict[str, Any]) -> float | None:
        vals = [v for e in entries if _matches(e["cell"], selection) for v in e["per_seed"][m]]
        return float(np.mean(vals)) if vals else None

    of, against = value(check.of), value(check.against)
    row: dict[str, Any] = {
        "text": check.text, "metric": m, "thesis_change_pct": check.thesis_change_pct,
        "expect": "lower" if check.lower else "higher",
        "of": of, "against": against, "measured_change_pct": None, "direction": "n/a",
        "magnitude": "n/a",
    }  # fmt: skip
    if of is None or against is None or against == 0:
        return row
    change = (of - against) / abs(against) * 100.0
    thesis = check.thesis_change_pct
    same_sign = change != 0 and (change < 0) == check.lower
    row.update(measured_change_pct=change, direction="holds" if same_sign else "does not hold")
    if thesis:
        row["magnitude"] = (
            "holds" if same_sign and 0.5 <= change / thesis <= 2.0 else "does not hold"
        )
    return row


def write_results_csv(plan: Plan, store: Path, target: Path) -> None:
    metrics = list(EPISODE_METRICS)
    head = ["experiment", "budget_scale", *plan.sweep_fields, POLICY_FIELD, "algo", "seed",
            "train_episodes", "eval_episodes", "eval_seed", *metrics, "train_wall_s",
            "eval_wall_s", "trial_wall_s", "trial"]  # fmt: skip
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for t, r in _results(plan, store):
        w.writerow(
            [
                plan.experiment.name,
                plan.budget_scale,
                *(t.cell[f] for f in plan.sweep_fields),
                t.policy,
                t.record.get("algo", t.record.get("heuristic")),
                "" if t.seed is None else t.seed,
                r["train_episodes"],
                r["eval_episodes"],
                r["eval_seed"],
                *(f"{r['metrics'][m]:.6g}" for m in metrics),
                r["train_wall_s"],
                r["eval_wall_s"],
                r.get("trial_wall_s", ""),
                t.key,
            ]
        )
    write_text(target, buf.getvalue())


def _fmt(v: float | None, digits: int = 2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def summary_markdown(
    plan: Plan, entries: list[dict[str, Any]], checks: list[dict[str, Any]]
) -> str:
    ex = plan.experiment
    lines = [f"# {ex.name}", ""]
    if plan.reduced:
        cut = []
        if plan.budget_scale != 1.0:
            cut.append(f"x{plan.budget_scale:g} of the file's training episodes")
        if plan.seeds != ex.seeds:
            cut.append(f"training seeds {plan.seeds} of {ex.seeds}")
        lines += [f"**Reduced budget: {'; '.join(cut)}. Not the full experiment.**", ""]
    lines += [f"Thesis ({ex.thesis or 'claim'}): {ex.claim}", ""]
    lines += [
        f"Scenario `{ex.scenario}`"
        + (f", overrides {ex.overrides}" if ex.overrides else "")
        + f"; training seeds {plan.seeds}; evaluation: "
        f"{plan.trials[0].record['evaluation']['episodes']} episodes from seed "
        f"{ex.evaluation.seed}.",
        "",
        "Mean ± sd over training seeds of each seed's mean over the evaluation episodes; a "
        "heuristic, or a learner with one seed, shows ± sd over its evaluation episodes.",
        "",
    ]
    metrics = PROBLEM_METRICS[plan.problem.value]
    head = [*plan.sweep_fields, POLICY_FIELD, "seeds", *metrics]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in entries:
        cells = []
        for m in metrics:
            mu, sd = mean_sd(spread_values(e, m))
            cells.append(f"{mu:.2f} ± {sd:.2f}")
        fields = [str(e["cell"][f]) for f in [*plan.sweep_fields, POLICY_FIELD]]
        n = str(len(e["seeds"])) if e["learned"] else "-"
        lines.append("| " + " | ".join([*fields, n, *cells]) + " |")
    if checks:
        lines += ["", "## The thesis' claims", "",
                  "| claim | metric | thesis | measured | direction | magnitude (within 2x) |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for c in checks:
            measured = c["measured_change_pct"]
            shown = "-" if measured is None else f"{measured:+.1f} %"
            thesis = c["thesis_change_pct"]
            claimed = f"{thesis:+.1f} %" if thesis is not None else c["expect"]
            lines.append(
                f"| {c['text']} | {c['metric']} | {claimed} | {shown} "
                f"({_fmt(c['of'])} vs {_fmt(c['against'])}) | {c['direction']} | "
                f"{c['magnitude']} |"
            )
    return "\n".join(lines) + "\n"


def aggregate(plan: Plan, store: Path, out: Path) -> list[Path]:
    """Write results.csv, summary.md, summary.json and the figure; return their paths."""
    from uasnet.experiment.figures import draw

    entries = cells(plan, store)
    checks = [check_result(c, entries) for c in plan.experiment.checks]
    write_results_csv(plan, store, out / "results.csv")
    write_text(out / "summary.md", summary_markdown(plan, entries, checks))
    write_json(
        out / "summary.json",
        {"experiment": plan.experiment.name, "budget_scale": plan.budget_scale,
         "seeds": plan.seeds, "file_seeds": plan.experiment.seeds,
         "claim": plan.experiment.claim, "checks": checks,
         "cells": [{k: v for k, v in e.items() if k != "per_episode"} for e in entries]},
    )  # fmt: skip
    figure = draw(plan, store, entries, out / f"{plan.experiment.name}.png")
    return [out / "results.csv", out / "summary.md", out / "summary.json", figure]
