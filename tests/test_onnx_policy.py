"""Exported policies (policies.runtime.onnx_policy): real ONNX files run by onnxruntime,
checked against the scenario they are to fly, and refused clearly when they do not fit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from policies.runtime.features import feature_size
from policies.runtime.loader import load_policy
from policies.runtime.protocol import PolicyError
from scenarios import load_scenario
from sitl.model.interface import NO_SENSOR
from sitl.model.world import World
from tests.harness.paths import ROOT
from tests.harness.world import make_scenario, packet_loss_scenario
from tests.policy_files import write_linear_policy


@pytest.fixture
def demo():  # type: ignore[no-untyped-def]
    return load_scenario(ROOT / "scenarios" / "demo.yaml")


def test_packet_loss_policy_file_acts_as_its_weights_say(tmp_path: Path, demo) -> None:  # type: ignore[no-untyped-def]
    f = write_linear_policy(tmp_path / "p.onnx", demo, seed=3)
    policy = load_policy(str(f.path), demo)
    assert policy.problem is demo.problem and "p.onnx" in policy.name
    world = World(demo)
    world.reset([11, 12])
    for _ in range(5):
        obs = world.observe()
        act = policy.act(obs)
        ref = f.logits(obs, demo)
        j = demo.sensors.count
        pick = ref["sensor_logits"].argmax(-1)
        want_sensor = np.where(pick >= j, NO_SENSOR, pick).reshape(2, 3)
        np.testing.assert_array_equal(act.sensor, want_sensor)
        np.testing.assert_array_equal(
            act.modulation, ref["modulation_logits"].argmax(-1).reshape(2, 3) + 1
        )
        levels = np.asarray(demo.fleet.speed_levels_m_s)
        np.testing.assert_array_equal(
            act.speed_m_s, levels[ref["speed_logits"].argmax(-1)].reshape(2, 3)
        )
        world.step(act)


def test_one_uav_observation_works_as_a_companion_builds_it(tmp_path: Path, demo) -> None:  # type: ignore[no-untyped-def]
    f = write_linear_policy(tmp_path / "p.onnx", demo)
    policy = load_policy(str(f.path), demo)
    world = World(demo)
    world.reset([1])
    obs = world.observe()
    whole = policy.act(obs)
    one = policy.act(obs.select((0, 2)))
    assert one.sensor.shape == () and int(one.sensor) == int(whole.sensor[0, 2])


def test_recurrent_state_is_carried_and_reset(tmp_path: Path) -> None:
    sc = make_scenario()
    f = write_linear_policy(tmp_path / "r.onnx", sc, seed=5, recurrent=8)
    policy = load_policy(str(f.path), sc)
    assert policy.recurrent
    world = World(sc)
    world.reset([4])
    obs = world.observe()
    policy.reset(0)
    first = policy.act(obs)
    assert first.velocity_ne_m_s.shape == (1, 3, 2)
    assert np.all(np.isfinite(first.velocity_ne_m_s))
    s1 = policy._state.copy()
    assert s1.shape == (3, 8) and np.any(s1 != 0.0)  # state_out of the first call
    policy.act(obs)
    s2 = policy._state.copy()
    assert not np.allclose(s1, s2)  # the same observation, another state: carried over
    policy.reset(0)
    again = policy.act(obs)
    np.testing.assert_allclose(policy._state, s1)  # reset: back to a zero state
    np.testing.assert_array_equal(again.sensor, first.sensor)


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda d, t: write_linear_policy(t, packet_loss_scenario(sensors={"count": 12})),
         "the number of sensors is 12 in the file, 30 in the scenario"),
        (lambda d, t: write_linear_policy(t, make_scenario(sensors={"count": 30})),
         "the problem is 'aoi' in the file, 'packet_loss' in the scenario"),
        (lambda d, t: write_linear_policy(t, d, speed_levels_m_s="[5, 10]"),
         "the speed levels (m/s) is [5.0, 10.0] in the file"),
        (lambda d, t: write_linear_policy(t, d, max_modulation=3),
         "the number of modulations is 3 in the file"),
        (lambda d, t: write_linear_policy(t, d, n_sensors=None),
         "metadata field 'n_sensors' is missing"),
        (lambda d, t: write_linear_policy(t, d, features="uasnet-obs/0"),
         "observation encoding 'uasnet-obs/0'"),
        (lambda d, t: write_linear_policy(t, d, uasnet_format="other/9"),
         "format 'other/9'"),
        (lambda d, t: write_linear_policy(t, d, n_sensors="thirty"),
         "'n_sensors' must be an integer"),
        (lambda d, t: t.write_bytes(b"not a model at all"), "is not a usable ONNX model"),
    ],
)  # fmt: skip
def test_a_policy_file_that_does_not_fit_is_refused_clearly(
    tmp_path: Path,
    demo,
    make,
    needle: str,  # type: ignore[no-untyped-def]
) -> None:
    path = tmp_path / "bad.onnx"
    make(demo, path)
    with pytest.raises(PolicyError) as err:
        load_policy(str(path), demo)
    assert needle in str(err.value) and str(path) in str(err.value)


def test_a_missing_policy_file_is_named(tmp_path: Path, demo) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(PolicyError, match="does not exist"):
        load_policy(str(tmp_path / "nowhere.onnx"), demo)


def test_eval_runs_a_policy_file(tmp_path: Path, demo, uasnet_cmd: list[str]) -> None:  # type: ignore[no-untyped-def]
    f = write_linear_policy(tmp_path / "p.onnx", demo)
    out = tmp_path / "out"
    run = subprocess.run(
        [*uasnet_cmd, "eval", str(ROOT / "scenarios" / "demo.yaml"), "--policy", str(f.path),
         "--episodes", "2", "--out", str(out), "--quiet"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["episodes"] == 2 and m["generated"] > 0


def test_companion_refuses_a_policy_file_for_another_scenario(
    tmp_path: Path, uasnet_cmd: list[str]
) -> None:
    other = packet_loss_scenario(sensors={"count": 12})
    f = write_linear_policy(tmp_path / "other.onnx", other)
    run = subprocess.run(
        [*uasnet_cmd, "companion", "--connect", "udpin://127.0.0.1:0",
         "--radio", "udpout://127.0.0.1:9", "--scenario", str(ROOT / "scenarios" / "demo.yaml"),
         "--uav", "0", "--policy", str(f.path)],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert "number of sensors is 12 in the file, 30 in the scenario" in run.stderr


def test_feature_size_matches_the_encoding(demo) -> None:  # type: ignore[no-untyped-def]
    from policies.runtime.features import encode

    world = World(demo)
    world.reset([0])
    x = encode(world.observe(), demo)
    assert x.shape == (1, 3, feature_size(30)) and x.dtype == np.float32
    assert np.all(np.isfinite(x)) and np.abs(x).max() <= 5.0


def test_the_runtime_loads_policy_files_without_torch(tmp_path: Path, demo) -> None:  # type: ignore[no-untyped-def]
    f = write_linear_policy(tmp_path / "p.onnx", demo)
    code = (
        "import sys; from scenarios import load_scenario; "
        "from policies.runtime.loader import load_policy; "
        f"load_policy({str(f.path)!r}, load_scenario({str(ROOT / 'scenarios' / 'demo.yaml')!r})); "
        "assert 'torch' not in sys.modules, 'torch was imported'"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
