"""The `uasnet mission run` invocation the benchmarks share: free loopback ports probed here,
results in `out`, no progress bar."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from tests.harness.ports import free_api_block, free_gcs_port, free_udp_block  # noqa: E402


def mission_command(scenario_path: str, out: Path, n_uav: int, *extra: str) -> list[str]:
    """`uasnet mission run SCENARIO --out OUT` on free ports (API, GCS, radio, lockstep
    control), plus `extra` (e.g. --speedup 10, --lockstep, --policy, --seed)."""
    taken: set[int] = set()
    api, gcs = free_api_block(n_uav, taken), free_gcs_port(n_uav, taken)
    radio, control = free_udp_block(n_uav, taken), free_udp_block(1, taken)
    return [
        sys.executable, "-m", "uasnet", "mission", "run", scenario_path,
        "--out", str(out), "--api-base-port", str(api), "--gcs-port", str(gcs),
        "--radio-base-port", str(radio), "--control-port", str(control), "--quiet", *extra,
    ]  # fmt: skip
