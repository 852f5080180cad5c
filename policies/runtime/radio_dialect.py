"""The sensor-radio dialect for the companion side (re-exported; autopilot_bridge imports only
policies.runtime)."""

from sitl.radio.dialect import (
    MAX_TVR_UAVS,
    RADIO_COMPID,
    SENSOR_NONE,
    array_length,
    load_dialect,
)

__all__ = ["MAX_TVR_UAVS", "RADIO_COMPID", "SENSOR_NONE", "array_length", "load_dialect"]
