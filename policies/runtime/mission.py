"""Mission geometry for the companion side (re-exported; autopilot_bridge imports only
policies.runtime): the scenario's waypoint loops, the guidance laws the world model flies
them with, the vehicle limits and the area's NED <-> WGS-84 mapping."""

from sitl.geodesy import geodetic_to_ned, ned_to_geodetic
from sitl.guidance import follow_waypoints, geofence
from sitl.trajectories import waypoints
from sitl.vehicle import VehicleLimits

__all__ = [
    "VehicleLimits",
    "follow_waypoints",
    "geodetic_to_ned",
    "geofence",
    "ned_to_geodetic",
    "waypoints",
]
