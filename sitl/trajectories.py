"""Preconfigured UAV trajectories for the packet-loss problem: closed waypoint loops.

`waypoints(scenario)` returns an array (I, N, 2) of (north_m, east_m); a UAV flies
waypoint 0, 1, ..., N-1 and back to 0, forever.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from scenarios.loader import ScenarioError, resolve_path
from scenarios.schema import Scenario, TrajectoryKind
from sitl.field import read_points_csv


def _resample_loop(poly: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """n points evenly spaced by arc length along the closed polyline `poly`."""
    closed = np.vstack([poly, poly[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(n) * cum[-1] / n
    north = np.interp(s, cum, closed[:, 0])
    east = np.interp(s, cum, closed[:, 1])
    return np.stack([north, east], axis=1)


def lawnmower(
    n_uav: int, n_waypoints: int, size_m: tuple[float, float], coverage_m: float | None
) -> NDArray[np.float64]:
    """The area cut into one east-west strip per UAV; each UAV sweeps its strip with
    north-south legs spaced at most 1.5 coverage radii apart (so the swaths overlap)."""
    north, east = size_m
    strip = east / n_uav
    reach = 1.5 * coverage_m if coverage_m else strip
    legs = max(2, math.ceil(strip / reach))
    margin = 0.05 * north
    out = []
    for k in range(n_uav):
        xs = k * strip + (np.arange(legs) + 0.5) * strip / legs
        pts = []
        for leg, x in enumerate(xs):
            ends = [margin, north - margin] if leg % 2 == 0 else [north - margin, margin]
            pts += [(ends[0], x), (ends[1], x)]
        out.append(_resample_loop(np.asarray(pts, dtype=np.float64), n_waypoints))
    return np.stack(out)


def circles(n_uav: int, n_waypoints: int, size_m: tuple[float, float]) -> NDArray[np.float64]:
    """One circle per UAV, centred on the cells of a grid over the area."""
    north, east = size_m
    cols = math.ceil(math.sqrt(n_uav * east / north))
    rows = math.ceil(n_uav / cols)
    cell = (north / rows, east / cols)
    radius = 0.35 * min(cell)
    ang = 2.0 * np.pi * np.arange(n_waypoints) / n_waypoints
    out = []
    for k in range(n_uav):
        cn = (k // cols + 0.5) * cell[0]
        ce = (k % cols + 0.5) * cell[1]
        out.append(np.stack([cn + radius * np.sin(ang), ce + radius * np.cos(ang)], axis=1))
    return np.stack(out)


def from_file(scenario: Scenario) -> NDArray[np.float64]:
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
    if len(loops[0]) < 2:
        raise ScenarioError(f"{path}: each UAV needs at least 2 waypoints")
    return np.stack(loops)


def waypoints(scenario: Scenario) -> NDArray[np.float64] | None:
    """(I, N, 2) waypoint loops, or None when the fleet has no preconfigured trajectory."""
    tr = scenario.fleet.trajectory
    size = scenario.area.size_m
    n_uav = scenario.fleet.count
    if tr.kind is TrajectoryKind.LAWNMOWER:
        return lawnmower(n_uav, tr.waypoints, size, scenario.channel.coverage_radius_m)
    if tr.kind is TrajectoryKind.CIRCLE:
        return circles(n_uav, tr.waypoints, size)
    if tr.kind is TrajectoryKind.FILE:
        return from_file(scenario)
    return None
