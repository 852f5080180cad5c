"""The MAVLink protocol pieces that both ends share: the simulated vehicle (`sitl`) and the
companion computer (`autopilot_bridge`) import them from here, so the two can never disagree.

- `px4_modes`: PX4's flight modes and their custom_mode encoding;
- `signing`: MAVLink 2 signing keys, timestamps and the incoming-frame verifier;
- `udp`: binding a UDP socket with an error that says what could not be bound;
- `radio_dialect`: the uasnet_radio MAVLink dialect of the sensor radio.

A leaf package: it imports pymavlink and the standard library only (tests/test_boundaries.py).
"""
