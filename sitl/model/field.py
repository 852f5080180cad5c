"""Sensor-field layouts (docs/model.md section 2). Positions are (north_m, east_m)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from scenarios.loader import ScenarioError, resolve_path
from scenarios.schema import Layout, Scenario


def _uniform(rng: np.random.Generator, n: int, size: NDArray[np.float64]) -> NDArray[np.float64]:
    return rng.random((n, 2)) * size


def _normal(rng: np.random.Generator, n: int, size: NDArray[np.float64]) -> NDArray[np.float64]:
    pts = size / 2.0 + rng.standard_normal((n, 2)) * (size / 6.0)
    return np.clip(pts, 0.0, size)


def _square(rng: np.random.Generator, n: int, size: NDArray[np.float64]) -> NDArray[np.float64]:
    """A regular grid (rows x cols >= n, as square as the area allows), jittered by 5 % of
    the pitch."""
    aspect = size[1] / size[0]
    rows = max(1, round(np.sqrt(n / aspect)))
    cols = int(np.ceil(n / rows))
    while rows * cols < n:
        rows += 1
    pitch = size / np.array([rows, cols], dtype=np.float64)
    idx = np.arange(n)
    cells = np.stack([idx // cols, idx % cols], axis=1).astype(np.float64)
    pts = (cells + 0.5) * pitch + rng.uniform(-0.05, 0.05, (n, 2)) * pitch
    return np.clip(pts, 0.0, size)


def _clusters(
    rng: np.random.Generator, n: int, size: NDArray[np.float64], k: int, sigma: float
) -> NDArray[np.float64]:
    centres = size * (0.15 + 0.7 * rng.random((k, 2)))
    which = rng.integers(0, k, n)
    pts = centres[which] + rng.standard_normal((n, 2)) * sigma
    return np.clip(pts, 0.0, size)


def read_points_csv(path: Path, columns: int, what: str) -> NDArray[np.float64]:
    """Rows of numbers (a header row of names is skipped); a clear error on anything else."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read {what} ({exc.strerror})") from None
    out: list[list[float]] = []
    for lineno, row in enumerate(rows, start=1):
        try:
            vals = [float(x) for x in row[:columns]]
        except ValueError:
            if lineno == 1:
                continue  # header
            raise ScenarioError(
                f"{path}: row {lineno}: expected {columns} numbers, got {row}"
            ) from None
        if len(vals) != columns:
            raise ScenarioError(f"{path}: row {lineno}: expected {columns} numbers, got {row}")
        out.append(vals)
    if not out:
        raise ScenarioError(f"{path}: no {what} rows")
    return np.asarray(out, dtype=np.float64)


def sensor_positions(scenario: Scenario) -> NDArray[np.float64]:
    """The scenario's sensor positions, shape (J, 2), inside the area."""
    s = scenario.sensors
    size = np.asarray(scenario.area.size_m, dtype=np.float64)
    rng = np.random.default_rng(s.seed)
    if s.layout is Layout.UNIFORM:
        pts = _uniform(rng, s.count, size)
    elif s.layout is Layout.NORMAL:
        pts = _normal(rng, s.count, size)
    elif s.layout is Layout.SQUARE:
        pts = _square(rng, s.count, size)
    elif s.layout is Layout.CLUSTERS:
        pts = _clusters(rng, s.count, size, s.clusters, s.cluster_sigma_m)
    else:
        assert s.file is not None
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
