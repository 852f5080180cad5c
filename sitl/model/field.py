"""Sensor-field layouts (docs/model.md section 2). Positions are (north_m, east_m)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from scenarios.point_files import sensor_file_positions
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
        pts = sensor_file_positions(scenario)
    return pts
