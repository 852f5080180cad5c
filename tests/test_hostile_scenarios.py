"""Hostile scenario files (issue 9): whatever a file holds, `uasnet scenario check` ends in
one clean `uasnet: FILE: ...` error (exit 2) or accepts it, within a bounded time and
memory; and a file it accepts runs (a world is built and stepped from it)."""

from __future__ import annotations

import contextlib
import io
import time
import tracemalloc
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from policies.runtime.loader import load_policy
from scenarios import load_scenario
from sitl.model.world import World
from uasnet.cli import main

pytestmark = pytest.mark.property

BASE: dict[str, Any] = {
    "name": "hostile",
    "problem": "aoi",
    "area": {"size_m": [500.0, 500.0]},
    "time": {"duration_s": 5.0},
    "sensors": {"count": 8},
    "fleet": {"count": 2},
}
FIELDS = [
    ("area", "size_m"), ("area", "home", "lat_deg"), ("area", "home", "alt_m"),
    ("time", "dt_frame_s"), ("time", "duration_s"), ("time", "physics_hz"),
    ("time", "train_substeps"), ("sensors", "count"), ("sensors", "clusters"),
    ("sensors", "layout"), ("sensors", "queue_len"), ("sensors", "lambda_pkt"),
    ("sensors", "battery_levels"), ("sensors", "initial_aoi_s"), ("sensors", "file"),
    ("channel", "carrier_hz"), ("channel", "los_a"), ("channel", "ber"),
    ("channel", "max_modulation"), ("channel", "coverage_radius_m"), ("fleet", "count"),
    ("fleet", "altitude_m"), ("fleet", "limits", "v_max_m_s"), ("fleet", "speed_levels_m_s"),
    ("fleet", "start"), ("fleet", "start_positions_m"), ("fleet", "trajectory", "kind"),
    ("fleet", "trajectory", "waypoints"), ("network", "gcs_port"),
    ("network", "api_base_port"), ("network", "bind_address"), ("network", "signing_key_hex"),
    ("policy", "per_uav"), ("run", "seed"), ("run", "speedup"), ("description",), ("name",),
]  # fmt: skip
HOSTILE_VALUES = st.one_of(
    st.sampled_from(
        [
            0,
            -1,
            1,
            2,
            3,
            7,
            1e-300,
            1e300,
            1e38,
            -1e38,
            2**63,
            2**64,
            10**30,
            float("inf"),
            float("-inf"),
            float("nan"),
            "",
            "x" * 10_000,
            None,
            True,
            [],
            {},
            [1.0],
            [float("inf"), 1.0],
            [[0.0, 0.0]],
            "file",
            "clusters",
            "list",
            "lawnmower",
            "0.0.0.0",
            "a" * 64,
            65535,
            65000,
            1000,
            100_000,
            10_000,
            {"1": "rsa"},
            {7: "rsa"},
        ]
    ),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=30),
    st.recursive(
        st.none() | st.integers() | st.text(max_size=5),
        lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=5), c, max_size=4),
        max_leaves=20,
    ),
)


def put(data: dict[str, Any], path: tuple[str, ...], value: Any) -> None:
    node = data
    for key in path[:-1]:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    node[path[-1]] = value


def check(path: Path) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["scenario", "check", str(path)])
    return code, err.getvalue()


def assert_clean(path: Path) -> int:
    tracemalloc.start()
    t0 = time.process_time()
    try:
        code, err = check(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.process_time() - t0 < 5.0, "scenario check took more than 5 s of CPU"
    assert peak < 200 * 2**20, f"scenario check took {peak >> 20} MiB"
    if code == 0:
        assert err == ""
    else:
        assert code == 2, err
        assert err.startswith(f"uasnet: {path}") or err.startswith(f"uasnet: {path.parent}"), err
        assert "Traceback" not in err
    return code


def runs(path: Path) -> None:
    """An accepted file runs: the world is built, reset and stepped with a heuristic."""
    sc = load_scenario(path)
    world = World(sc)
    world.reset([0])
    policy = load_policy("rstd" if sc.problem.value == "aoi" else "rsa", sc)
    policy.reset([0])
    for _ in range(min(2, sc.frames)):
        world.step(policy.act(world.observe()))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.lists(st.tuples(st.sampled_from(FIELDS), HOSTILE_VALUES), min_size=1, max_size=4))
def test_hostile_fields_end_in_one_clean_error_or_a_runnable_scenario(
    tmp_path_factory: pytest.TempPathFactory, edits: list[tuple[tuple[str, ...], Any]]
) -> None:
    data = yaml.safe_load(yaml.safe_dump(BASE))
    for path, value in edits:
        put(data, path, value)
    folder = tmp_path_factory.mktemp("hostile")
    target = folder / "s.yaml"
    target.write_text(yaml.safe_dump(data))
    if assert_clean(target) == 0:
        runs(target)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.binary(max_size=300))
def test_any_bytes_end_in_one_clean_error(
    tmp_path_factory: pytest.TempPathFactory, blob: bytes
) -> None:
    target = tmp_path_factory.mktemp("bytes") / "s.yaml"
    target.write_bytes(b"name: h\nproblem: aoi\n" + blob)
    assert_clean(target)


LAUGHS = "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 9)
)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (LAUGHS + "name: h\nproblem: aoi\ndescription: *a8\n", "aliases (*a0) are not allowed"),
        ("name: h\nproblem: aoi\ndescription: " + "[" * 20_000 + "]" * 20_000 + "\n",
         "nested deeper than 32 levels"),
        ("name: h\nproblem: aoi\ntime:\n  duration_s: .inf\n", "finite number"),
        ("name: h\nproblem: aoi\narea:\n  size_m: [.inf, .inf]\n", "finite number"),
        ("name: h\nproblem: aoi\ntime:\n  dt_frame_s: 1.0e-300\n",
         "greater than or equal to 0.001"),
        ("name: h\nproblem: aoi\ntime:\n  dt_frame_s: 0.001\n  duration_s: 1000\n",
         "1000000 frames; at most 100000"),
        ("name: h\nproblem: aoi\nsensors:\n  layout: clusters\n  clusters: 1000000000\n",
         "less than or equal to 100000"),
        ("name: h\nproblem: aoi\nnetwork:\n  gcs_port: 65535\n", "ports end at 65535"),
        ("name: h\nproblem: aoi\nfleet:\n  count: 1000\nsensors:\n  count: 100000\n",
         "UAV-sensor pairs"),
        ("name: h\nproblem: aoi\nnetwork:\n  bind_address: nowhere.example\n", "IPv4 address"),
        ("name: h\nproblem: aoi\nsensors:\n  layout: file\n  file: bad.csv\n  count: 2\n",
         "bad.csv: sensor positions file is not UTF-8 text"),
        ("name: h\nproblem: aoi\nsensors:\n  layout: file\n  file: inf.csv\n  count: 2\n",
         "row 3: expected 2 finite numbers"),
        ("name: h\nproblem: aoi\nsensors:\n  layout: file\n  file: missing.csv\n  count: 2\n",
         "missing.csv: cannot read sensor positions"),
        ("name: h\nproblem: aoi\n" + "#" * (2 << 20) + "\n", "larger than 1024 KiB"),
    ],
    ids=["billion-laughs", "deep", "inf-duration", "inf-area", "tiny-frame", "many-frames",
         "clusters", "gcs-port", "memory", "bind", "csv-bytes", "csv-inf", "csv-missing",
         "huge-file"],
)  # fmt: skip
def test_the_probes_findings_are_clean_errors(tmp_path: Path, text: str, expected: str) -> None:
    (tmp_path / "bad.csv").write_bytes(b"north_m,east_m\n1,2\n\xff\xfe,3\n")
    (tmp_path / "inf.csv").write_text("north_m,east_m\n1,2\ninf,3\n")
    target = tmp_path / "s.yaml"
    target.write_text(text)
    assert assert_clean(target) == 2
    assert expected in check(target)[1]


@pytest.mark.parametrize(
    ("policy", "expected"),
    [
        ("default: lqcaa", "policy.default: unknown policy 'lqcaa'"),
        ("default: lqca", "policy.default: policy 'lqca' solves the packet_loss problem"),
        ("default: gone.onnx", "policy.default: policy file gone.onnx not found"),
        ("per_uav: {1: rsa}", "policy.per_uav[1]: policy 'rsa' solves the packet_loss"),
    ],
)
def test_a_policy_that_would_not_load_fails_the_check(
    tmp_path: Path, policy: str, expected: str
) -> None:
    target = tmp_path / "s.yaml"
    target.write_text(f"name: h\nproblem: aoi\npolicy:\n  default: rstd\n  {policy}\n"
                      .replace("default: rstd\n  default:", "default:"))  # fmt: skip
    code, err = check(target)
    assert code == 2 and expected in err, err


def test_the_catalogue_names_exactly_the_loaders_policies() -> None:
    from policies.runtime.catalogue import HEURISTICS
    from policies.runtime.loader import FACTORIES

    assert set(HEURISTICS) == set(FACTORIES)
    for name, problem in HEURISTICS.items():
        assert FACTORIES[name].problem is problem
