"""MF-HPPO's parts: the hybrid policy's log-prob and entropy, the recurrent minibatch (the
rollout's log-probs reproduced before the first update), resume, and the recurrent export
(the LSTM state carried from frame to frame by the torch-free OnnxPolicy)."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from policies.envs.vector import UasnetVectorEnv
from policies.learners import runs
from policies.learners.mf_hppo import HppoLearner, hybrid_log_prob
from policies.runtime.onnx_policy import OnnxPolicy
from scenarios import load_scenario
from sitl.model.world import World
from tests.harness.paths import ROOT
from tests.learn.conftest import TINY_HPPO, aoi_copy, write_hppo_config


def test_hybrid_log_prob_and_entropy_are_the_sums_of_their_parts() -> None:
    logits = torch.tensor([[1.0, 2.0, -1e9]])
    mean = torch.tensor([[0.1, -0.2]])
    log_std = torch.tensor([[-0.5, 0.0]])
    velocity = torch.tensor([[0.3, 0.4]])
    logp_d, logp_c, ent_d, ent_c = hybrid_log_prob(
        logits, mean, log_std, torch.tensor([1]), velocity
    )
    z = math.e + math.e**2
    p1, p2 = math.e / z, math.e**2 / z
    assert logp_d.item() == pytest.approx(2.0 - math.log(z), abs=1e-6)
    assert ent_d.item() == pytest.approx(-(p1 * math.log(p1) + p2 * math.log(p2)), abs=1e-6)
    sd = [math.exp(-0.5), 1.0]
    expected_c = sum(
        -0.5 * ((v - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi)
        for v, m, s in zip((0.3, 0.4), (0.1, -0.2), sd, strict=True)
    )
    assert logp_c.item() == pytest.approx(expected_c, abs=1e-6)
    assert ent_c.item() == pytest.approx(
        sum(0.5 + 0.5 * math.log(2 * math.pi) + math.log(s) for s in sd), abs=1e-6
    )
    # and as torch.distributions has them, on a batch with masked choices
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(6, 5, generator=g)
    logits[:, 2] = -1e9
    mean, velocity = torch.randn(6, 2, generator=g).tanh(), torch.randn(6, 2, generator=g)
    log_std = torch.full((1, 2), -0.3)
    sensor = torch.tensor([0, 1, 3, 4, 0, 1])
    logp_d, logp_c, ent_d, ent_c = hybrid_log_prob(logits, mean, log_std, sensor, velocity)
    cat = torch.distributions.Categorical(logits=logits)
    normal = torch.distributions.Normal(mean, log_std.exp().expand_as(mean))
    torch.testing.assert_close(logp_d, cat.log_prob(sensor))
    torch.testing.assert_close(ent_d, cat.entropy())
    torch.testing.assert_close(logp_c, normal.log_prob(velocity).sum(-1))
    torch.testing.assert_close(ent_c, normal.entropy().sum(-1))


@pytest.mark.parametrize(
    "changes", [{}, {"share_parameters": True}, {"lstm_skip": True}], ids=["", "shared", "skip"]
)
def test_the_recurrent_minibatch_reproduces_the_rollouts_log_probs(
    tmp_path: Path, changes: dict
) -> None:
    sc = load_scenario(aoi_copy(tmp_path, 20))
    algo = runs.algorithm("mf_hppo", sc)
    cfg = runs.make_config(algo, {**TINY_HPPO, "num_envs": 3, **changes}, "t")
    learner = HppoLearner(sc, cfg, seed=0, device="cpu")
    roll, _, _ = learner.collect(UasnetVectorEnv(sc, num_envs=3, seed=0))
    world = torch.arange(3).repeat_interleave(4)
    start = torch.arange(4).repeat(3) * 5
    with torch.no_grad():
        ev = learner.evaluate_chunks(roll, world, start)
    assert ev["logp_d"].shape == (5, sc.fleet.count, 12)
    assert (ev["logp_d"] - ev["old_d"]).abs().max() < 1e-6
    assert (ev["logp_c"] - ev["old_c"]).abs().max() < 1e-6
    # the stored states matter: chunks started from zeros instead would not agree
    assert roll.h is not None and roll.h[5:].abs().max() > 0.01
    zero = HppoLearner(sc, cfg, seed=0, device="cpu")
    zero.net.load_state_dict(learner.net.state_dict())
    roll.h, roll.c = torch.zeros_like(roll.h), torch.zeros_like(roll.c)
    with torch.no_grad():
        wrong = zero.evaluate_chunks(roll, world, start)
    assert (wrong["logp_c"] - wrong["old_c"]).abs().max() > 1e-4


def test_an_episode_end_is_a_sequence_boundary(tmp_path: Path) -> None:
    """A rollout is one episode per world and starts from a zero LSTM state."""
    sc = load_scenario(aoi_copy(tmp_path, 10))
    cfg = runs.make_config(runs.algorithm("mf_hppo"), {**TINY_HPPO, "sequence_length": 0}, "t")
    learner = HppoLearner(sc, cfg, seed=1, device="cpu")
    env = UasnetVectorEnv(sc, num_envs=2, seed=1)
    first, _, _ = learner.collect(env)
    second, _, _ = learner.collect(env)
    assert first.h is not None and second.h is not None
    assert first.h[0].abs().max() == 0 and second.h[0].abs().max() == 0
    assert first.obs.shape[0] == second.obs.shape[0] == sc.frames


def test_an_annealed_log_std_follows_its_schedule_and_is_not_learned(tmp_path: Path) -> None:
    sc = load_scenario(aoi_copy(tmp_path, 10))
    algo = runs.algorithm("mf_hppo", sc)
    annealed = {"log_std_anneal_episodes": 4, "log_std_final": -1.5}
    learner = HppoLearner(sc, runs.make_config(algo, {**TINY_HPPO, **annealed}, "t"), 0, "cpu")
    env = UasnetVectorEnv(sc, num_envs=2, seed=0)
    for expected in (-0.5, -1.0, -1.5, -1.5):  # after 0, 2, 4 and 6 episodes
        learner.play_round(env, 8)
        assert torch.allclose(learner.log_std, torch.tensor(expected))  # the update left it
    assert learner.updates == 4 * 2 * 2
    # the thesis' learned log std moves with the same rounds
    learned = HppoLearner(sc, runs.make_config(algo, TINY_HPPO, "t"), 0, "cpu")
    learned.play_round(UasnetVectorEnv(sc, num_envs=2, seed=0), 8)
    assert (learned.log_std - (-0.5)).abs().max() > 1e-5


def test_a_resumed_run_ends_with_the_uninterrupted_runs_weights(tmp_path: Path) -> None:
    scen = aoi_copy(tmp_path, 10)
    cfg = write_hppo_config(tmp_path)
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    runs.train(str(scen), "mf_hppo", whole, str(cfg), episodes=6, seed=4, device="cpu",
               progress=False)  # fmt: skip
    # the state a run killed after its first checkpoint leaves behind
    shutil.copytree(whole, cut)
    (cut / "policy.onnx").unlink()
    for later in ("episode_000004.pt", "episode_000006.pt"):
        (cut / "checkpoints" / later).unlink()
    runs.train(str(scen), "mf_hppo", cut, None, device="cpu", resume=True, progress=False)
    a = torch.load(whole / "checkpoints" / "episode_000006.pt", weights_only=True)
    b = torch.load(cut / "checkpoints" / "episode_000006.pt", weights_only=True)
    for key in a["net"]:
        assert torch.equal(a["net"][key], b["net"][key]), key
    assert torch.equal(a["log_std"], b["log_std"]) and a["rng"] == b["rng"]
    assert a["updates"] == b["updates"] > 0

    def rows(run: Path) -> list[dict[str, str]]:
        return [{k: v for k, v in r.items() if k != "wall_s"}
                for r in csv.DictReader((run / "metrics.csv").open())]  # fmt: skip

    assert rows(whole) == rows(cut) and len(rows(cut)) == 6


@pytest.mark.parametrize(
    ("algo", "changes"),
    [("mf_hppo", {}), ("mf_hppo_no_lstm", {}), ("mf_hppo", {"lstm_skip": True})],
    ids=["mf_hppo", "mf_hppo_no_lstm", "mf_hppo_skip"],
)
def test_the_exported_file_flies_an_episode_as_torch_does(
    tmp_path: Path, algo: str, changes: dict
) -> None:
    """40 frames of 4 worlds: OnnxPolicy (state carried by the runtime) and the torch graph
    (state carried in-process) choose the same sensors and velocities every frame."""
    scen = aoi_copy(tmp_path, 40)
    out = tmp_path / "run"
    path = runs.train(str(scen), algo, out, str(write_hppo_config(tmp_path, **changes)),
                      episodes=2, seed=2, device="cpu", progress=False)  # fmt: skip
    spec = runs.read_run(out)
    spec.device = "cpu"
    learner = runs.make_learner(spec)
    learner.load_state_dict(runs.load_checkpoint(max(runs._checkpoints(out).items())[1], spec))
    sc = load_scenario(scen)
    onnx_policy, torch_policy = OnnxPolicy(path, sc), runs.greedy_policy(learner, algo)
    assert onnx_policy.recurrent is (algo == "mf_hppo")
    world, seeds = World(sc), [3, 4, 5, 6]
    world.reset(seeds)
    onnx_policy.reset(seeds)
    torch_policy.reset(seeds)
    sensors = []
    for _ in range(sc.frames):
        obs = world.observe()
        a, b = onnx_policy.act(obs), torch_policy.act(obs)
        np.testing.assert_array_equal(a.sensor, b.sensor)
        np.testing.assert_allclose(a.velocity_ne_m_s, b.velocity_ne_m_s, atol=1e-5)
        sensors.append(a.sensor)
        world.step(a)
    assert len(np.unique(sensors)) > 3
    v_max = sc.fleet.limits.v_max_m_s
    assert np.all(np.hypot(*np.moveaxis(a.velocity_ne_m_s, -1, 0)) <= v_max + 1e-6)


def test_a_sequence_length_that_does_not_divide_the_episode_is_one_clear_error(
    tmp_path: Path,
) -> None:
    from uasnet.cli import main

    scen = aoi_copy(tmp_path, 12)
    cfg = write_hppo_config(tmp_path, sequence_length=5)
    code = main(["train", str(scen), "--algo", "mf_hppo", "--config", str(cfg), "--out",
                 str(tmp_path / "run"), "--quiet"])  # fmt: skip
    assert code == 2
    assert not (tmp_path / "run" / "config.json").exists()  # nothing to resume or clear


@pytest.mark.parametrize(
    "changes",
    [{"joint_ratio": False}, {"share_parameters": True}, {"batching": "loop"},
     {"value_norm": False}, {"per_sensor_actor": False}, {"lstm": False},
     {"mean_field": False}, {"sequence_length": 2, "minibatches": 3},
     {"reward_signal": "own"}, {"lstm_skip": True}],
)  # fmt: skip
def test_every_switch_trains(tmp_path: Path, changes: dict) -> None:
    """One round under each switch: finite losses, and every parameter group moves."""
    sc = load_scenario(aoi_copy(tmp_path, 10))
    cfg = runs.make_config(runs.algorithm("mf_hppo"), {**TINY_HPPO, **changes}, "t")
    learner = HppoLearner(sc, cfg, seed=3, device="cpu")
    before = {k: v.clone() for k, v in learner.net.state_dict().items()}
    rows = learner.play_round(UasnetVectorEnv(sc, num_envs=2, seed=3), 10)
    assert all(math.isfinite(r["loss"]) and math.isfinite(r["entropy"]) for r in rows)
    moved = [k for k, v in learner.net.state_dict().items() if not torch.equal(v, before[k])]
    assert {k.split(".")[0] for k in moved} >= {"encoder", "sensor_head", "velocity_head",
                                                  "value_head"}  # fmt: skip


def test_own_rewards_credit_the_first_uav_that_delivers_a_sensors_update(tmp_path: Path) -> None:
    from sitl.model.world import OUTCOME_NAMES

    sc = load_scenario(aoi_copy(tmp_path, 10))
    cfg = runs.make_config(runs.algorithm("mf_hppo"), {**TINY_HPPO, "reward_signal": "own"}, "t")
    learner = HppoLearner(sc, cfg, seed=0, device="cpu")
    j = sc.sensors.count
    aoi = np.arange(2 * j, dtype=float).reshape(2, j)
    ok, faded = OUTCOME_NAMES.index("success"), OUTCOME_NAMES.index("faded")
    sensor = np.array([[4, 4, j], [1, 2, 3]])  # world 0: two UAVs on sensor 4, one idle
    outcome = np.array([[ok, ok, OUTCOME_NAMES.index("idle")], [ok, faded, ok]])
    got = learner.agent_rewards(np.zeros(2), aoi, sensor, {"outcome": outcome})
    expected = np.array([[aoi[0, 4], 0.0, 0.0], [aoi[1, 1], 0.0, aoi[1, 3]]]).T / j
    np.testing.assert_allclose(got, expected)
    team_cfg = runs.make_config(
        runs.algorithm("mf_hppo"), {**TINY_HPPO, "reward_signal": "team"}, "t"
    )
    team = HppoLearner(sc, team_cfg, 0, "cpu")
    np.testing.assert_allclose(
        team.agent_rewards(np.array([-3.0, -4.0]), aoi, sensor, {"outcome": outcome}),
        [[-3.0, -4.0]] * 3,
    )


@pytest.mark.timeout(300)
def test_a_short_mf_hppo_run_on_the_aoi_demo_beats_rstd(tmp_path: Path) -> None:
    """96 episodes of aoi_demo with a small network and lr 2e-3 (about 8 s): the greedy
    policy's mean AoI is below RSTD's on the same evaluation episodes (measured: 0.73 x;
    0.70 x with training seed 1)."""
    from policies.evaluate import run_episodes, summarise

    cfg = write_hppo_config(tmp_path, hidden=64, lstm_size=32, sensor_hidden=32,
                            learning_rate=2e-3, num_envs=8, epochs=8, minibatches=4,
                            sequence_length=0, checkpoint_every=48)  # fmt: skip
    scen = ROOT / "scenarios" / "aoi_demo.yaml"
    policy = runs.train(str(scen), "mf_hppo", tmp_path / "run", str(cfg), episodes=96, seed=0,
                        device="cpu", progress=False)  # fmt: skip
    sc = load_scenario(scen)
    learned = summarise(run_episodes(sc, str(policy), 16, 77, progress=False))["aoi"]
    rstd = summarise(run_episodes(sc, "rstd", 16, 77, progress=False))["aoi"]
    assert learned["mean_s"] < 0.9 * rstd["mean_s"], (learned, rstd)


@pytest.mark.parametrize("skip", [False, True])
def test_the_skip_connection_feeds_the_heads_the_hidden_layer_beside_the_lstm(
    tmp_path: Path, skip: bool
) -> None:
    """With the LSTM's weights at zero its output is the same for every input: the velocity
    and the value then depend on the observation only through the skip connection."""
    sc = load_scenario(aoi_copy(tmp_path, 10))
    cfg = runs.make_config(runs.algorithm("mf_hppo"), {**TINY_HPPO, "lstm_skip": skip}, "t")
    net = HppoLearner(sc, cfg, seed=0, device="cpu").net
    assert net.lstm is not None
    with torch.no_grad():
        net.lstm.w.zero_()
    obs, _ = UasnetVectorEnv(sc, num_envs=2, seed=0).reset()
    x = torch.as_tensor(np.ascontiguousarray(np.swapaxes(obs, 0, 1)))  # (A, 2 worlds, F)
    state = net.zero_state(2, torch.device("cpu"))
    with torch.no_grad():
        z, _ = net.body(x, state)
        _, mean, value = net.heads(z, x)
    assert z.shape[-1] == TINY_HPPO["lstm_size"] + (TINY_HPPO["hidden"] if skip else 0)
    differs = not torch.equal(mean[:, 0], mean[:, 1]) and not torch.equal(value[:, 0], value[:, 1])
    assert differs is skip
