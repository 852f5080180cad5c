"""The companion computer's side of the MAVLink link to a PX4-style autopilot.

Small modules with one job each:

- `urls`: connection URLs (udpin/udpout/serial) parsed and checked.
- `clock`: the injectable clock every wait runs on (real time, x speed-up, or lockstep).
- `connection`: the pymavlink link, our heartbeat, the vehicle's heartbeat watchdog,
  signing (`mavproto.signing`), and the loop that feeds protocol machines.
- `commands`, `missions`, `params`: the MAVLink micro-protocols as pure state machines.
- `setpoints`: an agent's velocity or waypoint -> a checked SET_POSITION_TARGET_LOCAL_NED.
- `telemetry`, `estimator`: vehicle state from telemetry, with a Kalman filter.
- `offboard`: the offboard session (stream, switch, watchdog, stop; PX4's modes from
  `mavproto.px4_modes`).
- `vehicle`: the facade that puts them together.
- `radio`, `knowledge`: the sensor radio's client; its reports -> the world's Observation.
- `runner`, `companion_cli`: `uasnet companion`, a policy flying one UAV frame by frame.
- `lockstep`: the clock on a lockstep fleet's simulated time.

Of the rest of the project it imports `mavproto`, `scenarios`, the world model's
interface and laws (`sitl.model`) and the policies (`policies.runtime`,
`policies.heuristics`); never the simulated vehicle (the rest of `sitl`) or torch.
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
