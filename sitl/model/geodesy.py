"""Local tangent plane: the area's NED frame <-> WGS-84 (flat-earth, fine over a few km)."""

from __future__ import annotations

import math

from scenarios.schema import Home

EARTH_RADIUS_M = 6_378_137.0


def ned_to_geodetic(
    north_m: float, east_m: float, down_m: float, home: Home
) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m AMSL) of a point given in the area's NED frame."""
    lat = home.lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = home.lon_deg + math.degrees(
        east_m / (EARTH_RADIUS_M * math.cos(math.radians(home.lat_deg)))
    )
    return lat, lon, home.alt_m - down_m


def geodetic_to_ned(
    lat_deg: float, lon_deg: float, alt_m: float, home: Home
) -> tuple[float, float, float]:
    """Inverse of ned_to_geodetic."""
    north = math.radians(lat_deg - home.lat_deg) * EARTH_RADIUS_M
    east = (
        math.radians(lon_deg - home.lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(home.lat_deg))
    )
    return north, east, home.alt_m - alt_m
