"""Scenario files: every shipped file loads; bad files fail with file, field and expectation."""

from __future__ import annotations

import subprocess
import textwrap
from pathlib import Path

import pytest
import yaml

from scenarios import Problem, ScenarioError, load_scenario, scenario_from_dict
from scenarios.loader import dump_resolved
from sitl.model.field import sensor_positions
from tests.harness.paths import SCENARIO_DIR, SHIPPED

REQUIRED = {"demo", "madrl_sa_paper", "mfhppo_paper", "mfhppo_normal", "mfhppo_square"}


def test_required_scenarios_are_shipped() -> None:
    assert REQUIRED <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_loads_and_round_trips(name: str) -> None:
    sc = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    again = scenario_from_dict(yaml.safe_load(dump_resolved(sc)), source_dir=Path(sc.source_dir))
    assert again == sc
    assert sc.frames >= 1


def test_paper_settings() -> None:
    ch3 = load_scenario(SCENARIO_DIR / "madrl_sa_paper.yaml")
    assert (ch3.problem, ch3.sensors.count, ch3.fleet.count, ch3.sensors.queue_len) == (
        Problem.PACKET_LOSS,
        100,
        10,
        40,
    )
    assert ch3.fleet.trajectory.kind == "lawnmower"
    for name, layout in [
        ("mfhppo_paper", "uniform"),
        ("mfhppo_normal", "normal"),
        ("mfhppo_square", "square"),
    ]:
        ch4 = load_scenario(SCENARIO_DIR / f"{name}.yaml")
        assert (ch4.problem, ch4.fleet.count, ch4.sensors.count, ch4.frames) == (
            Problem.AOI,
            20,
            100,
            40,
        )
        assert ch4.sensors.layout == layout
        assert ch4.fleet.altitude_m == 120


def test_shipped_name_lookup() -> None:
    assert load_scenario("demo").name == "demo"


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


BAD = [
    (
        "problem: packet_loss\nname: x\nfleet: {trajectory: {kind: lawnmower}}\n"
        "sensors: {count: -3}\n",
        ["sensors.count", "greater than or equal to 1", "-3"],
    ),
    ("name: x\nproblem: aoi\nsensor: {count: 3}\n", ["sensor", "unknown field"]),
    ("name: x\nproblem: nonsense\n", ["problem", "packet_loss", "aoi"]),
    ("name: x\n", ["problem", "missing"]),
    ("name: x\nproblem: aoi\nfleet: {speed_levels_m_s: [5, 40]}\n", ["fleet", "40", "cruise band"]),
    ("name: x\nproblem: packet_loss\n", ["trajectory"]),
    ("name: x\nproblem: aoi\nsensors: {layout: file}\n", ["sensors", "file"]),
    ("name: x\nproblem: aoi\ntime: {duration_s: 10.5}\n", ["time", "whole number"]),
    ("name: x\nproblem: aoi\nchannel: {ber: 0.5}\n", ["channel", "k1"]),
    ("- just\n- a list\n", ["expected a mapping", "list"]),
    ("name: x\nproblem: aoi\narea: {size_m: [100, oops]}\n", ["area.size_m[1]", "oops"]),
    ("name: [unclosed\n", ["not valid YAML", "line"]),
    (
        "name: x\nproblem: aoi\nfleet: {count: 2, start: list, start_positions_m: [[1, 1]]}\n",
        ["start_positions_m", "2 expected, 1 given"],
    ),
]


@pytest.mark.parametrize(("text", "needles"), BAD)
def test_bad_scenario_message_names_file_and_field(
    tmp_path: Path, text: str, needles: list[str]
) -> None:
    p = write(tmp_path, text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p)
    msg = str(exc.value)
    assert str(p) in msg
    for needle in needles:
        assert needle in msg, (needle, msg)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.yaml")


def test_file_layout_reads_csv_relative_to_scenario(tmp_path: Path) -> None:
    (tmp_path / "field.csv").write_text("north_m,east_m\n10,20\n30,40\n500,600\n")
    p = write(
        tmp_path, "name: x\nproblem: aoi\nsensors: {count: 3, layout: file, file: field.csv}\n"
    )
    pts = sensor_positions(load_scenario(p))
    assert pts.tolist() == [[10, 20], [30, 40], [500, 600]]


@pytest.mark.parametrize(
    ("csv", "needle"),
    [
        ("1,2\n3,4\n", "lists 2 sensors"),
        ("1,2\nx,4\n3,3\n", "row 2"),
        ("1,2\n2,2\n5000,1\n", "outside"),
    ],
)
def test_file_layout_errors(tmp_path: Path, csv: str, needle: str) -> None:
    (tmp_path / "field.csv").write_text(csv)
    p = write(
        tmp_path, "name: x\nproblem: aoi\nsensors: {count: 3, layout: file, file: field.csv}\n"
    )
    with pytest.raises(ScenarioError, match=needle):
        sensor_positions(load_scenario(p))


def test_cli_check_prints_resolved(uasnet_cmd: list[str]) -> None:
    out = subprocess.run(
        [*uasnet_cmd, "scenario", "check", "scenarios/demo.yaml"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=SCENARIO_DIR.parent,
    )
    assert out.returncode == 0, out.stderr
    resolved = yaml.safe_load(out.stdout)
    assert resolved["channel"]["carrier_hz"] == 2e9  # a default, filled in
    assert resolved["sensors"]["count"] == 30


@pytest.mark.parametrize("cmd", [["scenario", "check"], ["eval"]])
def test_cli_bad_scenario_is_one_clear_error(
    tmp_path: Path, uasnet_cmd: list[str], cmd: list[str]
) -> None:
    p = write(tmp_path, "name: x\nproblem: aoi\nsensors: {count: many}\n")
    out = subprocess.run([*uasnet_cmd, *cmd, str(p)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert str(p) in out.stderr and "sensors.count" in out.stderr and "many" in out.stderr
