"""Preconfigured UAV trajectories for the packet-loss problem: closed waypoint loops.

`waypoints(scenario)` returns an array (I, N, 2) of (north_m, east_m); a UAV flies
waypoint 0, 1, ..., N-1 and back to 0, forever.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from scenarios.point_files import waypoint_file_loops
from scenarios.schema import Scenario, TrajectoryKind


def _resample_loop(poly: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """n points evenly spaced by arc length along the closed polyline `poly`."""
    closed = np.vstack([poly, poly[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(n) * cum[-1] / n
    north = np.interp(s, cum, closed[:, 0])
    east = np.interp(s, cum, closed[:, 1])
    return np.stack([north, east], axis=1)


def cell_grid(n_uav: int, size_m: tuple[float, float]) -> tuple[int, int]:
    """(rows, cols) with rows x cols = n_uav whose cells are closest to square."""
    north, east = size_m
    pairs = [(r, n_uav // r) for r in range(1, n_uav + 1) if n_uav % r == 0]
    return min(pairs, key=lambda rc: abs(math.log((north / rc[0]) / (east / rc[1]))))


def lawnmower(
    n_uav: int, n_waypoints: int, size_m: tuple[float, float], coverage_m: float | None
) -> NDArray[np.float64]:
    """The area cut into one cell per UAV (a rows x cols grid, cells as square as the
    factors of the fleet size allow); each UAV sweeps its cell with boustrophedon legs
    along the cell's long side, spaced at most 1.5 coverage radii apart (the swaths
    overlap), at least two legs per cell."""
    rows, cols = cell_grid(n_uav, size_m)
    cn, ce = size_m[0] / rows, size_m[1] / cols
    along_north = cn >= ce
    long_len, short_len = (cn, ce) if along_north else (ce, cn)
    reach = 1.5 * coverage_m if coverage_m else short_len
    legs = max(2, math.ceil(short_len / reach))
    margin = 0.05 * long_len
    out = []
    for k in range(n_uav):
        n0, e0 = (k // cols) * cn, (k % cols) * ce
        pts = []
        for leg in range(legs):
            across = (leg + 0.5) * short_len / legs
            ends = [margin, long_len - margin] if leg % 2 == 0 else [long_len - margin, margin]
            for a in ends:
                pts.append((n0 + a, e0 + across) if along_north else (n0 + across, e0 + a))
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
        return waypoint_file_loops(scenario)
    return None
