"""Sim-to-SITL agreement (issue 4, part 5), reduced: `uasnet eval` vs real-time SITL missions.

One policy (lqca) x 5 seeds on demo.yaml (the full 2 policies x 5 seeds is
benchmarks/sim_to_sitl.py; docs/results.md has the figures). Each seed: one in-process
episode and one `uasnet mission run --speedup 10` (fleet + radios + one companion process per
UAV over loopback UDP); the means over the seeds of packet loss and AoI must agree within the
issue's 10 %. Measured for lqca on demo (2-CPU VM): packet loss -1.7 % and +2.0 %, mean AoI
-4.5 % and +5.0 % in two runs (a real-time mission does not repeat itself; the standard error
of the packet-loss difference over 5 seeds is about 6 %). The shipped 120 s demo, not a
shorter copy: on a 60 s copy packet loss was +7.7 %, too close to the 10 % line for a test.
Slow (about 2-3 minutes): run with `pytest -m slow`.
"""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType

import numpy as np
import pytest

from tests.harness.paths import ROOT

pytestmark = [pytest.mark.slow, pytest.mark.realtime, pytest.mark.timeout(900)]
POLICY = "lqca"
SEEDS = range(5)
TOLERANCE = 0.10


def _bench() -> ModuleType:
    path = ROOT / "benchmarks" / "sim_to_sitl.py"
    spec = importlib.util.spec_from_file_location("sim_to_sitl_bench", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def measured(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, float]]:
    bench = _bench()
    tmp = tmp_path_factory.mktemp("agreement")
    scen = str(ROOT / "scenarios" / "demo.yaml")
    ev, mi = [], []
    for seed in SEEDS:
        ev.append(bench.summary(bench.run_eval(scen, POLICY, seed)))
        m, _ = bench.run_mission(scen, POLICY, seed, 10.0, tmp / f"seed{seed}", 3)
        assert m["mission"]["failed_companions"] == []
        assert m["mission"]["frames_recorded"] == 120
        mi.append(bench.summary(m))
    keys = ("total", "aoi_mean_s")
    return {
        "eval": {k: float(np.mean([r[k] for r in ev])) for k in keys},
        "mission": {k: float(np.mean([r[k] for r in mi])) for k in keys},
    }


def rel_diff(m: dict[str, dict[str, float]], key: str) -> float:
    return abs(m["mission"][key] - m["eval"][key]) / m["eval"][key]


def test_mean_aoi_agrees_within_10_percent(measured: dict[str, dict[str, float]]) -> None:
    assert rel_diff(measured, "aoi_mean_s") <= TOLERANCE, measured


def test_mean_packet_loss_agrees_within_10_percent(measured: dict[str, dict[str, float]]) -> None:
    assert rel_diff(measured, "total") <= TOLERANCE, measured
