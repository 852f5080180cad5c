"""UAV tracks of one policy over several scenarios, one panel each: the thesis' Fig. 5
(20 UAVs under MF-HPPO on the uniform, normal and square sensor layouts).

    python experiments/trajectory_figure.py mfhppo_paper mfhppo_normal mfhppo_square \\
        --policy runs/mfhppo_paper_s0/policy.onnx --out docs/figures/trajectories.png

Each panel is evaluation episode 0 of `--seed` (`uasnet eval`'s episode seeds), with the
episode's mean AoI in its title. `--policy` is a policy file or a heuristic's name; a file
flies every scenario whose sensor count, problem and fleet size match it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from policies.evaluate import run_episodes  # noqa: E402
from policies.plots import plot_trajectory_panels  # noqa: E402
from scenarios.errors import UserError  # noqa: E402
from scenarios.loader import load_scenario  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("scenarios", nargs="+", help="scenario files or shipped names")
    ap.add_argument("--policy", required=True, help="a policy file or a heuristic's name")
    ap.add_argument("--seed", type=int, default=1000, help="evaluation seed (episode 0 drawn)")
    ap.add_argument("--title", help="figure title (default: the policy)")
    ap.add_argument("--out", required=True, help="PNG file to write")
    args = ap.parse_args(argv)
    panels = []
    try:
        for name in args.scenarios:
            sc = load_scenario(name)
            log = run_episodes(sc, args.policy, 1, args.seed, progress=False)
            aoi = float(log.per_frame["aoi_mean_s"][0].mean())
            panels.append((log, sc, f"{sc.name} ({sc.sensors.layout.value}): mean AoI {aoi:.2f} s"))
    except UserError as exc:
        print(f"trajectory_figure: {exc}", file=sys.stderr)
        return 2
    plot_trajectory_panels(panels, Path(args.out), args.title or f"UAV tracks under {args.policy}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
