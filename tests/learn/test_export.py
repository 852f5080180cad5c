"""An exported policy file decides as the trained networks do: on 1,000 observations the
torch-free OnnxPolicy, the torch graph it was exported from and the learner's own acting
path (greedy, epsilon 0) choose the same actions, for every head and parameter layout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from policies.envs.spaces import raw_from_action
from policies.learners import runs
from policies.runtime.loader import load_policy
from policies.runtime.onnx_policy import OnnxPolicy
from scenarios import load_scenario
from scenarios.schema import Problem
from sitl.model.interface import Observation
from sitl.model.world import World
from tests.learn.conftest import write_config

OBSERVATIONS = 1_000


def observations(sc, n: int) -> Observation:
    """n UAV observations (worlds x frames x UAVs) from episodes flown by the random
    heuristic of the scenario's problem."""
    world = World(sc)
    pol = load_policy("rsa" if sc.problem is Problem.PACKET_LOSS else "rstd", sc)
    seeds = list(range(20))
    world.reset(seeds)
    pol.reset(seeds)
    frames = []
    while sum(o.time_s.size for o in frames) < n:
        obs = world.observe()
        frames.append(obs)
        world.step(pol.act(obs))
    stacked = {
        f: np.concatenate([getattr(o, f) for o in frames]) for f in Observation.__dataclass_fields__
    }
    return Observation(**stacked)


@pytest.mark.parametrize(
    ("algo", "changes"),
    [("madrl_sa", {}), ("madrl_sa_thesis", {"num_envs": 2}), ("drl_sa", {}),
     ("madrl_sa", {"architecture": "mlp", "head": "branching", "share_parameters": False}),
     ("madrl_sa", {"head": "branching", "share_parameters": False}),
     ("madrl_sa", {"head": "flat"}), ("drl_sa", {"head": "flat"}),
     ("madrl_sa", {"architecture": "mlp", "head": "flat", "share_parameters": True,
                   "batching": "loop"}),
     ("madrl_sa", {"work_conserving": False}),
     ("drl_sa", {"work_conserving": True, "head": "branching", "mask_unreachable": False})],
)  # fmt: skip
def test_exported_file_chooses_the_torch_policys_actions(
    tmp_path: Path, short_demo: Path, algo: str, changes: dict
) -> None:
    out = tmp_path / "run"
    cfg = write_config(tmp_path, **changes)
    onnx_path = runs.train(str(short_demo), algo, out, str(cfg), episodes=4, seed=1,
                           device="cpu", progress=False)  # fmt: skip
    spec = runs.read_run(out)
    spec.device = "cpu"
    learner = runs.make_learner(spec)
    ckpt = max(runs._checkpoints(out).items())[1]
    learner.load_state_dict(runs.load_checkpoint(ckpt, spec))
    sc = load_scenario(short_demo)
    obs = observations(sc, OBSERVATIONS)
    torch_action = runs.greedy_policy(learner, algo).act(obs)
    onnx_policy = OnnxPolicy(onnx_path, sc)
    assert onnx_policy.per_uav and onnx_policy.meta["algorithm"] == algo
    onnx_action = onnx_policy.act(obs)
    for name in ("sensor", "modulation", "speed_m_s"):
        np.testing.assert_array_equal(getattr(onnx_action, name), getattr(torch_action, name))
    # the acting path of training (per world, agents in order) agrees as well
    from policies.envs.spaces import sensor_mask
    from policies.runtime.features import encode

    i = sc.fleet.count
    feats = encode(obs, sc).reshape(-1, i, encode(obs, sc).shape[-1])
    mask = sensor_mask(obs).reshape(-1, i, sc.sensors.count + 1)
    greedy = learner.greedy(feats, mask).reshape(-1, 3)
    np.testing.assert_array_equal(greedy, raw_from_action(sc, onnx_action).reshape(-1, 3))
    assert obs.time_s.size >= OBSERVATIONS
    # decisions vary (not a constant policy)
    assert len(np.unique(onnx_action.sensor)) > 3


def test_a_per_uav_file_refuses_a_fleet_of_another_size(tmp_path: Path, short_demo: Path) -> None:
    from policies.runtime.protocol import PolicyError

    cfg = str(write_config(tmp_path))
    path = runs.train(str(short_demo), "madrl_sa", tmp_path / "run", cfg, episodes=2,
                      device="cpu", progress=False)  # fmt: skip
    sc = load_scenario(short_demo)
    bigger = sc.model_copy(update={"fleet": sc.fleet.model_copy(update={"count": 4})})
    with pytest.raises(PolicyError, match="the number of UAVs"):
        OnnxPolicy(path, bigger)
