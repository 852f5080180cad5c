"""The thesis-vs-uasnet table of docs/results.md: every check of every experiment result
folder (its summary.json, written by `uasnet experiment run`), one Markdown row each, with
the budget each was run at.

    python experiments/claims_table.py results/quick/*/ > claims.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def budget(summary: dict) -> str:
    parts = [f"x{summary['budget_scale']:g}"]
    if summary.get("seeds") != summary.get("file_seeds"):
        parts.append(f"seeds {summary.get('seeds')} of {len(summary.get('file_seeds', []))}")
    return ", ".join(parts)


def rows(folder: Path) -> list[str]:
    summary = json.loads((folder / "summary.json").read_text())
    out = []
    for c in summary["checks"]:
        thesis = (
            f"{c['thesis_change_pct']:+.0f} %" if c["thesis_change_pct"] is not None
            else c["expect"]
        )  # fmt: skip
        measured = c["measured_change_pct"]
        shown = "-" if measured is None else f"{measured:+.0f} %"
        out.append(
            f"| {summary['experiment']} | {c['text']} | {thesis} | {shown} | {c['direction']} | "
            f"{c['magnitude']} | {budget(summary)} |"
        )
    if not summary["checks"]:
        out.append(
            f"| {summary['experiment']} | (qualitative: see the figure) | - | - | - | - | "
            f"{budget(summary)} |"
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("folders", nargs="+", type=Path)
    args = ap.parse_args()
    print("| experiment | claim | thesis | uasnet | direction | magnitude (2x) | budget |")
    print("|---|---|---|---|---|---|---|")
    for folder in args.folders:
        if (folder / "summary.json").is_file():
            print("\n".join(rows(folder)))


if __name__ == "__main__":
    main()
