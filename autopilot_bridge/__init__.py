"""The companion computer's side of the MAVLink link to a PX4-style autopilot.

Small modules with one job each:

- `urls`: connection URLs (udpin/udpout/serial) parsed and checked.
- `clock`: the injectable clock every wait runs on (real time, x speed-up, or lockstep).
- `connection`: the pymavlink link, our heartbeat, the vehicle's heartbeat watchdog,
  and the loop that feeds protocol machines; `signing`: MAVLink 2 signing checks.
- `commands`, `missions`, `params`: the MAVLink micro-protocols as pure state machines.
- `modes`: PX4's custom_mode encoding.
- `setpoints`: an agent's velocity or waypoint -> a checked SET_POSITION_TARGET_LOCAL_NED.
- `telemetry`, `estimator`: vehicle state from telemetry, with a Kalman filter.
- `offboard`: the offboard session (stream, switch, watchdog, stop).
- `vehicle`: the facade that puts them together.

Nothing here imports torch, `sitl` or `policies`.
"""

from autopilot_bridge.errors import (
    BridgeError,
    CommandError,
    CommandTimeout,
    ConnectionFailed,
    LinkLost,
    MissionError,
    OffboardError,
    ParameterError,
    SetpointError,
    UrlError,
    VehicleNotFound,
)

__all__ = [
    "BridgeError",
    "CommandError",
    "CommandTimeout",
    "ConnectionFailed",
    "LinkLost",
    "MissionError",
    "OffboardError",
    "ParameterError",
    "SetpointError",
    "UrlError",
    "VehicleNotFound",
]
