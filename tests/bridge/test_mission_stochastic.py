"""Stochastic policies in SITL missions (issue 13): every companion draws from its own
stream, policy_stream(episode_seed, uav) (sitl.model.seeds), the very numbers `uasnet eval`
draws for that UAV, so a lockstep mission with a random policy gives eval's per-frame costs
exactly, and the UAVs' random choices are independent of each other."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from policies.evaluate import run_episodes
from scenarios import load_scenario
from sitl.model.seeds import episode_seeds
from sitl.records import read_records
from tests.harness.mission import COST_FIELDS, quiet_demo, run_mission

pytestmark = pytest.mark.timeout(300)


def short_mission_scenario(tmp_path: Path, problem: str) -> Path:
    """demo.yaml, quiet (no GPS noise, no wind), 12 frames, flown at 30 m (a short climb);
    for the AoI problem the UAVs fly the policy's velocity instead of the lawnmower."""
    path = quiet_demo(tmp_path, time={"duration_s": 12.0})
    data = yaml.safe_load(path.read_text())
    data["problem"] = problem
    data["fleet"]["altitude_m"] = 30.0
    if problem == "aoi":
        data["fleet"].pop("trajectory")
        data["fleet"]["start"] = "home"
        data["policy"]["default"] = "rstd"
    path.write_text(yaml.safe_dump(data))
    return path


def decisions(out: Path, uav: int) -> list[dict]:
    return [json.loads(line) for line in (out / "decisions" / f"uav_{uav}.jsonl").open()]


@pytest.mark.parametrize(
    ("problem", "policy", "seed"),
    # slow tests (make test-all); in the default suite tests/test_policy_streams.py holds a
    # companion's random draws equal to eval's for every (world, UAV), for rsa and rstd
    [pytest.param("packet_loss", "rsa", 11, marks=pytest.mark.slow),
     pytest.param("packet_loss", "rsa", 3, marks=pytest.mark.slow),
     pytest.param("aoi", "rstd", 11, marks=pytest.mark.slow),
     pytest.param("aoi", "rstd", 3, marks=pytest.mark.slow)],
)  # fmt: skip
def test_random_policies_fly_as_eval_draws(
    tmp_path: Path, problem: str, policy: str, seed: int
) -> None:
    scen = short_mission_scenario(tmp_path, problem)
    out = tmp_path / "out"
    run = run_mission(scen, out, "--policy", policy, "--seed", str(seed))
    assert run.returncode == 0, run.stdout + run.stderr

    sc = load_scenario(scen)
    substeps = round(sc.time.physics_hz * sc.time.dt_frame_s)
    ev = run_episodes(sc, policy, 1, seed, progress=False, substeps=substeps)
    records = read_records(out / "records.jsonl")
    assert len(records) == sc.frames == 12
    for name in (*COST_FIELDS, "aoi_mean_s"):
        series = np.array([float(getattr(r.result, name)[0]) for r in records])
        np.testing.assert_allclose(series, ev.per_frame[name][0], rtol=0, atol=1e-9,
                                   err_msg=f"{policy} seed {seed}: {name} per frame")  # fmt: skip
    episode_seed = episode_seeds(seed, 1)[0]
    logs = [decisions(out, k) for k in range(sc.fleet.count)]
    for k, log in enumerate(logs):
        for d in log:  # the same random speeds or goals: the same tracks
            truth = ev.positions_ned_m[0, d["frame"], k]
            assert np.abs(np.asarray(d["position_ned_m"]) - truth).max() < 0.05, (k, d["frame"])
        assert {json.dumps(d["policy_stream"]) for d in log} == {
            json.dumps({"episode_seed": episode_seed, "uav": k})
        }
    # independent draws: no two UAVs make the same random choices frame after frame
    key = ("modulation", "speed_m_s") if problem == "packet_loss" else ("sensor",)
    choices = [[tuple(d[f] for f in key) for d in log] for log in logs]
    for a in range(len(choices)):
        for b in range(a + 1, len(choices)):
            same = sum(x == y for x, y in zip(choices[a], choices[b], strict=True))
            assert same < len(choices[a]) // 2, (a, b, same)
