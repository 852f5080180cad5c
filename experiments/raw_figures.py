"""What the figure scripts drawn from docs/figures/aoi_paper_results.json share: the
--figures / --out command line, reading the file, and one clear line and exit status 2 when
it cannot be read or holds no runs for the figure."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS_FILE = "aoi_paper_results.json"


def figure_main(
    doc: str | None,
    default_png: str,
    block: str,
    read: Callable[[dict[str, Any]], tuple[Sequence[Any], Any]],
    draw: Callable[[Any, Any, Path], int],
    argv: list[str] | None,
) -> int:
    """Parse --figures / --out, `read` the results (the runs found and what else `draw`
    needs; a missing key or bad value is a user error), and `draw` them to --out."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures"), help="raw figures folder")
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures" / default_png))
    args = ap.parse_args(argv)
    path = Path(args.figures) / RESULTS_FILE
    try:
        found, extra = read(json.loads(path.read_text()))
    except (OSError, KeyError, ValueError, TypeError) as err:
        print(f"error: {path}: cannot read the raw figures ({err!r})", file=sys.stderr)
        return 2
    if not found:
        print(f"error: {path}: no runs under {block}", file=sys.stderr)
        return 2
    print(f"{draw(found, extra, Path(args.out))} runs drawn to {args.out}")
    return 0
