"""The CSV files a scenario names (sensor positions, waypoint loops), read and checked when
the scenario is loaded, so that `uasnet scenario check` refuses a file that would not run."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from scenarios.errors import ScenarioError
from scenarios.schema import Layout, Scenario, TrajectoryKind

MAX_CSV_BYTES = 64 * 1024 * 1024
MAX_WAYPOINTS_PER_UAV = 10_000


def resolve_path(scenario: Scenario, relative: str) -> Path:
    """A path named in a scenario, taken relative to the scenario file's folder."""
    q = Path(relative)
    if q.is_absolute() or scenario.source_dir is None:
        return q
    return Path(scenario.source_dir) / q


def read_points_csv(path: Path, columns: int, what: str) -> NDArray[np.float64]:
    """Rows of finite numbers (a header row of names is skipped); a clear error on anything
    else: a missing or unreadable file, bad bytes, a short row, inf or nan."""
    try:
        if path.stat().st_size > MAX_CSV_BYTES:
            raise ScenarioError(f"{path}: {what} file larger than {MAX_CSV_BYTES >> 20} MiB")
        with path.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read {what} ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: {what} file is not UTF-8 text (byte {exc.start}: {exc.reason})"
        ) from None
    except csv.Error as exc:
        raise ScenarioError(f"{path}: {what} file is not CSV ({exc})") from None
    out: list[list[float]] = []
    for lineno, row in enumerate(rows, start=1):
        try:
            vals = [float(x) for x in row[:columns]]
        except ValueError:
            if lineno == 1:
                continue  # header
            raise ScenarioError(
                f"{path}: row {lineno}: expected {columns} numbers, got {row[: columns + 1]}"
            ) from None
        if len(vals) != columns or not all(np.isfinite(vals)):
            raise ScenarioError(
                f"{path}: row {lineno}: expected {columns} finite numbers, got {row[: columns + 1]}"
            )
        out.append(vals)
    if not out:
        raise ScenarioError(f"{path}: no {what} rows")
    return np.asarray(out, dtype=np.float64)


def sensor_file_positions(scenario: Scenario) -> NDArray[np.float64]:
    """(J, 2) sensor positions of a `layout: file` scenario, all inside the area."""
    s = scenario.sensors
    assert s.file is not None
    size = np.asarray(scenario.area.size_m, dtype=np.float64)
    path = resolve_path(scenario, s.file)
    pts = read_points_csv(path, 2, "sensor positions")
    if len(pts) != s.count:
        raise ScenarioError(
            f"{path}: sensors.count is {s.count} but the file lists {len(pts)} sensors"
        )
    bad = np.flatnonzero(np.any((pts < 0) | (pts > size), axis=1))
    if bad.size:
        k = int(bad[0])
        raise ScenarioError(
            f"{path}: sensor {k} at {tuple(pts[k])} lies outside the area "
            f"[0, {size[0]}] x [0, {size[1]}] m"
        )
    return pts


def waypoint_file_loops(scenario: Scenario) -> NDArray[np.float64]:
    """(I, N, 2) waypoint loops of a `trajectory.kind: file` scenario, inside the area."""
    tr = scenario.fleet.trajectory
    assert tr.file is not None
    path = resolve_path(scenario, tr.file)
    rows = read_points_csv(path, 3, "waypoints")
    n_uav = scenario.fleet.count
    loops = [rows[rows[:, 0] == k, 1:] for k in range(n_uav)]
    counts = {len(lp) for lp in loops}
    if 0 in counts or len(counts) != 1:
        raise ScenarioError(
            f"{path}: every UAV 0..{n_uav - 1} needs the same number (>= 2) of waypoints, "
            f"got {[len(lp) for lp in loops]}"
        )
    if not 2 <= len(loops[0]) <= MAX_WAYPOINTS_PER_UAV:
        raise ScenarioError(
            f"{path}: each UAV needs 2..{MAX_WAYPOINTS_PER_UAV} waypoints, got {len(loops[0])}"
        )
    size = np.asarray(scenario.area.size_m)
    out = np.stack(loops)
    bad = np.argwhere(np.any((out < 0) | (out > size), axis=-1))
    if bad.size:
        k, n = (int(x) for x in bad[0])
        raise ScenarioError(
            f"{path}: waypoint {n} of UAV {k} at {tuple(out[k, n])} lies outside the area "
            f"[0, {size[0]}] x [0, {size[1]}] m"
        )
    return out


def check_point_files(scenario: Scenario) -> None:
    """Read and check every CSV file the scenario names (ScenarioError naming the file)."""
    if scenario.sensors.layout is Layout.FILE:
        sensor_file_positions(scenario)
    if scenario.fleet.trajectory.kind is TrajectoryKind.FILE:
        waypoint_file_loops(scenario)
